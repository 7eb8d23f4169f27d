"""The plan document round-trips into a typed :class:`PlanResult` (what a farm client
gets back)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from folifarm.coordinator.plan_result import PlanResult, PlanStatus, PlanStep, StepKind
from folifarm.shared.errors import FolifarmError


def _plan() -> PlanResult:
    path = np.linspace(0.0, 1.0, 14).reshape(2, 7)
    eye = np.eye(4)
    steps = (PlanStep("table", StepKind.PLACEMENT, "table/a", eye, path),
             PlanStep("table", StepKind.INTERSECTION, "table/a|top/g", eye, path,
                      coparam_grasp=eye * 2, grasp_foliation="top"),
             PlanStep("top", StepKind.GRASP, "top/g", eye * 2, path, tilt_tolerance_rad=0.1))
    return PlanResult(PlanStatus.SOLVED, "simple", "mtg", 2, 1.5, 0.2, 1.1, (0.1, 0.1),
                      steps, "panda", tuple(f"j{i}" for i in range(7)), "hand", 3, "")


def test_the_plan_document_round_trips() -> None:
    doc = json.loads(json.dumps(_plan().to_json_dict()))
    back = PlanResult.from_json_dict(doc)
    assert back.status is PlanStatus.SOLVED and back.success and back.seed == 3
    assert [s.kind for s in back.steps] == [s.kind for s in _plan().steps]
    assert back.to_json_dict() == doc


@pytest.mark.parametrize("broken", [{"status": "exploded"}, {"format_version": 99},
                                    {"tasks": [{"kind": "grasp"}]}])
def test_a_malformed_document_is_a_clear_error(broken) -> None:
    doc = {**_plan().to_json_dict(), **broken}
    with pytest.raises(FolifarmError, match="malformed plan document"):
        PlanResult.from_json_dict(doc)
