"""Mesh objects in construction (issue 24): antipodal grasps sampled on the convex hull with
a seeded generator (contact pairs within the friction cone, the width inside the locked
pads' opening, the pads on the contacts, the approach from the knobs' yaws and pitches),
the open hand clear of the object at every kept grasp, placements on the face the mesh rests
on, and every bad mesh refused at parse time in one line naming its field (exit code 2,
nothing left in the cache)."""

from __future__ import annotations

import copy
import json
import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from folifarm.cli import main
from folifarm.coordinator.construction.grasps import (
    FRICTION_COEFFICIENT,
    finger_gap,
    mesh_grasps,
    object_grasps,
)
from folifarm.coordinator.construction.spec import load_spec, spec_from_dict
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.errors import ProblemError
from folifarm.shared.problem import FoliationKind, Problem
from folifarm.shared.robot import FINGER_OPENING_M, load_robot
from folifarm.shared.scene import MeshGeometry, object_from_dict

CLEARANCE = 0.003  # m: the construction's default (the motion planner's margin)
PROBLEMS = Path(str(resources.files("folifarm.shared") / "problems"))
KNOBS = dict(count=100, heights=(0.045, 0.065), pitches_deg=(0.0, 30.0),
             yaw_range_deg=(60.0, 300.0))


def _simple_mesh() -> dict:
    return yaml.safe_load((PROBLEMS / "simple-mesh.yaml").read_text())


def _bottle() -> MeshGeometry:
    return object_from_dict({"name": "b", "mesh": {"file": "meshes/bottle.stl"}},
                            "scene.object", PROBLEMS).geometry


def _grasps(g: MeshGeometry, seed: int = 0, **knobs) -> np.ndarray:
    k = {**KNOBS, **knobs}
    return mesh_grasps(g, k["count"], k["heights"], k["pitches_deg"], k["yaw_range_deg"],
                       FINGER_OPENING_M, CLEARANCE, seed=seed)


def _hull(g: MeshGeometry) -> tuple[np.ndarray, np.ndarray]:
    h = trimesh.Trimesh(g.hull_vertices, g.hull_faces, process=False)
    return h.face_normals, (h.face_normals * h.triangles[:, 0]).sum(axis=1)


def _contacts(X: np.ndarray, g: MeshGeometry) -> tuple[np.ndarray, np.ndarray, float]:
    """Where the closing line of grasp ``X`` (tool y through the tool origin) enters and
    leaves the hull, with the outward normals there: found independently of the sampler,
    by clipping the line against every hull plane."""
    N, b = _hull(g)
    o, y = X[:3, 3], X[:3, 1]
    denom, dist = N @ y, b - N @ o
    t_out = np.min(dist[denom > 1e-12] / denom[denom > 1e-12])
    t_in = np.max(dist[denom < -1e-12] / denom[denom < -1e-12])
    n_out = N[denom > 1e-12][np.argmin(dist[denom > 1e-12] / denom[denom > 1e-12])]
    n_in = N[denom < -1e-12][np.argmax(dist[denom < -1e-12] / denom[denom < -1e-12])]
    return n_in, n_out, float(t_out - t_in)


