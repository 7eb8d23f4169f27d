"""Experience that lasts: the RepMap counts learned by earlier runs of a problem, kept in a
file between runs (paper Sec. IV-D: the counts *are* the experience; issue 10).

One file per problem in an experience directory, ``DIR/<problem>.experience.npz`` (NumPy
``.npz``, no pickles): a JSON header (format name and version, problem name, problem key,
roadmap key, array shapes, runs and samples so far) and the count arrays of
:class:`FoliatedRepMap` — ``c_valid_i``, ``c_obj_i``, ``c_const_i`` (``[n_coparams_i, K]``
per foliation ``i``), ``c_robot`` (``[K]``), ``c_solved_i`` (solved tasks through each
node: their sections are proven, ``_RepMapPlanner.proven_edges``) — plus ``c_fail_i``, the
failure evidence of both RepMap planners, and ``c_fail_valid_i``, the valid samples of
failed tasks (float; a file without it, written before it existed, reads as zeros).

What is experience: the counts that *motion planning* reported (every tagged sample of
every task, SPEC §5). Informed-initialisation seeds are not experience — they are rebuilt
from the scene on every run — so a file's counts are the same whichever RepMap planner
(``mtg-repmap``, ``mdp-repmap``, ``…-uniform``) learned or uses them. The baselines
(``mtg``, ``mdp``) keep no counts, only per-edge weights of their own graph that the paper
does not carry between runs; they are refused.

Usage (in-process, around :func:`~folifarm.coordinator.loop.solve_problem`; the solve
command, the coordinator and the bench all go through :func:`experience_around`)::

    planner = make_task_planner(name, problem, roadmap)
    with experience_around(planner, directory, problem) as use:  # load_experience
        print(use.loaded)                                        # False: no file yet
        result = solve_problem(problem, planner, backend, options)
    print(use.saved)                                             # save_experience

:func:`save_experience` adds what *this* run counted (the counts now minus those at
:func:`load_experience`) to the file as it is on disk then, under a lock (threads and
processes), and writes it atomically (temporary file in the same directory, then
``os.replace``): runs of one problem in flight at once merge instead of overwriting each
other, and a crash never leaves half a file. A file whose version, problem key or roadmap
key does not match, or that cannot be read, raises :class:`ExperienceError` (one line,
naming the file) and is left in place.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import os
import re
import threading
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.coordinator.roadmap import Roadmap
from folifarm.shared.errors import FolifarmError
from folifarm.shared.problem import Problem

FORMAT_NAME = "folifarm-experience"
FORMAT_VERSION = 1
SUFFIX = ".experience.npz"

#: float evidence arrays kept by the RepMap planners (not the repmap), per foliation
_PLANNER_ARRAYS = ("c_fail", "c_fail_valid")
#: per-intersection planner arrays (``mdp-repmap``'s ``end_failures``; zeros for a planner
#: without one)
_INTERSECTION_ARRAYS = ("end_failures",)

_thread_locks: dict[str, threading.Lock] = {}
_thread_locks_guard = threading.Lock()


class ExperienceError(FolifarmError):
    """An experience file that does not fit this problem/roadmap or cannot be read, or a
    planner without RepMap counts."""


# -- keys ---------------------------------------------------------------------------------
def problem_key(problem: Problem) -> str:
    """Hash of the problem's content (scene, foliations, intersections, start and goal),
    independent of how long it took to build and of its cache name."""
    body = dataclasses.replace(problem, build_seconds=0.0, cache_key="").to_bytes()
    return hashlib.sha256(body).hexdigest()[:32]


def roadmap_key(roadmap: Roadmap) -> str:
    """Hash of the roadmap's identity: its components (means, covariances) and graph."""
    h = hashlib.sha256()
    comps = roadmap.components
    for a in (comps.means, comps.covariances, roadmap.graph.edges):
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:32]


