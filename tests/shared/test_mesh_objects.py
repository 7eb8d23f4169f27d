"""Mesh objects (issue 24): ``object: {name, mesh: {file, scale}}`` is read with trimesh at
parse time into a :class:`MeshGeometry` that carries the vertices and faces themselves (what
a problem's bytes carry; never a path), its frame at the centre of its base, its collision
shape its convex hull (a solid ``coal.Convex``, the same PhysX convex in SAPIEN); every bad
mesh is refused naming its field, on one line."""

from __future__ import annotations

import copy
from importlib import resources
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from folifarm.shared.collision import coal_geometry
from folifarm.shared.errors import MessageError, SceneError
from folifarm.shared.scene import (
    MeshGeometry,
    ObjectShapeKind,
    footprint_polygon,
    object_from_dict,
    scene_from_dict,
)
from folifarm.shared.sphere_model import geometry_spheres

PROBLEMS = Path(str(resources.files("folifarm.shared") / "problems"))
BOTTLE = {"name": "bottle", "mesh": {"file": "meshes/bottle.stl"}}


def _bottle(**mesh):
    return object_from_dict({"name": "bottle", "mesh": {"file": "meshes/bottle.stl", **mesh}},
                            "scene.object", PROBLEMS)


def _write(tmp_path: Path, mesh: trimesh.Trimesh, name: str = "m.stl") -> Path:
    path = tmp_path / name
    path.write_bytes(mesh.export(file_type="stl"))
    return path


def _refused(tmp_path: Path, mesh: trimesh.Trimesh | None = None, raw: bytes | None = None,
             **spec) -> SceneError:
    path = tmp_path / "bad.stl"
    if mesh is not None:
        path.write_bytes(mesh.export(file_type="stl"))
    elif raw is not None:
        path.write_bytes(raw)
    with pytest.raises(SceneError) as info:
        object_from_dict({"name": "o", "mesh": {"file": "bad.stl", **spec}}, "scene.object",
                         tmp_path)
    assert "\n" not in str(info.value)
    return info.value


def test_the_shipped_bottle_in_its_object_frame() -> None:
    obj = _bottle()
    g = obj.geometry
    assert obj.kind is ObjectShapeKind.MESH and isinstance(g, MeshGeometry)
    assert g.vertices.shape == (218, 3) and g.faces.shape == (432, 3)
    # origin at the centre of the base: lowest z 0, the x/y bounding box centred
    lo, hi = g.vertices.min(axis=0), g.vertices.max(axis=0)
    np.testing.assert_allclose(lo, [-0.026, -0.026, 0.0], atol=1e-6)
    np.testing.assert_allclose(hi, [0.026, 0.026, 0.125], atol=1e-6)
    assert obj.height == pytest.approx(0.125) and obj.footprint_radius == pytest.approx(0.026)
    with pytest.raises(AttributeError, match="mesh object has no radius"):
        _ = obj.radius
    # the collision shape: the convex hull, centred at half the height like a box's
    s = obj.shape
    assert s.kind == "convex" and len(s.points) == len(g.hull_vertices) == 144
    np.testing.assert_allclose(obj.X_ObjectShape[:3, 3], [0.0, 0.0, 0.0625])
    P = np.asarray(s.points)
    assert P[:, 2].min() == pytest.approx(-0.0625) and P[:, 2].max() == pytest.approx(0.0625)
    hull = trimesh.Trimesh(P, np.asarray(s.faces), process=False)
    assert hull.is_watertight and hull.is_convex and hull.volume > 0
    # every mesh vertex lies in the hull (its outward triangles' planes)
    N, b = hull.face_normals, (hull.face_normals * hull.triangles[:, 0]).sum(axis=1)
    assert ((g.vertices - [0, 0, 0.0625]) @ N.T - b).max() < 1e-9
    # the top-view outline: the hull's, 24 corners on the 2.6 cm circle
    outline = footprint_polygon(obj)
    assert len(outline) == 24
    np.testing.assert_allclose(np.hypot(*outline.T), 0.026, atol=1e-6)


def test_the_shipped_file_is_what_its_script_writes() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_bottle",
                                                  PROBLEMS / "meshes" / "make_bottle.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    made = module.bottle()
    shipped = trimesh.load(str(PROBLEMS / "meshes" / "bottle.stl"), force="mesh")
    assert made.is_watertight and len(made.faces) == len(shipped.faces)
    np.testing.assert_allclose(np.sort(made.vertices, axis=0),
                               np.sort(shipped.vertices, axis=0), atol=1e-7)
    assert (PROBLEMS / "meshes" / "bottle.stl").stat().st_size < 50_000


