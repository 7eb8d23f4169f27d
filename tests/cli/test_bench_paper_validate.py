"""``bench paper --validate``'s bookkeeping (logic only, hand-made files): which plans are
still to check after a stop, and how outcomes land in runs.jsonl and the summary. The real
checks on a farm: ``tests/farm/test_validation_farm.py``."""

from __future__ import annotations

import json
from pathlib import Path

from folifarm.bench import paper_validate as pv


def _record(planner: str, success: bool) -> dict:
    return {"problem": "simple", "planner": planner, "seed": 0, "time_limit": 2.0,
            "phase": "", "success": success, "status": "solved" if success else "max_loops"}


def test_pending_merge_and_summary(tmp_path: Path) -> None:
    records = [_record("mtg", True), _record("mdp", True), _record("mtg-repmap", False),
               _record("mdp-repmap", True)]
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    (tmp_path / pv.PLANS_DIR).mkdir()
    keys = {("simple", r["planner"], 0, 2.0, "") for r in records}
    for planner in ("mtg", "mdp"):  # mdp-repmap solved before --validate: no plan kept
        (tmp_path / pv.PLANS_DIR / f"simple--{planner}--s0--t2--plain.json").write_text("{}")
    assert pv.pending(tmp_path, keys) == [("simple", "mdp", 0, 2.0, ""),
                                          ("simple", "mtg", 0, 2.0, "")]
    done = {**_record("mtg", True), "status": "failed",
            "failed": ["max_object_tilt_deg"], "message": "cup tilted"}
    del done["success"]
    (tmp_path / pv.VALIDATION_FILE).write_text(json.dumps(done) + "\n{torn")
    assert pv.pending(tmp_path, keys) == [("simple", "mdp", 0, 2.0, "")]  # resumes there
    merged = pv.merge_validation(tmp_path, records)
    status = {r["planner"]: r["validation"]["status"] for r in merged}
    assert status == {"mtg": "failed", "mdp": "not_checked", "mtg-repmap": "no_plan",
                      "mdp-repmap": "not_checked"}
    on_disk = [json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert [r["validation"]["status"] for r in on_disk] == [status[r["planner"]]
                                                            for r in records]
    (tmp_path / "summary.md").write_text("# bench\n")
    s = pv.add_to_summary(tmp_path, {"rows": []}, merged)
    assert s["validation"]["failed"] == 1 and s["validation"]["executed"] == 0
    assert s["validation"]["failed_checks"] == {"max_object_tilt_deg": 1}
    assert json.loads((tmp_path / "summary.json").read_text())["validation"]["plans"] == 3
    md = (tmp_path / "summary.md").read_text()
    assert "| simple | mtg | 1 | 1 | 0 | 1 | 0 | max_object_tilt_deg ×1 |" in md
