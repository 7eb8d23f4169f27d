"""``folifarm bench paper``: the paper's experiment (Sec. V, Fig. 6-7, Table I) from one
command.

Every (problem, planner, seed, motion time limit) is one run: a whole solve (SPEC §6 loop)
submitted as its own problem in flight on one farm (an embedded loopback farm with one
worker per core by default, or an existing farm with ``--connect``); ``in_flight`` runs are
planned at once and their motion jobs share the farm's workers. Each finished run is one
line of ``DIR/runs.jsonl`` (appended at once, so a stopped bench resumes from ``DIR``
without redoing finished runs); at the end ``summary.json``, ``summary.md`` and the plots
are written (:mod:`folifarm.bench.paper_stats`, :mod:`folifarm.bench.paper_report`).

Experience mode (issue 10 item 4): for the RepMap planners on the chosen problems, each
seed is run twice, ``phase`` ``first`` (empty experience folder; its counts saved after the
run) then ``second`` (loading what the first saved), with :mod:`coordinator.experience`.
A first run is exactly a plain run (loading an empty folder changes nothing) that also saves
its counts, so it is the plain run of its (problem, planner, seed) at the largest time
limit: it counts in the plain rows too, and only the second runs are extra.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, field, fields, replace
from enum import StrEnum
from pathlib import Path
from typing import Any

from folifarm.bench.paper_stats import run_key
from folifarm.shared.errors import FolifarmError

BENCH_PROBLEMS = ("simple", "simple-obstacles", "sequential", "crossing")
HARD_PROBLEMS = ("sequential", "crossing")
BENCH_PLANNERS = ("mtg", "mdp", "mtg-repmap", "mdp-repmap", "mtg-repmap-uniform",
                  "mdp-repmap-uniform")
EXPERIENCE_PLANNERS = ("mtg-repmap", "mdp-repmap")


@dataclass(frozen=True)
class PaperOptions:
    """What to run. ``time_limits``: motion-planning budget per task (s); ``wall_limit``:
    budget of one whole solve (s; ``None`` = none; a run past it is a failure with status
    ``time_limit``); ``experience_problems``: problems whose RepMap planners (of
    ``planners``) also get the first/second experience pairs; ``in_flight``: runs planned at
    once (default: the worker count)."""

    profile: str = "quick"
    problems: tuple[str, ...] = BENCH_PROBLEMS
    planners: tuple[str, ...] = BENCH_PLANNERS
    runs: int = 5
    time_limits: tuple[float, ...] = (2.0,)
    max_loops: int = 100
    wall_limit: float | None = 60.0
    experience_problems: tuple[str, ...] = HARD_PROBLEMS
    workers: int | None = None
    in_flight: int | None = None
    connect: str | None = None
    prefix: str | None = None
    progress: bool = True
    plots: bool = True
    validate: bool = False
    """Check every returned plan under physics on the farm's workers after the runs
    (:mod:`folifarm.bench.paper_validate`)."""
    speculative: bool = False
    """Plan with speculative dispatch (beyond the paper; off: the paper-faithful loop, also
    on a ``--connect`` farm whose coordinator defaults it on)."""


PROFILES: dict[str, PaperOptions] = {
    # CI: one run of `simple` per planner
    "smoke": PaperOptions(profile="smoke", problems=("simple",), runs=1, wall_limit=120.0,
                          experience_problems=()),
    # every problem x planner x 5 seeds at 2 s, a 60 s cap per solve so that it fits 30 min
    # on 2 cores; experience pairs for the RepMap planners on the hard problems
    "quick": PaperOptions(profile="quick"),
    # the paper's protocol: 50 runs, 2 s per motion call, 100 loops, no cap on a solve
    "paper": PaperOptions(profile="paper", runs=50, wall_limit=None),
}


class Phase(StrEnum):
    """Which run of an experience pair a run is (``runs.jsonl``'s ``phase``): ``PLAIN`` a
    run without experience, ``FIRST`` an empty experience folder whose counts are saved
    after the run, ``SECOND`` loading what the first saved."""

    PLAIN = ""
    FIRST = "first"
    SECOND = "second"


@dataclass(frozen=True, order=True)
class RunSpec:
    problem: str
    planner: str
    seed: int
    time_limit: float
    phase: Phase = Phase.PLAIN

    @property
    def key(self) -> tuple[str, str, int, float, str]:
        return (self.problem, self.planner, self.seed, float(self.time_limit), self.phase)


#: the file in a bench folder that records the options it was run with
OPTIONS_FILE = "bench.json"


def stored_options(out: Path) -> PaperOptions | None:
    """The :class:`PaperOptions` a bench folder was run with (its ``bench.json``; ``None``
    when there is none or it is unreadable): resuming or summarising a folder without
    ``--profile`` starts from them, not from the ``quick`` profile's."""
    try:
        data = json.loads((out / OPTIONS_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    kw: dict[str, Any] = {}
    for f in fields(PaperOptions):
        if f.name in data:
            v = data[f.name]
            kw[f.name] = tuple(v) if isinstance(v, list) else v
    try:
        return PaperOptions(**kw)
    except TypeError:
        return None


def plan_runs(options: PaperOptions) -> list[RunSpec]:
    """Every run of ``options``, in submission order (cheap problems first, seeds
    interleaved across planners so a partial bench already compares planners)."""
    tl_exp = max(options.time_limits)

    def pair(problem: str, planner: str, tl: float) -> bool:
        return (problem in options.experience_problems and planner in EXPERIENCE_PLANNERS
                and tl == tl_exp)

    specs: list[RunSpec] = []
    for problem in options.problems:
        for tl in options.time_limits:
            for seed in range(options.runs):
                for planner in options.planners:
                    specs.append(RunSpec(problem, planner, seed, float(tl),
                                         Phase.FIRST if pair(problem, planner, tl)
                                         else Phase.PLAIN))
    specs += [replace(s, phase=Phase.SECOND) for s in specs if s.phase is Phase.FIRST]
    return specs


def read_runs(path: Path) -> list[dict[str, Any]]:
    """The records of ``runs.jsonl`` (a torn last line from a killed bench is skipped)."""
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def pending_runs(specs: Sequence[RunSpec], done: Sequence[dict[str, Any]]) -> list[RunSpec]:
    """The specs not finished yet (resume: finished runs are never redone)."""
    finished = {run_key(r) for r in done}
    return [s for s in specs if s.key not in finished]


def git_commit(repo: Path | None = None) -> str:
    """``HEAD`` of the source tree, ``-dirty`` when tracked files differ (``unknown`` outside
    a git checkout)."""
    repo = repo or Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True,
                              text=True, check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=repo, capture_output=True, text=True, check=True,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores ({cpu}), "
            f"Python {platform.python_version()}, host {platform.node()}")


# -- executors ----------------------------------------------------------------------------
class EmbeddedExecutor:
    """A loopback farm in this process: the coordinator's dispatcher plus ``workers`` worker
    processes; each run is planned in its own thread on the shared backend by one
    :class:`~folifarm.api.Solver` (what the coordinator's ``plan`` does for a request, and
    its one problem/roadmap cache), so runs are problems in flight at once. Speculative
    runs plan for ``workers`` workers, pinned, so that a run reproduces."""

    def __init__(self, workers: int, experience_root: Path) -> None:
        from folifarm.api import Solver
        from folifarm.farm import embedded_farm

        self.workers = workers
        self.farm = embedded_farm(workers)
        self.farm.wait_for_workers(workers, timeout=120)
        self.solver = Solver(backend=self.farm)
        self.experience_root = experience_root

    def experience_dir(self, spec: RunSpec) -> Path:
        return self.experience_root / f"{spec.problem}--{spec.planner}--s{spec.seed}"

    def run(self, spec: RunSpec, options: PaperOptions) -> dict[str, Any]:
        problem = self.solver.problem(spec.problem)
        exp_dir = None
        if spec.phase is not Phase.PLAIN:
            exp_dir = self.experience_dir(spec)
            if spec.phase is Phase.FIRST and exp_dir.exists():
                shutil.rmtree(exp_dir)  # a first run redone after a crash starts empty
            exp_dir.mkdir(parents=True, exist_ok=True)
        # a second run must load the first's counts and does not save its own
        result = self.solver.cache.solve(
            problem, spec.planner, self.farm.backend, solve_options(spec, options, self.workers),
            experience=exp_dir, save_experience=spec.phase is Phase.FIRST,
            require_experience=spec.phase is Phase.SECOND)
        return _checked(result.summary(), result.to_json_dict() if result.success else None,
                        problem)

    def close(self) -> None:
        self.farm.close()


class RemoteExecutor:
    """An existing farm at ``endpoint``: each run is a ``<p>/plan`` request."""

    def __init__(self, endpoint: str, prefix: str | None) -> None:
        from folifarm.client import FarmClient
        from folifarm.shared.zenoh_config import ZenohFlags

        flags = ZenohFlags(prefix=prefix) if prefix else ZenohFlags()
        from folifarm.coordinator.solving import SolveCache

        self.client = FarmClient.connect(endpoint, flags=flags)
        self.cache = SolveCache()
        self.workers = len(self.client.wait_for_workers(1, timeout=30).alive_workers)

    def run(self, spec: RunSpec, options: PaperOptions) -> dict[str, Any]:
        if spec.phase is not Phase.PLAIN:
            raise FolifarmError("experience pairs need the embedded farm (drop --connect)")
        timeout = 3600.0 if options.wall_limit is None else 4 * options.wall_limit + 120
        o = solve_options(spec, options, self.workers)
        reply = self.client.request(spec.problem, planner=spec.planner,
                                  max_loops=o.max_loops, time_limit=o.time_limit, rho=o.rho,
                                  seed=o.seed, wall_limit=o.wall_limit,
                                  speculative=o.speculative, timeout=timeout)
        problem = self.cache.problem(spec.problem)
        return _checked(dict(reply.summary), reply.result if reply.success else None, problem)

    def close(self) -> None:
        self.client.close()


def solve_options(spec: RunSpec, options: PaperOptions, workers: int) -> Any:
    """The :class:`~folifarm.coordinator.solving.SolveOptions` of one run: the bench's loop
    limits and loop choice, the run's seed and time limit, speculation planned for the
    farm's ``workers`` (pinned: the live count would make runs depend on when workers
    joined); every other value the one default."""
    from folifarm.coordinator.solving import SolveOptions

    return SolveOptions(seed=spec.seed, time_limit=spec.time_limit,
                        wall_limit=options.wall_limit, max_loops=options.max_loops,
                        speculative=options.speculative, speculative_workers=max(1, workers))


def _checked(summary: dict[str, Any], plan: dict[str, Any] | None, problem: Any
             ) -> dict[str, Any]:
    """``summary`` with ``plan_check``: ``ok``, the first defect of the re-checked plan, or
    ``""`` (no plan)."""
    if plan is None:
        return {**summary, "plan_check": ""}
    from folifarm.bench.plan_check import check_plan

    # "plan": kept by --validate's PlanSaver (record_of reads only the summary's fields)
    return {**summary, "plan_check": check_plan(plan, problem) or "ok", "plan": plan}


# -- the bench ----------------------------------------------------------------------------
class OutputGoneError(FolifarmError):
    """The bench's output folder was moved, deleted or replaced while it ran."""


def _identity(directory: Path) -> tuple[int, int] | None:
    try:
        st = directory.stat()
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


@dataclass
class _Writer:
    """Appends records to ``runs.jsonl``; refuses (:class:`OutputGoneError`) once the output
    folder is no longer the one the bench started in (a run's experience folder would
    otherwise recreate it, and the finished runs would silently start over in it)."""

    path: Path
    lock: threading.Lock = field(default_factory=threading.Lock)
    folder: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        self.folder = _identity(self.path.parent)

    def check(self) -> None:
        if _identity(self.path.parent) != self.folder:
            raise OutputGoneError(
                f"the output folder {self.path.parent} was moved or deleted while the bench "
                "ran; the finished runs are in runs.jsonl wherever it went (rerun with --out "
                "pointing there to resume)")

    def write(self, record: dict[str, Any]) -> None:
        line = json.dumps(record, sort_keys=True) + "\n"
        with self.lock:
            self.check()
            try:
                with self.path.open("a") as f:
                    f.write(line)
                    f.flush()
                    os.fsync(f.fileno())
            except OSError as exc:
                raise OutputGoneError(f"cannot append to {self.path}: {exc}") from None


def record_of(spec: RunSpec, summary: dict[str, Any] | None, *, options: PaperOptions,
              workers: int, commit: str, machine: str, error: str = "") -> dict[str, Any]:
    """One ``runs.jsonl`` line from a run's :meth:`PlanResult.summary` (or an error)."""
    s = summary or {}
    attempted = int(s.get("tasks_attempted", 0))
    failed = int(s.get("tasks_failed", 0))
    check = str(s.get("plan_check", ""))
    # a solved run whose plan fails the independent re-check is a failure
    invalid = bool(s.get("success", False)) and check not in ("", "ok")
    status = "error" if error else ("invalid_plan" if invalid else s.get("status", "error"))
    return {
        "problem": spec.problem, "planner": spec.planner, "seed": spec.seed,
        "time_limit": spec.time_limit, "phase": spec.phase.value,
        "success": bool(s.get("success", False)) and not invalid,
        "status": status, "plan_check": check,
        "loops": int(s.get("loops", 0)),
        "tasks_attempted": attempted, "tasks_failed": failed,
        "failed_task_fraction": failed / attempted if attempted else None,
        "grasp_tasks_attempted": int(s.get("grasp_tasks_attempted", 0)),
        "grasp_tasks_failed": int(s.get("grasp_tasks_failed", 0)),
        "wall_seconds": float(s.get("wall_seconds", 0.0)),
        "task_planner_seconds": float(s.get("task_planner_seconds", 0.0)),
        "motion_planner_seconds": float(s.get("motion_planner_seconds", 0.0)),
        "path_length": float(s.get("path_length", 0.0)),
        "max_loops": options.max_loops, "wall_limit": options.wall_limit,
        "speculative": options.speculative, "workers": workers, "commit": commit,
        "machine": machine, "error": error,
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def run_paper_bench(options: PaperOptions, out: Path,
                    executor_factory: Callable[[], Any] | None = None, *,
                    summary_only: bool = False) -> dict[str, Any]:
    """Run every pending run of ``options`` into ``out`` and write the summary; returns
    ``summary.json``'s content. ``summary_only``: run nothing, summarise the finished runs
    (a partial bench)."""
    from tqdm import tqdm

    from folifarm.bench.paper_report import write_outputs

    out.mkdir(parents=True, exist_ok=True)
    runs_path = out / "runs.jsonl"
    specs = plan_runs(options)
    done = read_runs(runs_path)
    keys = {s.key for s in specs}
    other = [r for r in done if run_key(r) in keys
             and bool(r.get("speculative", False)) is not options.speculative]
    if other and not summary_only:  # resuming must not mix the two loops in one table
        raise FolifarmError(
            f"{out} holds {len(other)} runs planned with speculative dispatch "
            f"{'off' if options.speculative else 'on'}; resume it "
            f"{'without' if options.speculative else 'with'} --speculative, or use another "
            "--out")
    todo = [] if summary_only else pending_runs(specs, done)
    commit, machine = git_commit(), machine_description()
    if summary_only and done:  # the summary names the code that produced the runs
        commit, machine = str(done[-1].get("commit", commit)), str(done[-1].get("machine",
                                                                                machine))
    if not (summary_only and (out / OPTIONS_FILE).is_file()):  # the record of what ran
        (out / OPTIONS_FILE).write_text(json.dumps(
            {**{k: v for k, v in asdict(options).items()}, "commit": commit,
             "machine": machine, "total_runs": len(specs),
             "finished_runs": len(specs) - len(pending_runs(specs, done))
             if summary_only else len(specs)}, indent=2, default=str))
    wanted = {s.key for s in specs}
    from folifarm.bench import paper_validate as pv  # --validate: the hooks below only

    checks = options.validate and not summary_only and bool(pv.pending(out, wanted))
    if todo or checks:
        executor = executor_factory() if executor_factory else _default_executor(options, out)
        if options.validate:
            executor = pv.PlanSaver(executor, out)
        try:
            if todo:
                _run_all(todo, options, executor, _Writer(runs_path), commit, machine,
                         tqdm(total=len(specs), initial=len(specs) - len(todo),
                              desc="bench paper", unit="run", disable=not options.progress,
                              smoothing=0.1))
            if options.validate and not summary_only:
                pv.validate_runs(out, wanted, executor, progress=options.progress)
        finally:
            executor.close()
    records = [r for r in read_runs(runs_path) if run_key(r) in wanted]
    validated = options.validate or (out / pv.VALIDATION_FILE).is_file()
    if validated:
        records = pv.merge_validation(out, records)
    summary = write_outputs(records, out, options, commit=commit, machine=machine)
    return pv.add_to_summary(out, summary, records) if validated else summary


def _default_executor(options: PaperOptions, out: Path) -> Any:
    if options.connect:
        return RemoteExecutor(options.connect, options.prefix)
    return EmbeddedExecutor(options.workers or os.cpu_count() or 1, out / "experience")


def _run_all(todo: list[RunSpec], options: PaperOptions, executor: Any, writer: _Writer,
             commit: str, machine: str, bar: Any) -> None:
    """Keep ``in_flight`` runs going; an experience pair's second run starts only after its
    first has finished (it loads what the first saved)."""
    in_flight = max(1, options.in_flight or getattr(executor, "workers", 1))
    queue = list(todo)
    first_pending = {s.key for s in todo if s.phase is Phase.FIRST}
    running: dict[Future, RunSpec] = {}

    def one(spec: RunSpec) -> dict[str, Any]:
        try:
            summary = executor.run(spec, options)
            return record_of(spec, summary, options=options, workers=executor.workers,
                             commit=commit, machine=machine)
        except Exception as exc:  # one failed run must not stop the bench
            msg = f"{type(exc).__name__}: {exc}"
            if not isinstance(exc, FolifarmError):
                msg += " | " + traceback.format_exc(limit=3).replace("\n", " ")
            return record_of(spec, None, options=options, workers=executor.workers,
                             commit=commit, machine=machine, error=msg)

    def ready(spec: RunSpec) -> bool:
        return (spec.phase is not Phase.SECOND
                or replace(spec, phase=Phase.FIRST).key not in first_pending)

    with ThreadPoolExecutor(max_workers=in_flight, thread_name_prefix="bench-run") as pool:
        try:
            while queue or running:
                while len(running) < in_flight:
                    nxt = next((s for s in queue if ready(s)), None)
                    if nxt is None:
                        break
                    queue.remove(nxt)
                    running[pool.submit(one, nxt)] = nxt
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in finished:
                    spec = running.pop(fut)
                    record = fut.result()
                    writer.write(record)
                    if spec.phase is Phase.FIRST:
                        first_pending.discard(spec.key)
                    bar.set_postfix_str(f"{spec.problem}/{spec.planner} "
                                        f"{'ok' if record['success'] else record['status']}",
                                        refresh=False)
                    bar.update()
        finally:
            bar.close()
