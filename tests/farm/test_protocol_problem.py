"""docs/protocol.md's `problem` example, run as written: its bytes (built with msgpack and
the standard library only, no folifarm) decode to the problem it describes, a real
coordinator on loopback accepts them, and bad variants are refused naming the field
(issue 15 items 1 and 2)."""

from __future__ import annotations

import copy
import re
import struct
from collections.abc import Iterator
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from folifarm.farm import Farm
from folifarm.shared.problem import FoliationKind, Problem

from .conftest import make_farm

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def doc_example() -> dict:
    """Execute the doc's marked example block; its namespace (``problem``, ``request``…)."""
    text = DOC.read_text()
    m = re.search(r"<!-- example: problem_bytes -->\n```python\n(.*?)```", text, re.S)
    assert m, "the example block is missing from docs/protocol.md"
    ns: dict = {}
    exec(compile(m.group(1), str(DOC), "exec"), ns)  # noqa: S102 - our own document
    return ns


def _nd(values, shape, dtype="<f8") -> dict:
    return doc_example()["nd"](values, shape, dtype)


def _envelope(body: dict) -> bytes:
    return msgpack.packb({"schema": 1, "type": "problem", "body": body}, use_bin_type=True)


def _request(problem_bytes: bytes | None = None, name: str | None = None) -> bytes:
    return msgpack.packb({"schema": 1, "type": "plan_request", "body": {
        "problem_name": name, "problem_bytes": problem_bytes, "planner": "mtg",
        "max_loops": 10, "time_limit": 2.0, "rho": 0.0, "seed": 0}}, use_bin_type=True)


def test_doc_example_decodes_to_what_it_says() -> None:
    ns = doc_example()
    p = Problem.from_bytes(ns["problem_bytes"], allow_files=False)
    assert p.name == "my-reach" and p.robot.name == "panda" and p.cache_key == "my-reach"
    assert "finger_opening" not in ns["problem"] and p.finger_opening == 0.04  # optional
    (fol,) = p.foliations
    assert fol.kind is FoliationKind.PLACEMENT and fol.coparams.shape == (1, 4, 4)
    np.testing.assert_array_equal(fol.coparams[0][:3, 3], [0.5, -0.23, 0.005])
    np.testing.assert_array_equal(p.start.q, ns["HOME"])
    np.testing.assert_array_equal(p.goal.q, ns["GOAL"])
    assert p.intersections == () and p.scene.supports[0].height == 0.0
    # folifarm's own encoder writes a message the same decoder reads back identically
    again = Problem.from_bytes(p.to_bytes())
    np.testing.assert_array_equal(again.foliations[0].coparams, fol.coparams)
    assert msgpack.unpackb(ns["request"])["body"]["problem_bytes"] == ns["problem_bytes"]
    assert struct.calcsize("<7d") == len(_nd([0.0] * 7, [7])["__nd__"][2])


@pytest.fixture(scope="module")
def coordinator() -> Iterator[tuple[Farm, zenoh.Session]]:
    """A real coordinator (no workers: what is tested is what it accepts) and a raw
    zenoh client session, as a program in another language would open it."""
    farm = make_farm(0)
    s = zenoh.open(zenoh.Config.from_json5(
        f'{{mode: "client", connect: {{endpoints: ["{farm.endpoint}"]}}, '
        'scouting: {multicast: {enabled: false}}}'))
    yield farm, s
    s.close()
    farm.close()


def _ask(coordinator, payload: bytes) -> tuple[bool, dict]:
    farm, s = coordinator
    replies = list(s.get(farm.coordinator.keys.plan, payload=payload, timeout=60))
    assert len(replies) == 1
    ok = replies[0].ok is not None
    msg = msgpack.unpackb((replies[0].ok if ok else replies[0].err).payload.to_bytes())
    assert msg["type"] == ("plan_reply" if ok else "error")
    return ok, msg["body"]


