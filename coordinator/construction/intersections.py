"""Intersections between placement and grasp manifolds (SPEC §1–2, "Intersections").

For placement ``X_WorldObject`` and grasp ``X_ObjectHand`` the grasp configuration puts the
tool at ``X_WorldTool = X_WorldObject @ X_ObjectHand`` (IK from a few seeds; solutions within
``dedup_tolerance`` rad merged). It must be collision-free with the object standing there,
contact between the gripper links and the object being allowed at this configuration only
(except for a mesh object, whose antipodal grasps must leave the open hand clear of it);
collision-free with the object held (the grasp manifold's world); and satisfy the grasp
manifold's constraint. The pre-grasp is the tool backed off ``pregrasp_distance`` m along its
approach axis; the straight Cartesian segment between them is followed by IK in
``approach_step`` m steps (joint-space sub-steps of at most ``MOTION_RESOLUTION`` rad in
between), every waypoint but the grasp itself checked against the standing object with no
contact allowed. The stored motion runs pre-grasp → grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from folifarm.coordinator.construction.spec import ConstructionSpec
from folifarm.shared.collision import CollisionWorld, ObjectState
from folifarm.shared.constraint import ManifoldConstraint
from folifarm.shared.ik import IKOptions, solve_ik_once
from folifarm.shared.robot import Robot
from folifarm.shared.scene import ObjectShapeKind, Scene
from folifarm.shared.transforms import inverse, translate

MAX_APPROACH_JOINT_JUMP = 0.3  # rad between IK solutions 1 approach step apart
MOTION_RESOLUTION = 0.05  # rad: largest joint step between stored motion waypoints
_APPROACH_IK = IKOptions(max_iterations=60, max_step=0.1)


@dataclass(frozen=True)
class GraspSide:
    """What the intersection builder needs of one grasp foliation."""

    grasps: NDArray[np.float64]  # [n, 4, 4] X_ObjectHand
    tilt_tolerance: float
    slide_height: float | None
    height_tolerance: float
    slide_obstacle: str | None
    yaw_tolerance: float | None = None
    slide_region: tuple[float, float, float, float] | None = None  # see support_region


class PlacementIntersector:
    """Intersections of one placement with many grasps; reuses worlds and IK seeds."""

    def __init__(self, robot: Robot, scene: Scene, X_WorldObject: NDArray[np.float64],
                 cons: ConstructionSpec, rng: np.random.Generator) -> None:
        self.robot = robot
        self.scene = scene
        self.X_WorldObject = X_WorldObject
        self.cons = cons
        self.rng = rng
        self.data = robot.new_data()
        # A mesh's grasp puts the pads on its contacts with the gripper locked open, so the
        # hand must clear the object there too (its palm behind a contact line near the far
        # side does not: grasps.py); a cylinder's and a box's grasps are checked as always.
        hand_contact = scene.object.kind is not ObjectShapeKind.MESH
        self.grasp_world = CollisionWorld(robot, scene, ObjectState.standing(
            X_WorldObject, allow_hand_contact=hand_contact), cons.clearance)
        self.approach_world = CollisionWorld(robot, scene, ObjectState.standing(X_WorldObject),
                                             cons.clearance)
        self._seeds: list[NDArray[np.float64]] = []

    def _approach(self, q_grasp: NDArray[np.float64], X_WorldTool: NDArray[np.float64]
                  ) -> NDArray[np.float64] | None:
        n = int(round(self.cons.pregrasp_distance / self.cons.approach_step))
        path = [q_grasp]
        q = q_grasp
        for k in range(1, n + 1):
            target = translate(X_WorldTool, (0.0, 0.0, -k * self.cons.approach_step))
            q_next = solve_ik_once(self.robot, target, q, _APPROACH_IK, self.data)
            if q_next is None or np.abs(q_next - q).max() > MAX_APPROACH_JOINT_JUMP:
                return None
            n_sub = int(np.ceil(np.abs(q_next - q).max() / MOTION_RESOLUTION))
            for s in range(1, n_sub + 1):
                q_sub = q + (q_next - q) * (s / n_sub)
                if not self.approach_world.is_free(q_sub):
                    return None
                path.append(q_sub)
            q = q_next
        return np.stack(path[::-1])

    def intersect(self, X_ObjectHand: NDArray[np.float64], held_world: CollisionWorld,
                  constraint: ManifoldConstraint) -> list[NDArray[np.float64]]:
        """Approach motions ``[k, dof]`` (pre-grasp → grasp) for one grasp; maybe empty."""
        X_WorldTool = self.X_WorldObject @ X_ObjectHand
        shoulder, reach = self.robot.reach
        if np.linalg.norm(X_WorldTool[:3, 3] - shoulder) > reach:
            return []
        seeds = list(self._seeds[-2:])
        seeds.extend(self.robot.random_configurations(self.rng,
                                                      max(0, self.cons.ik_tries - len(seeds))))
        found: list[NDArray[np.float64]] = []
        motions: list[NDArray[np.float64]] = []
        for seed in seeds:
            q = solve_ik_once(self.robot, X_WorldTool, seed, IKOptions(), self.data)
            if q is not None:
                q = self.robot.nearest_equivalent(q, self.robot.home)
            if q is None or any(np.linalg.norm(q - f) < self.cons.dedup_tolerance for f in found):
                continue
            found.append(q)
            if not (self.grasp_world.is_free(q) and held_world.is_free(q)
                    and constraint.satisfied_at(self.robot.fk(q, self.data))):
                continue
            motion = self._approach(q, X_WorldTool)
            if motion is None:
                continue
            motions.append(motion)
            self._seeds.append(q)
            if len(motions) >= self.cons.max_solutions:
                break
        return motions


def held_world(robot: Robot, scene: Scene, X_ObjectHand: NDArray[np.float64], side: GraspSide,
               clearance: float) -> CollisionWorld:
    ignore = (side.slide_obstacle,) if side.slide_obstacle else ()
    return CollisionWorld(robot, scene, ObjectState.held(inverse(X_ObjectHand), ignore),
                          clearance)


def grasp_constraint(X_ObjectHand: NDArray[np.float64], side: GraspSide) -> ManifoldConstraint:
    return ManifoldConstraint.for_grasp(X_ObjectHand, side.tilt_tolerance, side.slide_height,
                                        side.height_tolerance, side.yaw_tolerance,
                                        side.slide_region)
