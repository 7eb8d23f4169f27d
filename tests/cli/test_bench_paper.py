"""``folifarm bench paper``: the summary arithmetic on a hand-made runs.jsonl, the resume
logic (with an in-memory executor: logic only), the CLI's bad input, and the smoke profile
end to end on a real embedded farm."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from folifarm.bench.paper import (
    PROFILES,
    OutputGoneError,
    PaperOptions,
    Phase,
    RunSpec,
    pending_runs,
    plan_runs,
    read_runs,
    record_of,
    run_paper_bench,
)
from folifarm.bench.paper_stats import (
    check_targets,
    failed_task_fraction,
    rank_test_p,
    summarize,
    table_one,
    wilson_interval,
)
from folifarm.cli import main
from folifarm.shared.errors import FolifarmError


def _rec(problem: str, planner: str, seed: int, success: bool, wall: float, loops: int,
         attempted: int, failed: int, path: float = 1.0, phase: str = "",
         tl: float = 2.0, grasp: tuple[int, int] | None = None) -> dict:
    g = {} if grasp is None else {"grasp_tasks_attempted": grasp[0],
                                  "grasp_tasks_failed": grasp[1]}
    return {"problem": problem, "planner": planner, "seed": seed, "time_limit": tl, **g,
            "phase": phase, "success": success, "status": "solved" if success else "max_loops",
            "loops": loops, "tasks_attempted": attempted, "tasks_failed": failed,
            "wall_seconds": wall, "path_length": path, "workers": 2, "commit": "abc"}


def test_wilson_interval_reference_values() -> None:
    # published Wilson score intervals (z = 1.96)
    assert wilson_interval(3, 10) == pytest.approx((0.1078, 0.6032), abs=1e-4)
    assert wilson_interval(0, 5) == pytest.approx((0.0, 0.4345), abs=1e-4)
    assert wilson_interval(5, 5) == pytest.approx((0.5655, 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    # exact at the ends (10/10 gave 1 - 1e-16: a negative error bar crashed the plots)
    for n in range(1, 60):
        assert wilson_interval(n, n)[1] == 1.0
        assert wilson_interval(0, n)[0] == 0.0
    with pytest.raises(ValueError):
        wilson_interval(6, 5)


def test_summary_arithmetic_on_hand_made_runs(tmp_path: Path) -> None:
    runs = [
        _rec("crossing", "mtg", 0, True, 10.0, 3, 4, 1, path=5.0, grasp=(2, 1)),
        _rec("crossing", "mtg", 1, False, 60.0, 30, 6, 3, grasp=(4, 3)),
        _rec("crossing", "mtg", 2, True, 20.0, 5, 10, 0, path=7.0, grasp=(4, 0)),
        _rec("crossing", "mtg", 3, True, 40.0, 8, 0, 0, path=9.0, grasp=(0, 0)),
        _rec("crossing", "mtg-repmap-uniform", 0, True, 3.0, 2, 3, 1),
        _rec("crossing", "mtg-repmap", 0, True, 8.0, 4, 5, 2, phase="first"),
        _rec("crossing", "mtg-repmap", 0, True, 2.0, 1, 3, 0, phase="second"),
        _rec("crossing", "mtg-repmap", 1, False, 60.0, 9, 5, 5, phase="first"),
        _rec("crossing", "mtg-repmap", 1, True, 4.0, 2, 3, 0, phase="second"),
    ]
    path = tmp_path / "runs.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in runs) + '{"problem": "cros')
    records = read_runs(path)  # the torn last line of a killed bench is skipped
    assert len(records) == len(runs)
    s = summarize(records, commit="abc", machine="m", planner_order=("mtg", "mtg-repmap"))
    assert set(s) == {"commit", "machine", "rows", "experience"}
    mtg = s["rows"][0]
    assert [r["planner"] for r in s["rows"]] == ["mtg", "mtg-repmap", "mtg-repmap-uniform"]
    assert set(mtg) == {"problem", "planner", "time_limit", "runs", "success_rate",
                        "success_ci95", "median_seconds", "mean_seconds", "median_loops",
                        "failed_task_fraction", "failed_grasp_task_fraction",
                        "median_path_length"}
    assert mtg["runs"] == 4 and mtg["success_rate"] == 0.75
    assert mtg["success_ci95"] == pytest.approx(list(wilson_interval(3, 4)))
    assert mtg["success_ci95"][0] == pytest.approx(0.3006, abs=1e-4)
    assert mtg["median_seconds"] == 20.0  # solved runs only: 10, 20, 40
    assert mtg["mean_seconds"] == pytest.approx(70.0 / 3)
    assert mtg["median_loops"] == 6.5  # every run: 3, 5, 8, 30
    # pooled: (1 + 3 + 0 + 0) / (4 + 6 + 10 + 0), not the mean of per-run fractions
    assert mtg["failed_task_fraction"] == pytest.approx(0.2)
    # the same over the grasp-manifold tasks: (1 + 3 + 0 + 0) / (2 + 4 + 4 + 0)
    assert mtg["failed_grasp_task_fraction"] == pytest.approx(0.4)
    # runs recorded before grasp tasks were counted: no grasp fraction, not 0 %
    assert s["rows"][2]["failed_grasp_task_fraction"] is None
    assert mtg["median_path_length"] == 7.0
    # a first run of an experience pair is a plain run (it counts in its row); a second not
    assert s["rows"][1]["runs"] == 2 and s["rows"][1]["success_rate"] == 0.5
    assert s["rows"][1]["median_seconds"] == 8.0
    assert s["rows"][1]["failed_task_fraction"] == pytest.approx(7 / 10)
    assert s["experience"] == [{"problem": "crossing", "planner": "mtg-repmap",
                                "first_median_seconds": 34.0,  # 8 s, and 60 s unsolved
                                "second_median_seconds": 3.0}]
    t1 = table_one(s["rows"])
    assert len(t1) == 1 and t1[0]["informed_faster"] is False  # 8.0 s vs 3.0 s
    assert t1[0]["uniform_median_seconds"] == 3.0
    assert failed_task_fraction([]) is None
    targets = {t["target"]: t for t in check_targets(s, hard=("crossing",))}
    t = targets["crossing: mtg failed-task fraction >= 50 %"]
    assert t["met"] is False and t["measured"] == "20 % (grasp tasks: 40 %)"
    t = targets["crossing: mtg-repmap >= 95 % success and >= 20 points above the baseline"]
    assert t["met"] is False  # 50 % vs 75 %
    t = targets["experience, crossing / mtg-repmap: second run >= 2x faster (median)"]
    assert t["met"] is True  # 3 s vs 34 s


def test_table_one_rank_test_by_hand() -> None:
    """Mann–Whitney U, two-sided: five runs all faster than five others is the most extreme
    of C(10, 5) = 252 orderings, p = 2/252; an unsolved run ranks slowest; identical
    samples give p = 1; too few runs give no p."""
    fast = [_rec("crossing", "mtg-repmap", k, True, 1.0 + k, 1, 1, 0) for k in range(5)]
    slow = [_rec("crossing", "mtg-repmap-uniform", k, True, 10.0 + k, 1, 1, 0)
            for k in range(5)]
    assert rank_test_p(fast, slow) == pytest.approx(2 / 252)
    # an unsolved uniform run (wall 2 s: it stopped early) still ranks after every solved one
    slow[0] = _rec("crossing", "mtg-repmap-uniform", 0, False, 2.0, 1, 1, 1)
    assert rank_test_p(fast, slow) == pytest.approx(2 / 252, rel=0.5)
    assert rank_test_p(fast, slow) < 0.05
    assert rank_test_p(fast, fast) == pytest.approx(1.0)
    assert rank_test_p(fast[:1], slow) is None
    rows = summarize(fast + slow, commit="c", machine="m")["rows"]
    t1 = table_one(rows, fast + slow)
    assert t1[0]["informed_faster"] is True and t1[0]["p_value"] < 0.05
    assert "p_value" not in table_one(rows)[0]
    targets = {t["target"]: t for t in check_targets({"rows": rows, "experience": []},
                                                     records=fast + slow)}
    assert "Mann–Whitney p = 0.0" in targets[
        "Table I, crossing / mtg-repmap: informed init lowers the median time"]["measured"]


def test_twenty_points_above_the_baseline_is_met_at_exactly_twenty() -> None:
    rows = [{"problem": "sequential", "planner": pl, "time_limit": 2.0, "success_rate": sr,
             "median_seconds": t, "failed_task_fraction": 0.5}
            for pl, sr, t in (("mdp", 0.8, 30.0), ("mdp-repmap", 1.0, 15.0))]
    targets = {t["target"]: t for t in check_targets({"rows": rows, "experience": []},
                                                     hard=("sequential",))}
    t = targets["sequential: mdp-repmap >= 95 % success and >= 20 points above the baseline"]
    assert t["met"] is True  # 1.0 - 0.8 == 0.19999999999999996 in floating point


def test_run_plan_and_record() -> None:
    opts = replace(PROFILES["quick"], problems=("simple", "crossing"),
                   planners=("mtg", "mtg-repmap"), runs=2, time_limits=(0.3, 2.0),
                   experience_problems=("crossing",))
    specs = plan_runs(opts)
    plain = [s for s in specs if s.phase is not Phase.SECOND]
    assert len(plain) == 2 * 2 * 2 * 2 and len(set(specs)) == len(specs)
    pairs = [s for s in specs if s.phase is not Phase.PLAIN]
    assert all(isinstance(s.phase, Phase) for s in specs)
    assert {(s.problem, s.planner, s.time_limit) for s in pairs} == {("crossing", "mtg-repmap",
                                                                       2.0)}
    assert len(pairs) == 4  # the two seeds' first (plain) runs at 2 s and their second runs
    rec = record_of(RunSpec("simple", "mtg", 0, 2.0),
                    {"success": False, "status": "time_limit", "loops": 7,
                     "tasks_attempted": 8, "tasks_failed": 6, "wall_seconds": 61.0},
                    options=opts, workers=2, commit="c", machine="m")
    assert rec["failed_task_fraction"] == 0.75 and rec["status"] == "time_limit"
    assert rec["wall_limit"] == 60.0 and not rec["success"]


class _FakeExecutor:
    """In-memory executor (logic test of the bench's scheduling and resume only)."""

    workers = 2

    def __init__(self, log: list) -> None:
        self.log = log

    def run(self, spec: RunSpec, options: PaperOptions) -> dict:
        if spec.phase is Phase.SECOND:  # its first run must have finished before
            assert RunSpec(spec.problem, spec.planner, spec.seed, spec.time_limit,
                           Phase.FIRST) in self.log
        self.log.append(spec)
        if spec.planner == "boom":
            raise RuntimeError("planner exploded")
        return {"success": True, "status": "solved", "loops": 1, "tasks_attempted": 3,
                "tasks_failed": spec.seed, "wall_seconds": 1.0 + spec.seed,
                "path_length": 2.0}

    def close(self) -> None:
        pass


def test_resume_does_not_redo_finished_runs(tmp_path: Path) -> None:
    opts = PaperOptions(profile="test", problems=("simple", "crossing"),
                        planners=("mtg", "mtg-repmap"), runs=3,
                        experience_problems=("crossing",), progress=False, plots=False)
    specs = plan_runs(opts)
    done = [record_of(s, {"success": True, "loops": 1, "wall_seconds": 1.0}, options=opts,
                      workers=2, commit="c", machine="m") for s in specs[:5]]
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in done))
    assert pending_runs(specs, done) == specs[5:]
    log: list = []
    summary = run_paper_bench(opts, tmp_path, lambda: _FakeExecutor(log))
    assert sorted(log) == sorted(specs[5:])
    records = read_runs(tmp_path / "runs.jsonl")
    assert len(records) == len(specs)
    assert sum(r["runs"] for r in summary["rows"]) == 2 * 2 * 3
    assert len(summary["experience"]) == 1
    # everything finished: a rerun starts no executor at all and rewrites the same summary
    again = run_paper_bench(opts, tmp_path, lambda: pytest.fail("executor started"))
    assert again["rows"] == summary["rows"]
    assert (tmp_path / "summary.md").read_text().count("| simple |") == 2
    # --summary-only of a partial bench: nothing run, only the finished runs summarised
    part = tmp_path / "partial"
    part.mkdir()
    (part / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in done))
    s = run_paper_bench(opts, part, lambda: pytest.fail("executor started"), summary_only=True)
    assert sum(r["runs"] for r in s["rows"]) == 5 and s["commit"] == "c"
    # resuming with --speculative a folder of paper-faithful runs would mix the two loops
    with pytest.raises(FolifarmError, match="speculative dispatch off"):
        run_paper_bench(replace(opts, speculative=True), part,
                        lambda: pytest.fail("executor started"))


