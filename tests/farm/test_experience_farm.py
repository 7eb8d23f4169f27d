"""The coordinator's experience directory (``folifarm coordinator --experience DIR``): every
plan request of a RepMap planner loads and adds to it; real farm, real workers."""

from __future__ import annotations

from pathlib import Path

import pytest

from folifarm.coordinator.experience import ExperienceError, experience_summary
from folifarm.shared.messages import PlanRequest

from .conftest import make_farm


@pytest.mark.slow
def test_coordinator_keeps_experience_between_requests(tmp_path: Path, simple) -> None:
    farm = make_farm(1)
    try:
        farm.coordinator.experience_dir = str(tmp_path)
        for planner in ("mtg-repmap", "mdp-repmap-uniform"):
            reply = farm.coordinator.plan(PlanRequest(problem_name="simple", planner=planner,
                                                      max_loops=20, seed=1))
            assert reply.summary["success"] is True
        header = experience_summary(tmp_path, simple)
        assert header["runs"] == 2 and header["samples"] > 0
        # baselines keep no counts: planned as usual, the file untouched
        before = (tmp_path / "simple.experience.npz").read_bytes()
        farm.coordinator.plan(PlanRequest(problem_name="simple", planner="mtg", max_loops=20))
        assert (tmp_path / "simple.experience.npz").read_bytes() == before
        # a corrupt file refuses the request (an ErrorReply on the wire), left in place
        (tmp_path / "simple.experience.npz").write_bytes(b"junk")
        with pytest.raises(ExperienceError, match="left in place"):
            farm.coordinator.plan(PlanRequest(problem_name="simple", max_loops=20))
        assert (tmp_path / "simple.experience.npz").read_bytes() == b"junk"
    finally:
        farm.close()
