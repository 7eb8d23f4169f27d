"""MPLib's planner behind a pipe: the process ``folifarm bench mbm`` talks to (run as a script).

MPLib 0.2.1 (the registry's latest) is built against numpy 1 (``numpy<2``) and crashes
(segmentation fault in ``ArticulatedModel``) in an interpreter holding numpy 2, which the
project's Pinocchio/Coal wheels need. So the peer runs in its own interpreter (a virtual
environment with ``pip install mplib``), started by :mod:`folifarm.bench.mplib_peer` as
``PYTHON mplib_worker.py``. This file imports only the standard library, numpy and mplib
(never ``folifarm``), so it runs in that environment unchanged.

Protocol: one JSON object per line on stdin, one JSON reply per line on stdout.

- ``{"op": "setup", "urdf", "srdf", "package_dir"}``: the Panda as MPLib loads it. The URDF's
  ``package://`` paths are rewritten relative to a private copy of the URDF (MPLib joins
  mesh paths to the URDF's folder) next to a link to ``package_dir``; move group
  ``panda_hand`` (the seven arm joints; the fingers are not planned).
- ``{"op": "scene", "finger_opening", "obstacles": [{name, kind, size|radius,length|mesh,
  scale, pose (4x4, base frame)}]}``: replaces the world's objects and sets both fingers to
  the opening (m per finger) through ``set_qpos(q, full=True)``; the reply says what MPLib's
  ``plan_qpos(fix_joint_limits=True)`` default would have made of it (``np.clip`` of the full
  configuration to the URDF limits: the fingers' 0.04 m).
- ``{"op": "check", "q": [[7 rad] ...]}``: ``[bool]`` in collision (MPLib's FCL world with the
  SRDF's allowed pairs), for the agreement test.
- ``{"op": "plan", "start", "goal", "time_limit", "range", "simplify", "topp_step"}``: OMPL
  RRTConnect through MPLib's ``OMPLPlanner.plan`` without simplification (what
  ``plan_qpos(..., simplify=False)`` runs), then, when asked, ``OMPLPlanner.simplify_path`` of
  that raw path and MPLib's ``Planner.TOPP`` (the time-parameterised output ``plan_qpos``
  returns: positions every ``topp_step`` s). Each step is timed on its own.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

_PLANNER = None  # mplib.Planner of the set-up


def _setup(msg: dict) -> dict:
    global _PLANNER
    import mplib

    urdf = Path(msg["urdf"])
    tmp = Path(tempfile.mkdtemp(prefix="folifarm-mplib-"))
    link = tmp / "pkg"
    os.symlink(msg["package_dir"], link)
    (tmp / "robot.urdf").write_text(re.sub("package://", "pkg/", urdf.read_text()))
    _PLANNER = mplib.Planner(str(tmp / "robot.urdf"), "panda_hand", srdf=msg["srdf"])
    return {"version": getattr(mplib, "__version__", "?"), "numpy": np.__version__,
            "joints": list(_PLANNER.user_joint_names),
            "joint_limits": np.asarray(_PLANNER.joint_limits).tolist()}


def _geometry(o: dict):
    from mplib.collision_detection import fcl

    kind = o["kind"]
    if kind == "box":
        return fcl.Box(*[float(v) for v in o["size"]])
    if kind == "cylinder":
        return fcl.Cylinder(float(o["radius"]), float(o["length"]))
    if kind == "sphere":
        return fcl.Sphere(float(o["radius"]))
    if kind == "mesh":
        return fcl.load_mesh_as_BVH(o["mesh"], np.asarray(o["scale"], dtype=float))
    raise ValueError(f"obstacle {o.get('name')!r}: unknown kind {kind!r}")


_NAMES: list[str] = []


def _scene(msg: dict) -> dict:
    from mplib.collision_detection import fcl
    from mplib.pymp import Pose

    p = _PLANNER
    for name in _NAMES:
        p.planning_world.remove_object(name)
    _NAMES.clear()
    for o in msg["obstacles"]:
        obj = fcl.FCLObject(o["name"], Pose(np.asarray(o["pose"], dtype=float)),
                            [fcl.CollisionObject(_geometry(o))], [Pose()])
        p.planning_world.add_object(obj)
        _NAMES.append(o["name"])
    q = np.asarray(p.robot.get_qpos(), dtype=float).copy()
    q[7:] = float(msg["finger_opening"])
    p.robot.set_qpos(q, True)
    clipped = np.clip(q, p.joint_limits[:, 0], p.joint_limits[:, 1])
    return {"fingers_set": np.asarray(p.robot.get_qpos())[7:].tolist(),
            "fingers_if_fix_joint_limits": clipped[7:].tolist()}


def _set_arm(q7: np.ndarray) -> None:
    q = np.asarray(_PLANNER.robot.get_qpos(), dtype=float).copy()
    q[:7] = q7
    _PLANNER.robot.set_qpos(q, True)


def _check(msg: dict) -> dict:
    out = []
    for q7 in np.asarray(msg["q"], dtype=float):
        _set_arm(q7)
        out.append(len(_PLANNER.planning_world.check_collision()) > 0)
    return {"collides": out}


def _plan(msg: dict) -> dict:
    p = _PLANNER
    start = np.asarray(msg["start"], dtype=float)
    goal = np.asarray(msg["goal"], dtype=float)
    _set_arm(start)
    t0 = time.perf_counter()
    status, path = p.planner.plan(start, [goal], time=float(msg["time_limit"]),
                                  range=float(msg["range"]), simplify=False)
    seconds = time.perf_counter() - t0
    reply: dict = {"status": status, "seconds": seconds, "solved": status == "Exact solution"}
    if not reply["solved"]:
        return reply
    path = np.asarray(path, dtype=float)
    reply["path"] = path.tolist()
    if msg.get("simplify", False):
        t0 = time.perf_counter()
        simple = np.asarray(p.planner.simplify_path(path), dtype=float)
        reply["simplify_seconds"] = time.perf_counter() - t0
        reply["simplified_path"] = simple.tolist()
    if msg.get("topp_step"):
        t0 = time.perf_counter()
        try:
            _, pos, _, _, _ = p.TOPP(path, float(msg["topp_step"]))
            reply["topp_path"] = np.asarray(pos, dtype=float).tolist()
        except RuntimeError as exc:  # MPLib's own "Fail to parameterize path"
            reply["topp_error"] = str(exc)
        reply["topp_seconds"] = time.perf_counter() - t0
    return reply


_OPS = {"setup": _setup, "scene": _scene, "check": _check, "plan": _plan}


def main() -> None:
    # Replies go to a private copy of fd 1; fd 1 itself (C++ prints of OMPL/MPLib) and
    # Python's stdout (MPLib's print()) go to stderr, never into the replies.
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            msg = json.loads(line)
            reply = {"ok": True, **_OPS[msg["op"]](msg)}
        except Exception as exc:  # noqa: BLE001 - every failure goes back as a reply
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}",
                     "trace": traceback.format_exc(limit=3)}
        out.write(json.dumps(reply) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