def test_a_mesh_travels_as_its_vertices_and_faces() -> None:
    obj = _bottle()
    d = obj.to_dict()
    assert set(d) == {"name", "mesh"} and set(d["mesh"]) == {"vertices", "faces"}
    assert "file" not in repr(d)
    back = object_from_dict(d)  # no folder: nothing to read
    assert back == obj and hash(back) == hash(obj)
    np.testing.assert_array_equal(back.geometry.vertices, obj.geometry.vertices)
    assert back.geometry.digest == obj.geometry.digest == obj.content_digest
    with pytest.raises(ValueError):
        obj.geometry.vertices[0, 0] = 1.0  # read-only
    # scale: a number or per axis, applied before the frame is set
    big = _bottle(scale=2.0)
    assert big.height == pytest.approx(0.25) and big.footprint_radius == pytest.approx(0.052)
    squat = _bottle(scale=[1.0, 1.0, 0.5])
    assert squat.height == pytest.approx(0.0625) and squat != obj
    assert squat.content_digest != obj.content_digest
    # what a problem's cache key adds: nothing for a cylinder or a box (their sizes are in
    # the file), so their keys are as before
    cup = object_from_dict({"name": "cup", "radius": 0.035, "height": 0.1})
    box = object_from_dict({"name": "b", "box": [0.05, 0.05, 0.1]})
    assert cup.content_digest == box.content_digest == ""


def test_a_scene_with_a_mesh_round_trips() -> None:
    raw = {"obstacles": [{"name": "table", "box": [1, 1, 0.05], "xyz": [0.4, 0, -0.025]}],
           "supports": [{"name": "top", "top_of": "table"}], "object": copy.deepcopy(BOTTLE)}
    scene = scene_from_dict(raw, "scene", PROBLEMS)
    assert scene_from_dict(scene.to_dict()).object == scene.object == _bottle()


def test_the_hull_is_one_solid_collision_shape() -> None:
    """Coal gets a solid ``Convex`` (a box inside it collides, as GJK sees a solid), and the
    broadphase's spheres enclose all of it, inside included."""
    obj = _bottle()
    geo = coal_geometry(obj.shape)
    assert isinstance(geo, coal.Convex) and geo.num_points == 144
    req, res = coal.CollisionRequest(), coal.CollisionResult()
    inside = coal.Transform3s(np.eye(3), np.zeros(3))
    assert coal.collide(geo, inside, coal.Box(0.005, 0.005, 0.005), inside, req, res)
    spheres = geometry_spheres(pin.GeometryObject("object", 0, 0, pin.SE3.Identity(), geo))
    P = np.asarray(obj.shape.points)
    hull = trimesh.Trimesh(P, np.asarray(obj.shape.faces), process=False)
    N, b = hull.face_normals, (hull.face_normals * hull.triangles[:, 0]).sum(axis=1)
    rng = np.random.default_rng(0)
    Q = rng.uniform(P.min(axis=0), P.max(axis=0), (50_000, 3))
    Q = Q[(Q @ N.T - b).max(axis=1) <= 0]
    assert len(Q) > 10_000 and spheres.contains(Q).all() and spheres.contains(P).all()


def _box(size=(0.05, 0.05, 0.1)) -> trimesh.Trimesh:
    m = trimesh.creation.box(size)
    m.apply_translation([0.3, -0.2, 1.0])  # anywhere: a file's mesh is moved to its base
    return m


def test_a_files_mesh_is_moved_to_its_base_centre(tmp_path: Path) -> None:
    path = _write(tmp_path, _box())
    obj = object_from_dict({"mesh": {"file": str(path)}})  # absolute path, default name
    assert obj.name == "cup"
    np.testing.assert_allclose(obj.geometry.vertices.min(axis=0), [-0.025, -0.025, 0.0],
                               atol=1e-7)
    assert obj.height == pytest.approx(0.1) and obj.footprint_radius == pytest.approx(
        np.hypot(0.025, 0.025))


@pytest.mark.parametrize("case", ["missing", "garbage", "empty", "open", "flat", "edge",
                                  "tips over", "too many hull vertices"])