def test_an_output_folder_gone_mid_run_is_a_clear_error(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    opts = PaperOptions(profile="test", problems=("simple",), planners=("mtg", "mdp"),
                        runs=2, experience_problems=(), progress=False, plots=False,
                        in_flight=1)

    class _Mover(_FakeExecutor):
        def run(self, spec: RunSpec, options: PaperOptions) -> dict:
            if not self.log:  # someone moves the folder away; a run's mkdir recreates it
                out.rename(tmp_path / "moved")
                (out / "experience").mkdir(parents=True)
            return super().run(spec, options)

    with pytest.raises(OutputGoneError, match="was moved or deleted while the bench ran"):
        run_paper_bench(opts, out, lambda: _Mover([]))
    assert not (out / "runs.jsonl").exists()  # nothing silently started over in the new one
    assert issubclass(OutputGoneError, FolifarmError)  # the CLI prints it as one line


def test_a_raising_run_is_recorded_as_an_error(tmp_path: Path) -> None:
    opts = PaperOptions(profile="test", problems=("simple",), planners=("boom", "mtg"),
                        runs=1, experience_problems=(), progress=False, plots=False)
    summary = run_paper_bench(opts, tmp_path, lambda: _FakeExecutor([]))
    recs = {r["planner"]: r for r in read_runs(tmp_path / "runs.jsonl")}
    assert recs["boom"]["status"] == "error" and "planner exploded" in recs["boom"]["error"]
    assert not recs["boom"]["success"] and recs["mtg"]["success"]
    assert [r["success_rate"] for r in summary["rows"]] == [0.0, 1.0]
    assert "Runs that raised" in (tmp_path / "summary.md").read_text()


def test_a_folder_is_summarised_with_the_options_it_ran_with(tmp_path: Path) -> None:
    """``--summary-only`` (or a resume) without ``--profile`` takes the folder's own options
    (its bench.json), not the quick profile's: a 10-run ``paper``-profile bench of two
    planners used to be summarised as 0 runs, and its bench.json overwritten."""
    opts = PaperOptions(profile="paper", problems=("crossing",),
                        planners=("mtg-repmap", "mdp-repmap"), runs=7, wall_limit=None,
                        experience_problems=(), progress=False, plots=False)
    run_paper_bench(opts, tmp_path, lambda: _FakeExecutor([]))
    stored = (tmp_path / "bench.json").read_text()
    (tmp_path / "summary.json").unlink()
    assert main(["bench", "paper", "--out", str(tmp_path), "--summary-only", "--no-plots",
                 "--no-progress"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert sorted((r["planner"], r["runs"]) for r in summary["rows"]) == [
        ("mdp-repmap", 7), ("mtg-repmap", 7)]
    assert (tmp_path / "bench.json").read_text() == stored
    # an explicit --profile still wins (here: none of the quick profile's runs are done)
    assert main(["bench", "paper", "--profile", "quick", "--out", str(tmp_path),
                 "--summary-only", "--no-plots", "--no-progress"]) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["rows"] == []


@pytest.mark.parametrize("argv, message", [
    (["--planners", "mtg,nope"], "--planners: unknown planner 'nope'"),
    (["--problems", "nowhere"], "--problems: unknown problem 'nowhere'"),
    (["--time-limits", "0"], "--time-limits"),
])
def test_bad_input_is_refused(argv: list[str], message: str, tmp_path: Path, capsys) -> None:
    assert main(["bench", "paper", "--out", str(tmp_path / "o"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # ~20-30 s on 2 cores: a 2-worker farm, six solves of `simple`
@pytest.mark.usefixtures("compiled_kernels")  # starts worker processes
def test_smoke_profile_end_to_end(tmp_path: Path, capsys, built_problems) -> None:
    built_problems("simple")
    out = tmp_path / "bench"
    assert main(["bench", "paper", "--profile", "smoke", "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    records = read_runs(out / "runs.jsonl")
    assert {r["planner"] for r in records} == set(PROFILES["smoke"].planners)
    assert all(r["problem"] == "simple" and r["commit"] for r in records)
    assert all(r["tasks_attempted"] >= 1 and r["workers"] >= 1 for r in records)
    # every plan of simple slides the cup: grasp tasks counted apart, through the farm
    assert all(r["tasks_attempted"] > r["grasp_tasks_attempted"] >= 1 for r in records)
    assert all(r["plan_check"] == "ok" for r in records if r["success"])
    assert all(r["speculative"] is False for r in records)  # paper-faithful unless asked
    assert len(summary["rows"]) == 6 and summary["rows"][0]["runs"] == 1
    mtg_repmap = next(r for r in summary["rows"] if r["planner"] == "mtg-repmap")
    assert mtg_repmap["success_rate"] == 1.0  # simple is solved by every planner
    for png in ("success.png", "times.png", "success_vs_time_limit.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert "Table I" in (out / "summary.md").read_text()
    assert "bench paper (smoke)" in capsys.readouterr().out


@pytest.mark.slow  # ~10-20 s: a 2-worker farm, two solves of `simple`
@pytest.mark.usefixtures("compiled_kernels")  # starts worker processes
def test_smoke_with_speculative_dispatch(tmp_path: Path, built_problems) -> None:
    built_problems("simple")
    out = tmp_path / "bench"
    assert main(["bench", "paper", "--profile", "smoke", "--planners", "mtg-repmap,mtg",
                 "--speculative", "--out", str(out), "--no-progress", "--no-plots"]) == 0
    records = read_runs(out / "runs.jsonl")
    assert len(records) == 2 and all(r["speculative"] is True for r in records)
    assert all(r["success"] and r["plan_check"] == "ok" for r in records)


@pytest.mark.slow  # a local solve of simple
def test_plan_check_accepts_a_real_plan_and_rejects_a_broken_one(built_problems) -> None:
    from folifarm.bench.plan_check import check_plan
    from folifarm.coordinator.loop import LoopOptions, solve_problem
    from folifarm.coordinator.plan_result import PlanResult
    from folifarm.coordinator.planners import make_task_planner
    from folifarm.local_backend import LocalBackend

    problem = built_problems("simple")
    result = solve_problem(problem, make_task_planner("mtg", problem), LocalBackend(),
                           LoopOptions(max_loops=20, seed=1))
    assert result.success and result.tasks_attempted >= len(result.steps) // 2
    assert 0 <= result.tasks_failed < result.tasks_attempted
    n_grasp = sum(1 for s in result.steps if s.kind.value == "grasp")
    assert result.grasp_tasks_attempted >= n_grasp >= 1
    assert result.grasp_tasks_failed <= result.tasks_failed
    plan = result.to_json_dict()
    again = PlanResult.from_json_dict(plan)
    assert (again.grasp_tasks_attempted, again.grasp_tasks_failed) == (
        result.grasp_tasks_attempted, result.grasp_tasks_failed)
    assert check_plan(plan, problem) == ""
    grasp = next(k for k, s in enumerate(plan["tasks"]) if s["kind"] == "grasp")
    broken = json.loads(json.dumps(plan))
    mid = len(broken["tasks"][grasp]["path"]) // 2
    broken["tasks"][grasp]["path"][mid][1] += 0.5  # the held cup leaves its constraint
    assert check_plan(broken, problem).startswith(f"step {grasp}")
    broken = json.loads(json.dumps(plan))
    broken["tasks"][-1]["path"][-1][0] += 0.1
    assert "goal" in check_plan(broken, problem)
    # the step's object pose / grasp must be the problem's manifold's, not the plan's word
    broken = json.loads(json.dumps(plan))
    broken["tasks"][grasp]["X_ObjectHand"][0][3] += 0.01
    assert check_plan(broken, problem) == (
        f"step {grasp} ({plan['tasks'][grasp]['manifold']}): X_ObjectHand is not the problem's")
    broken = json.loads(json.dumps(plan))
    broken["tasks"][grasp]["manifold"] = "nowhere[0]"
    assert "unknown manifold" in check_plan(broken, problem)
    broken = json.loads(json.dumps(plan))
    broken["joint_names"] = broken["joint_names"][::-1]
    assert "joint_names" in check_plan(broken, problem)


@pytest.mark.slow  # ~7-15 s: a real farm, two solves of `simple` sharing experience
@pytest.mark.usefixtures("compiled_kernels")  # starts worker processes
def test_experience_pair_on_a_real_farm(tmp_path: Path, capsys, built_problems) -> None:
    built_problems("simple")
    out = tmp_path / "bench"
    assert main(["bench", "paper", "--profile", "smoke", "--planners", "mtg-repmap",
                 "--experience", "--out", str(out), "--no-progress", "--no-plots"]) == 0
    records = read_runs(out / "runs.jsonl")
    assert sorted(r["phase"] for r in records) == ["first", "second"]
    assert all(r["success"] and not r["error"] for r in records)
    assert list((out / "experience").glob("simple--mtg-repmap--s0/*.npz"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rows"][0]["runs"] == 1  # the first run is the plain run
    (e,) = summary["experience"]
    assert e["first_median_seconds"] > 0 and e["second_median_seconds"] > 0
    capsys.readouterr()