def test_coordinator_plans_the_doc_problem_until_motion(coordinator) -> None:
    """Accepted and planned: with the goal on a second placement that no intersection
    reaches, the task planner answers ``no_sequence`` at once (no worker needed)."""
    problem = copy.deepcopy(doc_example()["problem"])
    second = copy.deepcopy(problem["foliations"][0])
    second["name"] = "elsewhere"
    problem["foliations"].append(second)
    problem["goal"][0] = 1
    ok, body = _ask(coordinator, _request(_envelope(problem)))
    assert ok, body
    s = body["summary"]
    assert s["problem"] == "my-reach" and s["status"] == "no_sequence" and s["loops"] == 0
    assert s["message"] and s["total_seconds"] >= s["wall_seconds"]


@pytest.mark.parametrize("change, code, words", [
    ("body alone", "malformed", "schema version None, expected 1"),
    ("mesh obstacle", "malformed", "problem.scene.obstacles[1].mesh"),
    ("six joints", "malformed", "problem.start[2]: expected 7 finite joint values"),
    ("co-parameter out of range", "malformed", "problem.goal[0:2]: co-parameter index 3"),
    ("bad similarity", "malformed", "problem.foliations[0].similarity"),
    ("missing field", "malformed", "missing field 'cache_key'"),
    ("a path as the name", "unknown_problem", "unknown problem"),
])
def test_bad_problems_are_refused_naming_the_field(coordinator, change: str, code: str,
                                                   words: str, tmp_path: Path) -> None:
    problem = copy.deepcopy(doc_example()["problem"])
    payload = None
    if change == "body alone":
        payload = _request(msgpack.packb(problem, use_bin_type=True))
    elif change == "mesh obstacle":
        mesh = tmp_path / "part.stl"
        mesh.write_text("solid part\nendsolid part\n")
        problem["scene"]["obstacles"].append({"name": "part", "mesh": {"file": str(mesh)},
                                              "xyz": [0.5, 0.4, 0.1]})
    elif change == "six joints":
        problem["start"][2] = _nd([0.0] * 6, [6])
    elif change == "co-parameter out of range":
        problem["goal"][1] = 3
    elif change == "bad similarity":
        problem["foliations"][0]["similarity"] = _nd([1.0, 0.0], [1, 2])
    elif change == "missing field":
        del problem["cache_key"]
    else:
        payload = _request(name=str(DOC))  # an existing file on the coordinator's machine
    ok, body = _ask(coordinator, payload or _request(_envelope(problem)))
    assert not ok and body["code"] == code and words in body["message"], body


@pytest.mark.slow
def test_doc_request_solves_on_a_farm() -> None:
    """The doc's ``request`` bytes, sent unchanged, are planned by a real worker."""
    ns = doc_example()
    with make_farm(1) as farm:
        s = zenoh.open(zenoh.Config.from_json5(
            f'{{mode: "client", connect: {{endpoints: ["{farm.endpoint}"]}}, '
            'scouting: {multicast: {enabled: false}}}'))
        try:
            ok, body = _ask((farm, s), ns["request"])
        finally:
            s.close()
    assert ok, body
    assert body["summary"]["success"] and body["summary"]["problem"] == "my-reach"
    (step,) = body["result"]["tasks"]
    assert step["kind"] == "placement" and step["manifold"] == "on_table[0]"
    np.testing.assert_allclose(step["path"][0], ns["HOME"], atol=1e-9)
    np.testing.assert_allclose(step["path"][-1], ns["GOAL"], atol=1e-9)


def test_client_json_error_carries_the_farm_code(coordinator, capsys, built_problems) -> None:
    """``folifarm client solve --json``: a farm's refusal is a JSON object on stdout with the
    farm's error code (issue 15 item 3)."""
    import json

    from folifarm.cli import main

    built_problems("simple")
    farm, _ = coordinator
    rc = main(["client", "solve", "simple", "--planner", "astar", "--json", "--connect",
               farm.endpoint, "--prefix", farm.coordinator.keys.prefix, "--timeout", "60"])
    captured = capsys.readouterr()
    assert rc == 2
    err = json.loads(captured.out.strip().splitlines()[-1])
    assert err["success"] is False and err["error"] == "unknown_planner", err
    assert "astar" in err["message"] and "astar" in captured.err