def experience_path(directory: str | os.PathLike, problem: Problem) -> Path:
    """``directory/<problem name>.experience.npz`` (the name made file-safe)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", problem.name) or "problem"
    return Path(directory) / f"{safe}{SUFFIX}"


# -- arrays of a planner ------------------------------------------------------------------
def _repmap_of(planner: Any) -> FoliatedRepMap:
    repmap = getattr(planner, "repmap", None)
    if not isinstance(repmap, FoliatedRepMap):
        name = getattr(planner, "name", type(planner).__name__)
        raise ExperienceError(
            f"planner {name!r} keeps no RepMap counts; experience needs a RepMap planner "
            "(mtg-repmap, mdp-repmap, mtg-repmap-uniform, mdp-repmap-uniform)")
    return repmap


def _counts(planner: Any) -> dict[str, NDArray]:
    """Every experience array of ``planner`` by file name (copies)."""
    r = _repmap_of(planner)
    out: dict[str, NDArray] = {"c_robot": r.c_robot.copy()}
    for i in range(r.n_foliations):
        out[f"c_valid_{i}"] = r.c_valid[i].copy()
        out[f"c_obj_{i}"] = r.c_obj[i].copy()
        out[f"c_const_{i}"] = r.c_const[i].copy()
        out[f"c_solved_{i}"] = r.c_solved[i].copy()
    for name in _PLANNER_ARRAYS:
        fail = getattr(planner, name, None)
        for i in range(r.n_foliations):
            out[f"{name}_{i}"] = (np.asarray(fail[i], float).copy() if fail is not None
                                  else np.zeros(r.c_valid[i].shape))
    for name in _INTERSECTION_ARRAYS:
        a = getattr(planner, name, None)
        out[name] = (np.asarray(a, float).copy() if a is not None
                     else np.zeros(len(r.problem.intersections)))
    return out


def _add(planner: Any, arrays: dict[str, NDArray]) -> None:
    r = _repmap_of(planner)
    r.c_robot += arrays["c_robot"].astype(np.int64)
    for i in range(r.n_foliations):
        r.c_valid[i][...] += arrays[f"c_valid_{i}"].astype(np.int64)
        r.c_obj[i][...] += arrays[f"c_obj_{i}"].astype(np.int64)
        r.c_const[i][...] += arrays[f"c_const_{i}"].astype(np.int64)
        r.c_solved[i][...] += arrays[f"c_solved_{i}"].astype(np.int64)
    for name in _PLANNER_ARRAYS:
        fail = getattr(planner, name, None)
        if fail is not None:
            for i in range(r.n_foliations):
                fail[i][...] += arrays[f"{name}_{i}"]
    for name in _INTERSECTION_ARRAYS:
        a = getattr(planner, name, None)
        if a is not None:
            a[...] += arrays[name]


def _header(planner: Any, problem: Problem) -> dict[str, Any]:
    r = _repmap_of(planner)
    if r.problem is not problem and problem_key(r.problem) != problem_key(problem):
        raise ExperienceError(f"the planner was built for problem {r.problem.name!r}, "
                              f"not {problem.name!r}")
    return {"format": FORMAT_NAME, "version": FORMAT_VERSION, "problem": problem.name,
            "problem_key": problem_key(problem), "roadmap_key": roadmap_key(r.roadmap),
            "n_components": r.n_components, "n_coparams": [int(n) for n in r.n_coparams],
            "n_intersections": len(r.problem.intersections)}


# -- file ---------------------------------------------------------------------------------
def _unreadable(exc: BaseException) -> str:
    """Why a file failed to open, in folifarm's words: what the file is not. NumPy's own
    text is not relayed (for a file that is no archive it advises loading it with pickles
    allowed, which an experience file never needs and a stranger's file must not get)."""
    if isinstance(exc, OSError) and not isinstance(exc, zipfile.BadZipFile):
        return exc.strerror or type(exc).__name__
    return ("it is not a NumPy .npz archive of counts (truncated, or another kind of file)"
            if not isinstance(exc, KeyError) else "an array is missing from the archive")


def _read(path: Path, expected: dict[str, Any]) -> tuple[dict[str, Any], dict[str, NDArray]]:
    """Header and arrays of ``path``, checked against ``expected``; the file is never
    modified."""
    where = f"experience file {path}"
    keep = "; left in place (move it away or use another experience directory)"
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ExperienceError(f"{where} cannot be read: {_unreadable(exc)}{keep}") from None
    try:
        header = json.loads(str(arrays.pop("header")))
        if not isinstance(header, dict):
            raise ValueError("header is not an object")
    except (KeyError, ValueError) as exc:
        raise ExperienceError(f"{where} has no valid header ({exc}){keep}") from None
    if header.get("format") != FORMAT_NAME:
        raise ExperienceError(f"{where} is not a folifarm experience file{keep}")
    if header.get("version") != FORMAT_VERSION:
        raise ExperienceError(f"{where} has format version {header.get('version')!r}; this "
                              f"folifarm reads version {FORMAT_VERSION}{keep}")
    if header.get("problem_key") != expected["problem_key"]:
        raise ExperienceError(
            f"{where} was learned on a different problem ({header.get('problem')!r}, key "
            f"{header.get('problem_key')}) than {expected['problem']!r} (key "
            f"{expected['problem_key']}){keep}")
    if header.get("roadmap_key") != expected["roadmap_key"]:
        raise ExperienceError(f"{where} was learned with a different roadmap (key "
                              f"{header.get('roadmap_key')}, this one "
                              f"{expected['roadmap_key']}){keep}")
    K, sizes = expected["n_components"], expected["n_coparams"]
    shapes = {"c_robot": (K,)}
    for i, n in enumerate(sizes):
        for name in ("c_valid", "c_obj", "c_const", "c_solved", "c_fail"):
            shapes[f"{name}_{i}"] = (n, K)
    for i, n in enumerate(sizes):  # added later in version 1: absent means none yet
        arrays.setdefault(f"c_fail_valid_{i}", np.zeros((n, K)))
        shapes[f"c_fail_valid_{i}"] = (n, K)
    for name in _INTERSECTION_ARRAYS:  # added later in version 1, likewise
        arrays.setdefault(name, np.zeros(expected["n_intersections"]))
        shapes[name] = (expected["n_intersections"],)
    for name, shape in shapes.items():
        a = arrays.get(name)
        if a is None or a.shape != shape or a.dtype.kind not in "iuf":
            raise ExperienceError(f"{where} is corrupt: array {name!r} missing or not "
                                  f"{shape}{keep}")
        if not np.all(np.isfinite(a)) or a.min(initial=0) < 0:
            raise ExperienceError(f"{where} is corrupt: array {name!r} has negative or "
                                  f"non-finite counts{keep}")
    return header, {k: arrays[k] for k in shapes}


def _write(path: Path, header: dict[str, Any], arrays: dict[str, NDArray]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, header=np.array(json.dumps(header)), **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Exclusive access to ``path``'s experience: a thread lock and an ``flock`` on
    ``path.lock`` (other processes)."""
    with _thread_locks_guard:
        lock = _thread_locks.setdefault(str(path.resolve()), threading.Lock())
    with lock, open(path.with_name(path.name + ".lock"), "a") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _directory(directory: str | os.PathLike) -> Path:
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise ExperienceError(f"experience directory {d} is not a directory")
    return d


# -- API ----------------------------------------------------------------------------------
def load_experience(planner: Any, directory: str | os.PathLike, problem: Problem) -> bool:
    """Add the counts saved in ``directory`` for ``problem`` to ``planner``'s; ``False``
    (nothing added) when there is no file yet. Call before planning. Raises
    :class:`ExperienceError` for a planner without counts or a file that does not fit."""
    header = _header(planner, problem)
    path = experience_path(_directory(directory), problem)
    found = path.is_file()
    if found:
        with _locked(path):
            _, arrays = _read(path, header)
        _add(planner, arrays)
    planner._experience_baseline = _counts(planner)
    return found


def save_experience(planner: Any, directory: str | os.PathLike, problem: Problem) -> Path:
    """Add the counts ``planner`` gathered since :func:`load_experience` to ``problem``'s
    file in ``directory`` (created if needed), atomically; returns the file's path."""
    header = _header(planner, problem)
    baseline = getattr(planner, "_experience_baseline", None)
    if baseline is None:
        raise ExperienceError("save_experience before load_experience: the counts of this "
                              "run cannot be told from the informed-initialisation seeds")
    d = _directory(directory)
    d.mkdir(parents=True, exist_ok=True)
    path = experience_path(d, problem)
    now = _counts(planner)
    delta = {k: now[k] - baseline[k] for k in now}
    with _locked(path):
        old_header, arrays = _read(path, header) if path.is_file() else ({}, None)
        total = delta if arrays is None else {k: arrays[k] + delta[k] for k in delta}
        # c_solved may drop (a failure clears a proven section): never below 0
        total = {k: (v if k.startswith("c_fail") or k in _INTERSECTION_ARRAYS
                     else np.maximum(v, 0).astype(np.int64))
                 for k, v in total.items()}
        header = dict(header, runs=int(old_header.get("runs", 0)) + 1,
                      samples=int(sum(total[k].sum() for k in total
                                      if k.startswith(("c_valid", "c_obj", "c_const",
                                                       "c_robot")))))
        _write(path, header, total)
    planner._experience_baseline = now
    return path


@dataclass
class ExperienceUse:
    """What :func:`experience_around` did: ``loaded`` (a file's counts were added before
    planning), ``saved`` (the file written after it; ``None``: not saved)."""

    directory: Path | None
    loaded: bool = False
    saved: Path | None = None


@contextlib.contextmanager
def experience_around(planner: Any, directory: str | os.PathLike | None, problem: Problem, *,
                      save: bool = True, require: bool = False) -> Iterator[ExperienceUse]:
    """Load ``problem``'s experience from ``directory`` into ``planner`` on entry and, when
    the block ends without an exception and ``save``, add this run's counts to the file on
    exit. ``directory`` ``None``: no experience (does nothing). ``require``: a missing file
    is an :class:`ExperienceError` (a run that must reuse an earlier one's counts)."""
    use = ExperienceUse(None if directory is None else Path(directory))
    if use.directory is not None:
        use.loaded = load_experience(planner, use.directory, problem)
        if require and not use.loaded:
            raise ExperienceError(f"no experience for {problem.name!r} in {use.directory}")
    yield use
    if use.directory is not None and save:
        use.saved = save_experience(planner, use.directory, problem)


def experience_summary(directory: str | os.PathLike, problem: Problem) -> dict[str, Any] | None:
    """The header of ``problem``'s file in ``directory`` (runs, samples, keys), or
    ``None`` when there is none; not checked against a roadmap."""
    path = experience_path(directory, problem)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return dict(json.loads(str(z["header"])))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ExperienceError(f"experience file {path} cannot be read: {_unreadable(exc)}"
                              ) from None