def test_bad_mesh_files_name_their_field(case: str, tmp_path: Path) -> None:
    if case == "missing":
        with pytest.raises(SceneError) as info:
            object_from_dict({"mesh": {"file": "nowhere.stl"}}, "scene.object", tmp_path)
        assert info.value.field == "scene.object.mesh.file"
        assert "does not exist" in info.value.message
        return
    if case in ("garbage", "empty"):
        err = _refused(tmp_path, raw=b"solid x\nfacet normal nonsense\n" if case == "garbage"
                       else b"")
        assert err.field == "scene.object.mesh.file" and "cannot read mesh file" in err.message
        return
    if case == "open":
        m = _box()
        m.faces = m.faces[:-2]  # one side of the box removed
        err = _refused(tmp_path, m)
        assert err.field == "scene.object.mesh"
        assert "not watertight (4 open edges" in err.message and "grasps" in err.message
        return
    if case == "flat":
        m = trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0.05, 0.05, 0]],
                            [[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]])
        err = _refused(tmp_path, m)
        assert err.field == "scene.object.mesh"
        return
    if case == "edge":  # a box standing on an edge: not its resting pose
        m = trimesh.creation.box((0.05, 0.05, 0.1))
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 4, [1, 0, 0]))
        err = _refused(tmp_path, m)
        assert err.field == "scene.object.mesh" and "does not rest on a face" in err.message
        return
    if case == "tips over":  # a leaning prism whose centre of mass overhangs its base
        base = np.array([[0, 0, 0], [0.02, 0, 0], [0.02, 0.02, 0], [0, 0.02, 0]], float)
        top = base + [0.08, 0.0, 0.1]
        m = trimesh.convex.convex_hull(np.vstack([base, top]))
        err = _refused(tmp_path, m)
        assert err.field == "scene.object.mesh" and "would tip over" in err.message
        return
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.03)  # 642 hull vertices
    err = _refused(tmp_path, m)
    assert err.field == "scene.object.mesh" and "642 vertices" in err.message
    assert "PhysX" in err.message


@pytest.mark.parametrize("mesh, field, words", [
    ({"file": "b.stl", "scale": 0.0}, "scene.object.mesh.scale", "must be positive"),
    ({"file": "b.stl", "scale": [1, 1]}, "scene.object.mesh.scale", "3 numbers"),
    ({"file": "b.stl", "units": "mm"}, "scene.object.mesh.units", "unknown key"),
    ({"file": 3}, "scene.object.mesh.file", "expected a file path"),
    ("bottle.stl", "scene.object.mesh", "expected a mapping"),
    ({"vertices": [[0, 0, 0]]}, "scene.object.mesh", "{file, scale} or {vertices, faces}"),
    ({"vertices": [[0, 0, 0], [1, 0]], "faces": [[0, 1, 1]]}, "scene.object.mesh",
     "numeric arrays"),
    ({"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 5]]},
     "scene.object.mesh.faces", "vertex indices"),
    ({"vertices": [[0, 0, float("nan")]], "faces": [[0, 0, 0]]}, "scene.object.mesh.vertices",
     "finite"),
])
def test_bad_mesh_entries_name_their_field(mesh, field: str, words: str) -> None:
    with pytest.raises(SceneError) as info:
        object_from_dict({"name": "o", "mesh": mesh})
    assert info.value.field == field and words in info.value.message, str(info.value)


def test_inline_vertices_must_be_in_the_object_frame() -> None:
    d = _bottle().to_dict()
    d["mesh"]["vertices"] = (np.asarray(d["mesh"]["vertices"]) + [0.0, 0.0, 0.01]).tolist()
    with pytest.raises(SceneError) as info:
        object_from_dict(d)
    assert info.value.field == "scene.object.mesh.vertices"
    assert "not in the object frame" in info.value.message
    with pytest.raises(SceneError, match="both a box and a mesh"):
        object_from_dict({"box": [0.05, 0.05, 0.1], **BOTTLE})


def test_a_farm_never_reads_a_clients_mesh_file(built_problems) -> None:
    """Problem bytes carry the mesh itself; a problem whose object names a file instead is
    refused from a client (the file would be read on the farm's machines)."""
    from folifarm.shared import codec
    from folifarm.shared.problem import Problem

    problem = built_problems("simple")
    wire = problem.to_wire()
    wire["scene"]["object"] = copy.deepcopy(BOTTLE)
    payload = codec.pack("problem", wire)
    with pytest.raises(MessageError, match=r"problem\.scene\.object\.mesh\.file: "):
        Problem.from_bytes(payload, allow_files=False)
