"""MPLib as the optional third peer of ``folifarm bench mbm`` (OMPL RRTConnect + FCL in C++).

MPLib 0.2.1 needs numpy < 2 and crashes in an interpreter holding numpy 2 (this project's
Pinocchio/Coal), so it runs in its own interpreter: a virtual environment with MPLib, e.g.
``python -m venv .venv-mplib && .venv-mplib/bin/pip install mplib`` (the ``mplib-peer`` extra
names the package), chosen with ``bench mbm --mplib-python PATH`` or ``FOLIFARM_MPLIB_PYTHON``
(default: this interpreter). :class:`MplibPeer` starts :mod:`folifarm.bench.mplib_worker` there
once and talks JSON lines to it; a worker that cannot load MPLib (missing, crashed) makes the
peer unavailable with the reason, and the bench runs without it.

What is planned: the same Panda URDF/SRDF (example-robot-data), the request's scene as FCL
primitives, both fingers set to the request's opening (0.065 m: MPLib's ``plan_qpos`` default
``fix_joint_limits=True`` would clip them to the URDF's 0.04 m; the worker reports that and
the bench sets the full configuration itself, the planner never clips it), RRTConnect with
``range`` 0.1 rad (``plan_qpos``'s default) and OMPL's default motion resolution, no
simplification. MPLib does not expose OMPL's seed: its runs are not reproducible.
"""

from __future__ import annotations

import json
import os
import selectors
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.errors import FolifarmError
from folifarm.shared.robot_presets import panda as panda_preset
from folifarm.shared.scene import Scene

WORKER = Path(__file__).with_name("mplib_worker.py")
RRT_RANGE = 0.1  # rad: MPLib's plan_qpos default
TOPP_STEP = 0.1  # s: MPLib's plan_qpos default time_step


class MplibUnavailableError(FolifarmError):
    """The MPLib worker could not start, load the robot or answer."""


@dataclass(frozen=True)
class MplibResult:
    """One planning call. ``path``: OMPL's raw waypoints (rad, ``[n, 7]``, the path RRTConnect
    checked at its resolution); ``simplified``: ``simplify_path`` of it; ``topp``: the
    time-parameterised output ``plan_qpos`` returns (positions every 0.1 s along MPLib's
    spline through the waypoints). Seconds: planning, simplification, TOPP, each alone."""

    solved: bool
    status: str
    seconds: float
    path: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 7)))
    simplified: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 7)))
    simplify_seconds: float = 0.0
    topp: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 7)))
    topp_error: str = ""
    topp_seconds: float = 0.0


def mplib_python(explicit: str | None = None) -> str:
    """The interpreter to run MPLib in: ``explicit``, ``$FOLIFARM_MPLIB_PYTHON``, or this one."""
    return explicit or os.environ.get("FOLIFARM_MPLIB_PYTHON") or sys.executable


def obstacles_of(scene: Scene) -> list[dict[str, Any]]:
    """The scene's obstacles as the worker's plain data (base frame, m)."""
    out = []
    for o in scene.obstacles:
        s = o.shape
        out.append({"name": o.name, "kind": s.kind, "size": list(s.size), "radius": s.radius,
                    "length": s.length, "mesh": s.mesh, "scale": list(s.scale),
                    "pose": np.asarray(o.X_WorldShape, dtype=float).tolist()})
    return out


class MplibPeer:
    """One MPLib worker process for a whole bench (``close()`` ends it)."""

    def __init__(self, python: str | None = None, start_timeout: float = 120.0) -> None:
        self.python = mplib_python(python)
        try:
            self._proc = subprocess.Popen([self.python, str(WORKER)], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                          text=True, bufsize=1)
        except OSError as exc:
            raise MplibUnavailableError(f"cannot start {self.python}: {exc}") from exc
        self._sel = selectors.DefaultSelector()
        self._sel.register(self._proc.stdout, selectors.EVENT_READ)
        files = panda_preset()
        try:
            self.info = self._call({"op": "setup", "urdf": str(files.urdf),
                                    "srdf": str(files.srdf),
                                    "package_dir": str(files.package_dirs[0])}, start_timeout)
        except MplibUnavailableError:
            self.close()
            raise

    def _call(self, msg: dict[str, Any], timeout: float) -> dict[str, Any]:
        proc = self._proc
        try:
            proc.stdin.write(json.dumps(msg) + "\n")
            proc.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            raise MplibUnavailableError(self._dead(f"worker gone ({exc})")) from exc
        if not self._sel.select(timeout):
            self.close()
            raise MplibUnavailableError(f"no answer to {msg['op']!r} within {timeout:.0f} s")
        line = proc.stdout.readline()
        if not line:
            raise MplibUnavailableError(self._dead("worker ended"))
        reply = json.loads(line)
        if not reply.get("ok"):
            raise MplibUnavailableError(f"{msg['op']}: {reply.get('error')}")
        return reply

    def _dead(self, what: str) -> str:
        try:
            rc = self._proc.wait(5.0)
        except subprocess.TimeoutExpired:
            rc = None
        why = f"signal {-rc}" if rc is not None and rc < 0 else f"exit status {rc}"
        hint = (" (MPLib 0.2.1 needs numpy<2: run it from its own environment, "
                "--mplib-python)") if rc == -11 else ""
        return f"MPLib worker in {self.python}: {what}, {why}{hint}"

    def set_scene(self, scene: Scene, finger_opening: float) -> dict[str, Any]:
        return self._call({"op": "scene", "finger_opening": float(finger_opening),
                           "obstacles": obstacles_of(scene)}, 60.0)

    def collides(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        r = self._call({"op": "check", "q": np.asarray(q, dtype=float).tolist()}, 120.0)
        return np.asarray(r["collides"], dtype=bool)

    def plan(self, start: NDArray[np.float64], goal: NDArray[np.float64], time_limit: float,
             simplify: bool = True, topp: bool = True) -> MplibResult:
        r = self._call({"op": "plan", "start": np.asarray(start, float).tolist(),
                        "goal": np.asarray(goal, float).tolist(), "time_limit": time_limit,
                        "range": RRT_RANGE, "simplify": simplify,
                        "topp_step": TOPP_STEP if topp else 0.0}, time_limit + 120.0)
        if not r["solved"]:
            return MplibResult(False, str(r["status"]), float(r["seconds"]))

        def arr(key: str) -> NDArray[np.float64]:
            return np.asarray(r.get(key, []), dtype=float).reshape(-1, 7)

        return MplibResult(True, str(r["status"]), float(r["seconds"]), arr("path"),
                           arr("simplified_path"), float(r.get("simplify_seconds", 0.0)),
                           arr("topp_path"), str(r.get("topp_error", "")),
                           float(r.get("topp_seconds", 0.0)))

    def close(self) -> None:
        proc = self._proc
        if proc.poll() is None:
            try:
                proc.stdin.close()
                proc.wait(10.0)
            except (OSError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait()

    def __enter__(self) -> MplibPeer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
