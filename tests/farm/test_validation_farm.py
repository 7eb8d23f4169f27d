"""Execution checks as a farm job (issue 13 item 4): ``folifarm validate --connect`` on a
real loopback farm (a real worker process, its SAPIEN simulation process), bad input answered
with an error naming what is wrong while the worker keeps serving, and ``bench paper
--validate``'s records."""

from __future__ import annotations

import copy
import json
import os
import secrets
import threading
from pathlib import Path

import pytest

from folifarm.cli import main
from folifarm.farm import Farm
from folifarm.shared.messages import ErrorCode, ErrorReply
from folifarm.shared.replies import payload_of
from folifarm.shared.validation import ValidateReply, ValidateRequest
from folifarm.shared.zenoh_config import ZenohFlags, ZenohMode, open_session
from folifarm.validation_client import FarmValidator, PlanCheck, ValidationError

from .conftest import make_farm


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory, built_problems) -> tuple[Path, dict]:
    """A seeded solve of ``simple`` (the plan of ``tests/workers/sim/test_execute.py``)."""
    built_problems("simple")
    path = tmp_path_factory.mktemp("plans") / "simple.json"
    assert main(["solve", "simple", "--local", "--seed", "1", "--max-loops", "40", "--json",
                 "--out", str(path)]) == 0
    return path, json.loads(path.read_text())


@pytest.fixture(scope="module")
def farm1():
    f = make_farm(1)
    yield f
    f.close()


def _argv(farm: Farm) -> list[str]:
    return ["--connect", farm.endpoint, "--prefix", farm.coordinator.keys.prefix]


