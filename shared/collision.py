"""Coal collision world for one manifold: arm, environment, self and the object.

Three Pinocchio geometry models share one kinematic model so that a hit is attributed to
one group (SPEC §4 tags):

* ``self``: the SRDF-filtered self-collision pairs of the arm;
* ``env``: every moving robot link (base link excluded: it rests on its support) vs every
  obstacle;
* ``object``: the cup vs arm links and obstacles. Held (``ObjectMode.HELD``): the cup is
  attached to the tool frame at ``X_ToolObject``; its pairs skip the gripper links (the hand
  holds it) and the obstacles in ``ignore_obstacles`` (the support it slides on). Standing
  (``ObjectMode.STANDING``): the cup is an obstacle at ``X_WorldObject``; its pairs are
  against every robot link, or against the arm without the gripper when
  ``allow_hand_contact`` (the grasp configuration of an intersection).

``clearance`` (m) is Coal's ``security_margin`` on every pair: pairs closer than it count
as colliding.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from folifarm.shared.robot import Robot
from folifarm.shared.scene import Scene, Shape
from folifarm.shared.tags import SampleTag

#: collision margin (m) of the motion planner's checks, and so of everything that must agree
#: with them: construction keeps an intersection only if its configurations are free with
#: this margin (with a smaller one, 2 mm against the planner's 3 mm, the tight ``sequential``
#: kept grasp configurations that every motion job then refused as ``invalid_start``)
PLANNING_CLEARANCE = 0.003


class ObjectMode(Enum):
    ABSENT = "absent"
    HELD = "held"
    STANDING = "standing"


@dataclass(frozen=True)
class ObjectState:
    """Where the manipulated object is. ``X`` is ``X_ToolObject`` when held (pose of the
    object frame in the tool frame), ``X_WorldObject`` when standing, unused when absent."""

    mode: ObjectMode = ObjectMode.ABSENT
    X: NDArray[np.float64] | None = None
    allow_hand_contact: bool = False
    ignore_obstacles: tuple[str, ...] = ()

    @staticmethod
    def held(X_ToolObject: NDArray[np.float64], ignore_obstacles: tuple[str, ...] = ()
             ) -> ObjectState:
        return ObjectState(ObjectMode.HELD, np.asarray(X_ToolObject, float),
                           ignore_obstacles=ignore_obstacles)

    @staticmethod
    def standing(X_WorldObject: NDArray[np.float64], allow_hand_contact: bool = False
                 ) -> ObjectState:
        return ObjectState(ObjectMode.STANDING, np.asarray(X_WorldObject, float),
                           allow_hand_contact=allow_hand_contact)


def coal_geometry(shape: Shape) -> coal.CollisionGeometry:
    """The Coal geometry of a scene shape (sizes in m)."""
    if shape.kind == "box":
        return coal.Box(*shape.size)
    if shape.kind == "cylinder":
        return coal.Cylinder(shape.radius, shape.length)
    if shape.kind == "sphere":
        return coal.Sphere(shape.radius)
    if shape.kind == "convex":  # a mesh object's hull: solid (GJK), not a triangle soup
        return convex_geometry(np.asarray(shape.points, float), np.asarray(shape.faces))
    loader = coal.MeshLoader()
    return loader.load(shape.mesh, np.asarray(shape.scale, dtype=float))


def convex_geometry(points: NDArray[np.float64], faces: NDArray[np.int64]) -> coal.Convex:
    """A solid ``coal.Convex`` of a convex polyhedron: ``points`` ``[n, 3]`` (m) and its
    outward triangles ``faces`` ``[k, 3]``."""
    pts = coal.StdVec_Vec3s()
    pts.extend(list(np.asarray(points, dtype=float)))
    tris = coal.StdVec_Triangle()
    for a, b, c in np.asarray(faces, dtype=np.int64).tolist():
        tris.append(coal.Triangle(a, b, c))
    return coal.Convex(pts, tris)


class CollisionWorld:
    """Collision queries for one robot, scene and object state (not thread-safe)."""

    def __init__(self, robot: Robot, scene: Scene, object_state: ObjectState = ObjectState(),
                 clearance: float = 0.0) -> None:
        self.robot = robot
        self.scene = scene
        self.object_state = object_state
        self.clearance = float(clearance)
        self.data = robot.new_data()
        model = robot.model
        n_robot = len(robot.geometry.geometryObjects)
        links = [robot.geometry_link(i) for i in range(n_robot)]
        moving = [i for i in range(n_robot) if links[i] != robot.base_link]
        hand = set(robot.hand_links)
        arm = [i for i in range(n_robot) if links[i] not in hand]

        self.self_model = robot.geometry.copy()
        self.env_model = self._robot_copy()
        env_ids = [self._add(self.env_model, f"env/{o.name}", o.shape, o.X_WorldShape)
                   for o in scene.obstacles]
        for i in moving:
            for j in env_ids:
                self.env_model.addCollisionPair(pin.CollisionPair(i, j))

        self.object_model: pin.GeometryModel | None = None
        st = object_state
        if st.mode is not ObjectMode.ABSENT:
            if st.X is None:
                raise ValueError("object state needs a pose")
            om = self._robot_copy()
            cup = scene.object
            if st.mode is ObjectMode.HELD:
                tool = model.frames[robot.tool_frame_id]
                X_JointShape = tool.placement.homogeneous @ st.X @ cup.X_ObjectShape
                cup_id = self._add(om, "object", cup.shape, X_JointShape,
                                   joint=tool.parentJoint, frame=robot.tool_frame_id)
                partners = [i for i in arm]
                for o in scene.obstacles:
                    if o.name not in st.ignore_obstacles:
                        partners.append(self._add(om, f"env/{o.name}", o.shape, o.X_WorldShape))
            else:
                cup_id = self._add(om, "object", cup.shape, st.X @ cup.X_ObjectShape)
                partners = arm if st.allow_hand_contact else list(range(n_robot))
            for j in partners:
                om.addCollisionPair(pin.CollisionPair(cup_id, j))
            self.object_model = om

        self.self_data = self._data(self.self_model)
        self.env_data = self._data(self.env_model)
        self.object_data = self._data(self.object_model) if self.object_model else None

    # -- construction helpers -------------------------------------------------------------
    def _robot_copy(self) -> pin.GeometryModel:
        gm = self.robot.geometry.copy()
        gm.removeAllCollisionPairs()
        return gm

    @staticmethod
    def _add(gm: pin.GeometryModel, name: str, shape: Shape, X: NDArray[np.float64],
             joint: int = 0, frame: int = 0) -> int:
        go = pin.GeometryObject(name, joint, frame, pin.SE3(np.asarray(X, float)),
                                coal_geometry(shape))
        return int(gm.addGeometryObject(go))

    def _data(self, gm: pin.GeometryModel) -> pin.GeometryData:
        gd = pin.GeometryData(gm)
        for req in gd.collisionRequests:
            req.security_margin = self.clearance
        return gd

    # -- queries --------------------------------------------------------------------------
    def _fk(self, q: NDArray[np.float64]) -> None:
        pin.forwardKinematics(self.robot.model, self.data, q)

    def _hit(self, gm: pin.GeometryModel, gd: pin.GeometryData) -> bool:
        pin.updateGeometryPlacements(self.robot.model, self.data, gm, gd)
        return bool(pin.computeCollisions(gm, gd, True))

    def robot_in_collision(self, q: NDArray[np.float64]) -> bool:
        """Arm vs environment or arm vs itself."""
        self._fk(q)
        return self._hit(self.env_model, self.env_data) or self._hit(self.self_model,
                                                                     self.self_data)

    def object_in_collision(self, q: NDArray[np.float64]) -> bool:
        if self.object_model is None:
            return False
        self._fk(q)
        return self._hit(self.object_model, self.object_data)

    def classify(self, q: NDArray[np.float64]) -> SampleTag:
        """Collision tag of ``q`` (limits, then arm, then object); never CONSTRAINT_VIOLATION."""
        if not self.robot.within_limits(q):
            return SampleTag.ROBOT_ENV_COLLISION
        self._fk(q)
        if self._hit(self.env_model, self.env_data) or self._hit(self.self_model,
                                                                 self.self_data):
            return SampleTag.ROBOT_ENV_COLLISION
        if self.object_model is not None and self._hit(self.object_model, self.object_data):
            return SampleTag.OBJECT_COLLISION
        return SampleTag.VALID

    def is_free(self, q: NDArray[np.float64]) -> bool:
        return self.classify(q) is SampleTag.VALID

    def classify_many(self, Q: NDArray[np.float64]) -> NDArray[np.uint8]:
        return np.fromiter((int(self.classify(q)) for q in np.asarray(Q, float)),
                           dtype=np.uint8, count=len(Q))

    def colliding_pairs(self, q: NDArray[np.float64]) -> list[tuple[str, str]]:
        """Names of every colliding pair (for diagnostics and tests)."""
        self._fk(q)
        out = []
        for gm, gd in ((self.self_model, self.self_data), (self.env_model, self.env_data),
                       (self.object_model, self.object_data)):
            if gm is None:
                continue
            pin.updateGeometryPlacements(self.robot.model, self.data, gm, gd)
            pin.computeCollisions(gm, gd, False)
            for k, cp in enumerate(gm.collisionPairs):
                if gd.collisionResults[k].isCollision():
                    out.append((gm.geometryObjects[cp.first].name,
                                gm.geometryObjects[cp.second].name))
        return out