def test_mesh_grasps_are_antipodal_within_the_opening() -> None:
    g = _bottle()
    G = _grasps(g)
    assert G.shape == (100, 4, 4)
    cone = np.cos(np.arctan(FRICTION_COEFFICIENT))
    for X in G:
        R = X[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        y, z = X[:3, 1], X[:3, 2]
        assert abs(y[2]) < 1e-12 and abs(y @ z) < 1e-12  # closing horizontal, ⊥ approach
        n_in, n_out, width = _contacts(X, g)
        # the pads close on the contacts, the tool origin midway: |t_in| == |t_out|
        o = X[:3, 3]
        N, b = _hull(g)
        assert (N @ o - b).max() < 0  # the tool origin is inside the hull
        # antipodal: the closing line inside both contacts' friction cones
        assert n_in @ -y >= cone - 1e-9 and n_out @ y >= cone - 1e-9
        assert width + 2 * CLEARANCE <= finger_gap(FINGER_OPENING_M) + 1e-12
        assert width > 0.04  # across the 5.2 cm body, not a sliver
    # the knobs: heights of the contact line, approach yaws in range, pitches
    assert set(np.round(G[:, 2, 3], 12)) == {0.045, 0.065}
    yaws = np.rad2deg(np.arctan2(-G[:, 1, 2], -G[:, 0, 2])) % 360
    assert yaws.min() >= 60.0 - 1e-9 and yaws.max() <= 300.0 + 1e-9
    pitches = np.rad2deg(np.arcsin(-G[:, 2, 2]))
    np.testing.assert_allclose(np.sort(np.unique(np.round(pitches, 9))), [0.0, 30.0])
    assert len(np.unique(np.round(yaws))) > 30  # spread around the bottle


def test_the_pads_meet_the_contacts_midway() -> None:
    g = _bottle()
    N, b = _hull(g)
    for X in _grasps(g, count=20):
        o, y = X[:3, 3], X[:3, 1]
        _, _, width = _contacts(X, g)
        for sign in (-1.0, 1.0):  # o ± width/2 · y lies on the hull's surface
            p = o + sign * (width / 2) * y
            assert abs((N @ p - b).max()) < 1e-9


def test_mesh_grasps_are_seeded_and_reproducible() -> None:
    g = _bottle()
    a, b = _grasps(g, seed=3), _grasps(g, seed=3)
    assert a.tobytes() == b.tobytes()
    assert _grasps(g, seed=4).tobytes() != a.tobytes()
    rng = np.random.default_rng(3)
    assert mesh_grasps(g, 100, KNOBS["heights"], KNOBS["pitches_deg"], KNOBS["yaw_range_deg"],
                       FINGER_OPENING_M, CLEARANCE, seed=rng).tobytes() == a.tobytes()
    # the builder's grasps: the default seed, so parse-time checks see the same ones
    obj = object_from_dict({"name": "b", "mesh": {"file": "meshes/bottle.stl"}},
                           "scene.object", PROBLEMS)
    assert object_grasps(obj, 100, KNOBS["heights"], KNOBS["pitches_deg"],
                         KNOBS["yaw_range_deg"], FINGER_OPENING_M, CLEARANCE
                         ).tobytes() == _grasps(g, seed=0).tobytes()
    assert len(_grasps(g, count=7)) == 7


def test_a_box_mesh_is_grasped_on_its_parallel_faces(tmp_path: Path) -> None:
    path = tmp_path / "brick.stl"
    path.write_bytes(trimesh.creation.box((0.05, 0.03, 0.1)).export(file_type="stl"))
    g = object_from_dict({"mesh": {"file": str(path)}}).geometry
    G = _grasps(g, heights=(0.05,), yaw_range_deg=(0.0, 360.0))
    separations = set()
    for X in G:  # on two parallel faces, the closing axis within the cone of their normal
        n_in, n_out, width = _contacts(X, g)
        np.testing.assert_allclose(n_in, -n_out, atol=1e-12)
        assert n_out @ X[:3, 1] >= np.cos(np.arctan(FRICTION_COEFFICIENT)) - 1e-9
        separations.add(round(float(width * (n_out @ X[:3, 1])), 6))  # float32 file
    assert separations == {0.03, 0.05}  # the faces 3 and 5 cm apart


def _refused(raw: dict, base_dir: Path = PROBLEMS) -> ProblemError:
    with pytest.raises(ProblemError) as info:
        spec_from_dict(raw, base_dir)
    assert "\n" not in str(info.value)
    return info.value


def _mesh_file(tmp_path: Path, mesh: trimesh.Trimesh, name: str) -> str:
    path = tmp_path / name
    path.write_bytes(mesh.export(file_type="stl"))
    return str(path)


def test_no_grasp_fits(tmp_path: Path) -> None:
    raw = _simple_mesh()
    # a jar 9 cm across at every grasp height: wider than the 8 cm opening
    jar = trimesh.creation.cylinder(radius=0.045, height=0.1, sections=32)
    raw["scene"]["object"]["mesh"] = {"file": _mesh_file(tmp_path, jar, "jar.stl")}
    err = _refused(raw)
    assert err.field == "scene.object.mesh" and err.message.startswith("no grasp fits")
    assert "0.08 m opening" in err.message
    # a triangular prism: narrow enough, but no two sides face each other (60° apart)
    prism = trimesh.creation.cylinder(radius=0.02, height=0.1, sections=3)
    raw["scene"]["object"]["mesh"] = {"file": _mesh_file(tmp_path, prism, "prism.stl")}
    err = _refused(raw)
    assert err.field == "foliations[1].grasps" and "no antipodal contact pair" in err.message
    # the bottle fits, but not from a yaw range of nothing
    raw = _simple_mesh()
    raw["foliations"][1]["grasps"]["yaw_range_deg"] = [90.0, 90.0]
    assert _refused(raw).field == "foliations[1].grasps"
    # heights are checked against the mesh's own height
    raw = _simple_mesh()
    raw["foliations"][1]["grasps"]["heights"] = [0.06, 0.13]
    assert _refused(raw).field == "foliations[1].grasps.heights[1]"


def _bad_meshes(tmp_path: Path) -> dict[str, tuple[dict, str]]:
    open_box = trimesh.creation.box((0.05, 0.05, 0.1))
    open_box.faces = open_box.faces[:-2]
    (tmp_path / "garbage.stl").write_bytes(b"solid nothing here\n")
    jar = trimesh.creation.cylinder(radius=0.045, height=0.1, sections=32)
    return {
        "missing file": ({"file": "nowhere.stl"}, "scene.object.mesh.file"),
        "unparsable file": ({"file": "garbage.stl"}, "scene.object.mesh.file"),
        "not watertight": ({"file": _mesh_file(tmp_path, open_box, "open.stl")},
                           "scene.object.mesh"),
        "no grasp fits": ({"file": _mesh_file(tmp_path, jar, "jar.stl")},
                          "scene.object.mesh"),
    }


@pytest.mark.parametrize("case", ["missing file", "unparsable file", "not watertight",
                                  "no grasp fits"])
def test_problems_show_refuses_a_bad_mesh(case: str, tmp_path: Path, capsys,
                                          monkeypatch) -> None:
    mesh, field = _bad_meshes(tmp_path)[case]
    raw = copy.deepcopy(_simple_mesh())
    raw["name"] = "bad-mesh"
    raw["scene"]["object"] = {"name": "thing", "mesh": mesh}
    path = tmp_path / "bad-mesh.yaml"
    path.write_text(yaml.safe_dump(raw))
    cache = tmp_path / "cache"
    monkeypatch.setenv("FOLIFARM_CACHE_DIR", str(cache))
    assert main(["problems", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field + ":" in err[0], err
    if case == "not watertight":
        assert "not watertight" in err[0]
    if case == "no grasp fits":
        assert "no grasp fits" in err[0]
    assert not cache.exists() or not any(cache.rglob("*"))  # nothing half-built


def test_the_mesh_file_is_read_relative_to_the_problem_file(tmp_path: Path) -> None:
    """A copy of simple-mesh elsewhere reads its mesh beside it; its cache key follows the
    mesh's content, not its path: another mesh under the same name is another problem."""
    (tmp_path / "meshes").mkdir()
    shutil.copy(PROBLEMS / "meshes" / "bottle.stl", tmp_path / "meshes" / "bottle.stl")
    path = tmp_path / "simple-mesh.yaml"
    shutil.copy(PROBLEMS / "simple-mesh.yaml", path)
    spec = load_spec(path)
    shipped = load_spec(PROBLEMS / "simple-mesh.yaml")
    assert spec.scene.object == shipped.scene.object
    assert spec.cache_key(0, "v") == shipped.cache_key(0, "v")
    squat = trimesh.load(str(tmp_path / "meshes" / "bottle.stl"), force="mesh")
    squat.apply_scale([1.0, 1.0, 0.9])
    (tmp_path / "meshes" / "bottle.stl").write_bytes(squat.export(file_type="stl"))
    changed = load_spec(path)
    assert changed.scene.object.height == pytest.approx(0.1125)
    assert changed.cache_key(0, "v") != shipped.cache_key(0, "v")


def test_simple_mesh_construction(built_problems) -> None:
    """The built problem: enough antipodal grasps kept, intersections on both sides, the
    placements on the bottle's base, the open hand clear of the bottle at every grasp
    configuration (a stricter check than a cylinder's or a box's), and the bytes a client
    sends a farm carrying the mesh itself."""
    problem: Problem = built_problems("simple-mesh")
    slide = problem.foliations[problem.foliation_index("slide")]
    assert slide.kind is FoliationKind.GRASP and slide.n_generated == 60
    assert slide.n_manifolds >= 15
    pairs = problem.intersections_by_pair()
    assert pairs["start_placement|slide"] > 10 and pairs["goal_placement|slide"] > 10
    table = problem.scene.support("table_top")
    for name in ("start_placement", "goal_placement"):
        (X,) = problem.foliations[problem.foliation_index(name)].coparams
        assert X[2, 3] == pytest.approx(table.height + 0.005)
    robot = load_robot(problem.robot)
    worlds: dict = {}
    for it in problem.intersections:
        if it.placement not in worlds:
            worlds[it.placement] = CollisionWorld(
                robot, problem.scene, ObjectState.standing(problem.coparam(it.placement)),
                clearance=CLEARANCE - 1e-6)
        assert worlds[it.placement].is_free(it.q_grasp)  # hand included
    back = Problem.from_bytes(problem.to_bytes(), allow_files=False)
    assert back.scene.object == problem.scene.object
    assert isinstance(back.scene.object.geometry, MeshGeometry)
    assert b"bottle.stl" not in problem.to_bytes()


def test_problems_show_a_mesh(capsys, built_problems) -> None:
    built_problems("simple-mesh")
    assert main(["problems", "show", "simple-mesh", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    obj = out["object"]
    assert obj["kind"] == "mesh" and obj["name"] == "bottle"
    assert (obj["vertices"], obj["faces"], obj["hull_vertices"]) == (218, 432, 144)
    assert obj["height"] == 0.125 and out["cached"] is True
    assert main(["problems", "show", "simple-mesh"]) == 0
    assert "object: bottle (mesh of 218 vertices, 432 faces; convex hull of 144 vertices" \
        in capsys.readouterr().out