def _json_out(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_seeded_plan_executes_on_a_worker_as_it_does_here(farm1, plan_file, capsys) -> None:
    path, _ = plan_file
    capsys.readouterr()
    assert main(["validate", str(path), "--json"]) == 0
    here = _json_out(capsys)
    assert main(["validate", str(path), "--json", *_argv(farm1)]) == 0
    there = _json_out(capsys)
    assert there["executed"] is True and there["failures"] == []
    for k in ("max_tracking_error_rad", "max_object_tilt_deg",
              "object_final_position_error_m", "trajectory_seconds", "sim_seconds"):
        assert there[k] == pytest.approx(here[k], rel=1e-6, abs=1e-9), k
    assert set(there) == set(here)
    assert main(["validate", str(path), *_argv(farm1)]) == 0
    text = capsys.readouterr().out
    assert "executes under physics" in text and ", worker " in text
    assert "unauthenticated" in text  # a plain farm: said plainly (issue 26)


@pytest.mark.slow
def test_corrupted_plans_fail_with_the_field_named(farm1, plan_file, push_into_table,
                                                    tmp_path: Path,
                                                    capsys) -> None:
    path, raw = plan_file
    # a waypoint pushed into the table: the physics check fails on contacts, exit 1
    bad = copy.deepcopy(raw)
    i, _ = push_into_table(bad["tasks"])
    f = tmp_path / "into-table.json"
    f.write_text(json.dumps(bad))
    capsys.readouterr()
    assert main(["validate", str(f), "--json", *_argv(farm1)]) == 1
    report = _json_out(capsys)
    assert report["executed"] is False
    assert "unexpected_contacts" in {x["check"] for x in report["failures"]}
    assert any(c["obstacle"] == "table" and c["task"] == i
               for c in report["unexpected_contacts"])
    # a malformed plan sent as it is (the client does not parse it): the worker names the
    # field, exit 2, and keeps serving
    validator = _validator(farm1)
    problem_bytes_plan = copy.deepcopy(raw)
    problem_bytes_plan["tasks"][1]["path"] = [[0.0, 1.0]]
    from folifarm.coordinator.construction import load_problem

    problem = load_problem("simple")
    with pytest.raises(ValidationError, match=r"tasks\[1\]\.path") as e:
        validator.check(PlanCheck(json.dumps(problem_bytes_plan).encode(), problem))
    assert e.value.code is ErrorCode.MALFORMED and e.value.exit_code == 2
    with pytest.raises(ValidationError, match=r"tasks\[2\]\.foliation"):
        other = copy.deepcopy(raw)
        other["tasks"][2]["foliation"] = "no-such-foliation"
        validator.check(PlanCheck(json.dumps(other).encode(), problem))
    with pytest.raises(ValidationError, match="plan_json"):
        validator.check(PlanCheck(b"{not json", problem))
    with pytest.raises(ValidationError, match="unknown_problem"):
        validator.check(PlanCheck(path.read_bytes(), None, problem_key="0123456789abcdef0123"))
    # still serving: the good plan executes on the same worker
    assert validator.check(PlanCheck(path.read_bytes(), problem)).report.executed


def _validator(farm: Farm) -> FarmValidator:
    backend = farm.backend
    return FarmValidator(farm.coordinator.session, farm.coordinator.keys,
                         lambda: [w.worker_id for w in backend.status().alive_workers],
                         timeout=120.0)


@pytest.mark.slow
def test_garbage_and_a_full_queue_get_error_replies(farm1, plan_file) -> None:
    path, _ = plan_file
    (wid,) = [w.worker_id for w in farm1.backend.status().alive_workers]
    key = farm1.coordinator.keys.validate(wid)
    session = open_session(ZenohFlags(connect=(farm1.endpoint,), mode=ZenohMode.CLIENT))
    try:
        def ask(payload: bytes) -> ErrorReply | ValidateReply:
            (reply,) = list(session.get(key, payload=payload, timeout=120.0))
            if reply.ok is not None:
                return ValidateReply.decode(payload_of(reply.ok))
            return ErrorReply.decode(payload_of(reply.err))

        err = ask(b"\x00garbage")
        assert isinstance(err, ErrorReply) and err.code is ErrorCode.MALFORMED
        # the farm's own problem key: the worker holds it (from jobs) or fetches it
        from folifarm.coordinator.construction import load_problem

        pkey = farm1.backend.register_problem(load_problem("simple"))
        req = ValidateRequest(secrets.token_hex(4), path.read_bytes(), problem_key=pkey)
        # one slot + a queue of 4: a burst of 7 gets at least one `busy` at once
        answers: list = []
        threads = [threading.Thread(target=lambda: answers.append(ask(req.encode())))
                   for _ in range(7)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(300)
        codes = [a.code for a in answers if isinstance(a, ErrorReply)]
        reports = [a for a in answers if isinstance(a, ValidateReply)]
        assert ErrorCode.BUSY in codes and set(codes) == {ErrorCode.BUSY}
        assert reports and all(r.report.executed and r.worker_id == wid for r in reports)
    finally:
        session.close()


@pytest.mark.slow  # ~30 s on 2 cores: a 2-worker farm, two solves and two checks of simple
def test_bench_paper_validate_records_each_run(tmp_path: Path, built_problems) -> None:
    built_problems("simple")
    out = tmp_path / "bench"
    assert main(["bench", "paper", "--profile", "smoke", "--planners", "mtg,mdp",
                 "--workers", "2", "--validate", "--out", str(out), "--no-progress",
                 "--no-plots"]) == 0
    records = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert len(records) == 2
    for r in records:
        v = r["validation"]
        assert v["status"] == ("executed" if r["success"] else "no_plan"), v
    lines = [json.loads(x) for x in (out / "validation.jsonl").read_text().splitlines()]
    assert len(lines) == sum(r["success"] for r in records)
    assert len({x["worker"] for x in lines}) >= 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["validation"]["executed"] == sum(r["success"] for r in records)
    assert "Execution check under physics" in (out / "summary.md").read_text()
    assert sorted(p.name for p in (out / "plans").iterdir()) == sorted(
        f"simple--{r['planner']}--s0--t2--plain.json" for r in records if r["success"])


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_mid_check(sims: set[int], before: float, what: str) -> None:
    """Wait until the worker's (otherwise idle: blocked on its pipe) simulation processes
    have run 0.2 s of CPU since ``before`` was read: a check is being executed there. A
    signal of the check itself, not a guess at how long a loaded machine takes to start it."""
    from .conftest import wait_until

    wait_until(lambda: sum(_cpu_seconds(p) for p in sims) - before >= 0.2, 60, what)


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            continue
    return out


@pytest.mark.slow
def test_a_killed_simulation_costs_one_check_not_the_worker(farm1, plan_file) -> None:
    """SIGKILL the worker's simulation process mid-check: that check is answered
    ``sim_failed``, the worker keeps its jobs loop and heartbeats, the next check runs in a
    fresh simulation process. The killed check is slowed down (several seconds) and the
    kill waits for the simulation process to be running it."""
    import signal

    from folifarm.coordinator.construction import load_problem
    from folifarm.shared.validation import ValidationLimits

    from .conftest import wait_until

    path, _ = plan_file
    validator = _validator(farm1)
    problem = load_problem("simple")
    check = PlanCheck(path.read_bytes(), problem)
    slow = PlanCheck(path.read_bytes(), problem,
                     limits=ValidationLimits(velocity_scale=0.1, acceleration_scale=0.1))
    assert validator.check(check).report.executed  # the simulation process is up
    (proc,) = farm1.processes
    before = _children(proc.pid)
    assert before, "the worker has no simulation process"
    cpu = sum(_cpu_seconds(p) for p in before)
    result: list = []
    t = threading.Thread(target=lambda: result.append(_try(validator, slow)))
    t.start()
    _wait_mid_check(before, cpu, "the check to run in the simulation process")
    for pid in before:
        os.kill(pid, signal.SIGKILL)
    t.join(120)
    (r,) = result
    assert isinstance(r, ValidationError) and r.code is ErrorCode.SIM_FAILED, r
    assert "died" in str(r)
    assert proc.is_alive()
    wid = farm1.backend.status().alive_workers[0].worker_id
    wait_until(lambda: any(w.worker_id == wid and w.seconds_since_heartbeat < 1.0
                           for w in farm1.backend.status().alive_workers), 10, "heartbeat")
    assert validator.check(check).report.executed
    assert _children(proc.pid) and not (_children(proc.pid) & before)


def _try(validator: FarmValidator, check: PlanCheck):
    try:
        return validator.check(check)
    except ValidationError as exc:
        return exc


@pytest.mark.slow
def test_motion_jobs_run_while_the_same_worker_checks_a_plan(farm1, plan_file) -> None:
    """The check runs beside the job loop: a one-worker farm plans motion jobs to the end
    while its worker is busy with a (slowed-down, several seconds) execution check."""
    import time

    from folifarm.coordinator.construction import load_problem
    from folifarm.shared.validation import ValidationLimits

    from .conftest import quick_jobs

    path, _ = plan_file
    problem = load_problem("simple")
    validator = _validator(farm1)
    assert validator.check(PlanCheck(path.read_bytes(), problem)).report.executed  # sim up
    (proc,) = farm1.processes
    sims = _children(proc.pid)
    assert sims, "the worker has no simulation process"
    cpu = sum(_cpu_seconds(p) for p in sims)
    slow = PlanCheck(path.read_bytes(), problem,
                     limits=ValidationLimits(velocity_scale=0.1, acceleration_scale=0.1))
    done: list[float] = []
    t = threading.Thread(target=lambda: (validator.check(slow), done.append(
        time.monotonic())))
    t.start()
    _wait_mid_check(sims, cpu, "the check to run in the simulation process")
    outcomes = farm1.backend.solve_jobs(problem, quick_jobs(problem, 3),
                                        lambda *a: None)
    jobs_done = time.monotonic()
    t.join(300)
    assert all(o.result is not None and o.result.solved for o in outcomes)
    assert done and jobs_done < done[0], "the motion jobs waited for the check"


@pytest.mark.slow
def test_a_killed_worker_leaves_no_simulation_process(plan_file) -> None:
    """SIGKILL a worker whose (idle) simulation process is up: the simulation process exits
    too (the end of its pipe; mid-check, its lifeline), so checks leave no orphans."""
    import os
    import signal

    from folifarm.coordinator.construction import load_problem

    from .conftest import wait_until

    path, _ = plan_file
    farm = make_farm(1)
    try:
        assert _validator(farm).check(PlanCheck(path.read_bytes(),
                                                load_problem("simple"))).report.executed
        (proc,) = farm.processes
        sims = _children(proc.pid)
        assert sims
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(10)

        def gone() -> bool:
            return all(not Path(f"/proc/{p}").exists() or
                       Path(f"/proc/{p}/stat").read_text().split()[2] == "Z" for p in sims)

        wait_until(gone, 15, "the simulation process to exit")
    finally:
        farm.close()
