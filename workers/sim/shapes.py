"""PhysX collision and visual shapes, and collision groups, from the scene description.

The helpers :mod:`folifarm.workers.sim.scene` builds a SAPIEN 3 scene with: conversions
between 4x4 poses and ``sapien.Pose``, the description's :class:`~folifarm.shared.scene.Shape`
kinds (box, cylinder, sphere, mesh) as actor-builder collision or visual shapes, a mesh
object's convex hull (``convex``: a PhysX convex mesh cooked from the hull's own vertices,
which the actor builder cannot take, so it is attached to the built body:
:func:`attach_shape`), and the Panda SRDF's disabled link pairs as PhysX collision groups.

Frames and units: poses are 4x4 homogeneous matrices ``X_AB`` (frame B in frame A), metres.
SAPIEN/PhysX cylinders have their axis along local x, the description's along local z, so
every cylinder shape is rotated by ``R_ZX`` (local x to z) before it is added.

``sapien`` is imported inside functions only, so importing this module stays cheap.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from folifarm.shared.scene import Shape

if TYPE_CHECKING:  # pragma: no cover - typing only
    import sapien

# Rotation taking a shape frame whose axis is local x (PhysX cylinder) to one whose axis is
# local z (the scene description's convention): X_ZAxisShape_XAxisShape rotation part.
R_ZX = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
# Collision-group bit (word 2) shared by the hand links and a held object, so the held cup
# never collides with the gripper that holds it.
HELD_BIT = 1 << 31


def sapien_pose(X: ArrayLike) -> sapien.Pose:
    """A ``sapien.Pose`` from a 4x4 homogeneous matrix (m)."""
    import sapien

    return sapien.Pose(np.asarray(X, dtype=np.float32))


def pose_matrix(pose: sapien.Pose) -> NDArray[np.float64]:
    """The 4x4 homogeneous matrix (m) of a ``sapien.Pose``."""
    return np.asarray(pose.to_transformation_matrix(), dtype=float)


def shape_local_pose(shape: Shape) -> NDArray[np.float64]:
    """``X_ShapePhysx``: the PhysX shape's frame in the description's shape frame.

    Identity except for cylinders, whose PhysX axis (x) is turned onto the description's z.
    """
    X = np.eye(4)
    if shape.kind == "cylinder":
        X[:3, :3] = R_ZX
    return X


def add_shape(builder: Any, shape: Shape, X_ActorShape: NDArray[np.float64], material: Any,
              density: float, static: bool) -> None:
    """Add ``shape`` (frame ``X_ActorShape`` in the actor frame) as a collision shape."""
    pose = sapien_pose(X_ActorShape @ shape_local_pose(shape))
    if shape.kind == "box":
        builder.add_box_collision(pose=pose, half_size=[s / 2.0 for s in shape.size],
                                  material=material, density=density)
    elif shape.kind == "cylinder":
        builder.add_cylinder_collision(pose=pose, radius=shape.radius,
                                       half_length=shape.length / 2.0, material=material,
                                       density=density)
    elif shape.kind == "sphere":
        builder.add_sphere_collision(pose=pose, radius=shape.radius, material=material,
                                     density=density)
    elif shape.kind == "mesh":
        add = (builder.add_nonconvex_collision_from_file if static
               else builder.add_convex_collision_from_file)
        add(shape.mesh, pose=pose, scale=list(shape.scale), material=material, density=density)
    else:  # pragma: no cover - Scene validation rejects other kinds
        raise ValueError(f"unknown shape kind {shape.kind!r}")


def physx_shape(shape: Shape, material: Any) -> Any:
    """A free-standing PhysX collision shape of a box, cylinder or convex ``shape`` (sizes
    in m; the caller sets its local pose with :func:`shape_local_pose`): what a held object
    becomes when it is attached to the tool link. A convex shape is cooked from its points
    (the hull Coal checks; :data:`~folifarm.shared.scene.MAX_HULL_VERTICES` keeps PhysX from
    simplifying it)."""
    import sapien

    if shape.kind == "convex":
        return sapien.physx.PhysxCollisionShapeConvexMesh(
            vertices=np.asarray(shape.points, dtype=np.float32),
            scale=np.ones(3, dtype=np.float32), material=material)
    if shape.kind == "box":
        return sapien.physx.PhysxCollisionShapeBox(
            half_size=[s / 2.0 for s in shape.size], material=material)
    if shape.kind == "cylinder":
        return sapien.physx.PhysxCollisionShapeCylinder(
            radius=shape.radius, half_length=shape.length / 2.0, material=material)
    raise ValueError(f"a held object cannot be a {shape.kind}")


def attach_shape(body: Any, shape: Shape, X_ActorShape: NDArray[np.float64], material: Any,
                 density: float) -> Any:
    """Attach ``shape`` (frame ``X_ActorShape`` in the body's actor frame) to a PhysX rigid
    body component as a collision shape, with the actor builder's default collision groups:
    how a convex shape joins an actor (:func:`add_shape` takes the other kinds)."""
    s = physx_shape(shape, material)
    s.set_local_pose(sapien_pose(X_ActorShape @ shape_local_pose(shape)))
    s.set_density(float(density))
    s.set_collision_groups([1, 1, 0, 0])
    body.attach(s)
    return s


def convex_render_shape(shape: Shape, X_ActorShape: NDArray[np.float64],
                        color: tuple[float, float, float, float]) -> Any:
    """The visual of a convex ``shape`` (render-capable scenes only): its triangles, with
    per-vertex normals averaged from the faces'."""
    import sapien

    V = np.asarray(shape.points, dtype=np.float32)
    T = np.asarray(shape.faces, dtype=np.uint32)
    n = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    N = np.zeros_like(V)
    for k in range(3):
        np.add.at(N, T[:, k], n)
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    mat = sapien.render.RenderMaterial(base_color=list(color))
    r = sapien.render.RenderShapeTriangleMesh(V, T, N.astype(np.float32),
                                              np.zeros((len(V), 2), np.float32), mat)
    r.local_pose = sapien_pose(X_ActorShape)
    return r


def add_visual(builder: Any, shape: Shape, X_ActorShape: NDArray[np.float64],
               color: tuple[float, float, float, float]) -> None:
    """Visual twin of :func:`add_shape` (only for render-capable scenes)."""
    pose = sapien_pose(X_ActorShape @ shape_local_pose(shape))
    if shape.kind == "box":
        builder.add_box_visual(pose=pose, half_size=[s / 2.0 for s in shape.size],
                               material=color)
    elif shape.kind == "cylinder":
        builder.add_cylinder_visual(pose=pose, radius=shape.radius,
                                    half_length=shape.length / 2.0, material=color)
    elif shape.kind == "sphere":
        builder.add_sphere_visual(pose=pose, radius=shape.radius, material=color)
    elif shape.kind == "mesh":
        builder.add_visual_from_file(shape.mesh, pose=pose, scale=list(shape.scale),
                                     material=color)


def srdf_disabled_pairs(srdf: Path) -> list[tuple[str, str]]:
    """Every ``disable_collisions`` link pair of an SRDF, whatever its ``reason``."""
    root = ET.parse(srdf).getroot()
    return [(e.attrib["link1"], e.attrib["link2"]) for e in root.iter("disable_collisions")]


def filter_self_collisions(builder: Any, pairs: list[tuple[str, str]],
                           hand_links: Iterable[str] = (),
                           rigid: Iterable[Iterable[str]] = ()) -> None:
    """Give each disabled pair (not parent/child, which PhysX already skips) its own bit in
    collision-group word 2 of both links; shapes sharing a word-2 bit (word 3 equal) never
    collide. Each set of ``rigid`` links (links fixed to one joint, which the planning model
    never checks against each other: a parametric jaw's mount link and its neighbours) gets
    one bit of its own. The ``hand_links`` (the robot's gripper) also get :data:`HELD_BIT`
    (see :meth:`folifarm.workers.sim.scene.SapienScene.attach_object`)."""
    by_name = {lb.name: lb for lb in builder.link_builders}
    for lb in builder.link_builders:
        lb.collision_groups = [1, 1, 0, 0]
    bit = 0

    def share(links: list[Any]) -> None:
        nonlocal bit
        if bit >= 31:
            raise ValueError("too many SRDF disabled pairs for PhysX collision groups")
        for link in links:
            link.collision_groups[2] |= 1 << bit
        bit += 1

    for a, b in pairs:
        la, lb = by_name.get(a), by_name.get(b)
        if la is None or lb is None or la.parent is lb or lb.parent is la:
            continue
        share([la, lb])
    for group in rigid:
        links = [by_name[n] for n in group if n in by_name]
        if len(links) > 1:
            share(links)
    for name in hand_links:
        if name in by_name:
            by_name[name].collision_groups[2] |= HELD_BIT
