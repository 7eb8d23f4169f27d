"""A SAPIEN 3 physics scene built from the project's scene description and a robot.

The robot is a :class:`~folifarm.shared.robot.Robot` (the problem's description, loaded by
:func:`~folifarm.shared.robot.load_robot`): SAPIEN loads its URDF (mesh URIs resolved with the
description's ``package_dirs``), the SRDF's disabled pairs become collision groups, a
parametric parallel jaw is added as three boxes on its mount link (where
:func:`folifarm.shared.robot.load_robot` puts them), and every joint gets a PD drive: the arm
joints (``arm_joints``) track the plan, every other movable joint is held at its locked
value (:attr:`~folifarm.shared.robot.Robot.fixed_joints`, e.g. the Panda's fingers).

Frames and units: the world frame is the robot base frame (its ``base_link`` at the origin),
positions in metres, angles in radians, poses as 4x4 homogeneous matrices ``X_AB`` (frame B
in frame A, see :mod:`folifarm.shared.transforms`). Arm configurations are ``dof``-vectors in
the order of :attr:`folifarm.shared.robot.Robot.joint_names`; locked joints never appear in
them. The tool frame is the robot's (a URDF link, or an offset frame that SAPIEN has no link
for: its pose is computed from the link it is fixed to).

Obstacles are static actors; the cup (``scene.object``, a cylinder, a box or a mesh's
hull: its own collision shape) is a dynamic actor whose frame is the centre of its base, z
up. Shapes and collision groups are made by :mod:`folifarm.workers.sim.shapes` (which
turns PhysX cylinders' local x axis onto z).

``sapien`` is imported inside functions only, so importing this module stays cheap. Without
a GPU only a physics-only scene can be made (``PhysxCpuSystem``); ``render=True`` asks for
the default render-capable scene and fails (without retrying) where there is no device.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from folifarm.shared.robot import Robot, default_robot, load_robot
from folifarm.shared.robot_description import RobotDescription, RobotError
from folifarm.shared.scene import ManipulatedObject, Scene
from folifarm.workers.sim.robot_urdf import add_jaw, link_of_frame, resolved_urdf
from folifarm.workers.sim.shapes import (
    HELD_BIT,
    add_shape,
    add_visual,
    attach_shape,
    convex_render_shape,
    filter_self_collisions,
    physx_shape,
    pose_matrix,
    sapien_pose,
    shape_local_pose,
    srdf_disabled_pairs,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    import sapien


@dataclass(frozen=True)
class SapienSceneOptions:
    """How the physics scene is built and driven.

    ``timestep``: simulation step (s). ``render``: ask for a render-capable scene (needs a
    GPU with Vulkan) and keep the robot's visual meshes. ``drive_stiffness`` (N m/rad) and
    ``drive_damping`` (N m s/rad): PD gains of every joint drive. ``gravity_compensation``:
    apply the passive (gravity + Coriolis) joint forces before every step.
    ``object_density`` (kg/m^3), ``static_friction``/``dynamic_friction``/``restitution``:
    the cup's and obstacles' material. ``ground_z``: height (m) of an extra ground plane,
    or ``None`` for none. ``joint_friction``: PhysX joint friction coefficient (unitless).
    ``solver_*_iterations``: the articulation's PhysX solver iterations.
    ``jaw_density`` (kg/m^3): a parametric parallel jaw's boxes.
    """

    timestep: float = 1.0 / 500.0
    render: bool = False
    drive_stiffness: float = 2000.0
    drive_damping: float = 200.0
    gravity_compensation: bool = True
    object_density: float = 500.0
    static_friction: float = 0.8
    dynamic_friction: float = 0.6
    restitution: float = 0.0
    ground_z: float | None = None
    joint_friction: float = 0.0
    solver_position_iterations: int = 16
    solver_velocity_iterations: int = 4
    jaw_density: float = 1000.0


def _make_scene(options: SapienSceneOptions) -> sapien.Scene:
    import warnings

    with warnings.catch_warnings():  # "failed to find system libvulkan": irrelevant on CPU
        warnings.simplefilter("ignore")
        import sapien

    if options.render:
        # Render-capable scene; raises where there is no Vulkan device. Never retried in the
        # same process (a second attempt after a failure has segfaulted).
        scene = sapien.Scene()
    else:
        scene = sapien.Scene(systems=[sapien.physx.PhysxCpuSystem()])
    scene.set_timestep(options.timestep)
    return scene


class SapienScene:
    """A built physics scene: ``scene`` (``sapien.Scene``), ``robot`` (the robot's
    ``PhysxArticulation``), ``robot_model`` (its :class:`~folifarm.shared.robot.Robot`),
    ``cup`` (the cup's entity, ``None`` when not placed or while held), ``obstacles`` (name
    -> static entity). Made by :func:`build_sapien_scene`."""

    def __init__(self, scene: sapien.Scene, robot: Any, description: Scene,
                 options: SapienSceneOptions, robot_model: Robot) -> None:
        self.scene = scene
        self.robot = robot
        self.robot_model = robot_model
        self.description = description
        self.options = options
        self.obstacles: dict[str, Any] = {}
        self.cup: Any | None = None
        self.held_shape: Any | None = None
        self.X_ToolObject: NDArray[np.float64] | None = None
        names = robot_model.joint_names
        joints = {j.get_name(): j for j in robot.get_active_joints()}
        missing = [n for n in names if n not in joints]
        if missing:
            raise RobotError("robot.arm_joints", f"SAPIEN loaded no movable joint "
                             f"{missing[0]!r} from the URDF")
        locked = dict(robot_model.fixed_joints)
        self._arm_joints = [joints[n] for n in names]
        self._locked_joints = [j for n, j in joints.items() if n not in names]
        # every movable joint outside the arm is held where the planning model locks it
        self._locked_values = np.array([locked.get(j.get_name(), 0.0)
                                        for j in self._locked_joints], dtype=float)
        order = [j.get_name() for j in robot.get_active_joints()]
        self._arm_index = np.array([order.index(n) for n in names], dtype=int)
        self._locked_index = np.array([order.index(j.get_name()) for j in self._locked_joints],
                                      dtype=int)
        link_names = {link.get_name() for link in robot.get_links()}
        tool_link, self._X_LinkTool = link_of_frame(robot_model, robot_model.tool_frame,
                                                    link_names)
        self._tool_link = robot.find_link_by_name(tool_link)
        self._target = np.zeros(len(names))

    @property
    def dof(self) -> int:
        return len(self._arm_joints)

    # -- robot state ---------------------------------------------------------------------

    def set_arm_qpos(self, q: ArrayLike) -> None:
        """Teleport the arm to ``q`` (dof, rad) at rest; drive targets follow, locked joints
        at their locked values."""
        q = np.asarray(q, dtype=float).reshape(-1)
        full = np.asarray(self.robot.get_qpos(), dtype=float).copy()
        full[self._arm_index] = q
        full[self._locked_index] = self._locked_values
        self.robot.set_qpos(full.astype(np.float32))
        self.robot.set_qvel(np.zeros_like(full, dtype=np.float32))
        self.set_drive_target(q)

    def arm_qpos(self) -> NDArray[np.float64]:
        """Current arm joint positions (dof, rad)."""
        return np.asarray(self.robot.get_qpos(), dtype=float)[self._arm_index]

    def arm_qvel(self) -> NDArray[np.float64]:
        """Current arm joint velocities (dof, rad/s)."""
        return np.asarray(self.robot.get_qvel(), dtype=float)[self._arm_index]

    def set_drive_target(self, q: ArrayLike, qd: ArrayLike | None = None) -> None:
        """Set the arm drives' position target ``q`` (rad) and velocity target ``qd`` (rad/s,
        zero when omitted); the locked joints' drives stay at their locked values."""
        q = np.asarray(q, dtype=float).reshape(-1)
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float).reshape(-1)
        for j, v, w in zip(self._arm_joints, q, qd, strict=True):
            j.set_drive_target(float(v))
            j.set_drive_velocity_target(float(w))
        for j, v in zip(self._locked_joints, self._locked_values, strict=True):
            j.set_drive_target(float(v))
        self._target = q.copy()

    def drive_target(self) -> NDArray[np.float64]:
        """The arm drives' current position target (dof, rad)."""
        return self._target.copy()

    def tool_pose(self) -> NDArray[np.float64]:
        """``X_WorldTool``: pose of the robot's tool frame in the world (4x4, m)."""
        return pose_matrix(self._tool_link.get_entity_pose()) @ self._X_LinkTool

    def object_pose(self) -> NDArray[np.float64] | None:
        """``X_WorldObject`` of the cup (base centre, z along its axis): from the free actor,
        from the tool while held, ``None`` when the cup is not in the scene."""
        if self.cup is not None:
            return pose_matrix(self.cup.get_pose())
        if self.X_ToolObject is not None:
            return self.tool_pose() @ self.X_ToolObject
        return None

    # -- simulation ----------------------------------------------------------------------

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps of ``options.timestep`` s, compensating gravity if asked."""
        for _ in range(n):
            if self.options.gravity_compensation:
                self.robot.set_qf(self.robot.compute_passive_force(True, True))
            self.scene.step()

    def drive_to(self, q: ArrayLike, steps: int, *, interpolate: bool = True) -> float:
        """Drive the arm to ``q`` (dof, rad) over ``steps`` steps and return the final error
        ``max |q - arm_qpos()|`` (rad). With ``interpolate`` the target ramps linearly from
        the current target (with the matching velocity target) and holds ``q`` at the end;
        otherwise ``q`` is the target for every step."""
        q = np.asarray(q, dtype=float).reshape(-1)
        steps = max(int(steps), 1)
        if interpolate:
            start = self._target.copy()
            qd = (q - start) / (steps * self.options.timestep)
            for k in range(1, steps + 1):
                last = k == steps
                self.set_drive_target(start + (q - start) * (k / steps), None if last else qd)
                self.step()
        else:
            self.set_drive_target(q)
            self.step(steps)
        return float(np.max(np.abs(q - self.arm_qpos())))

    # -- the cup -------------------------------------------------------------------------

    def attach_object(self, X_ToolObject: ArrayLike) -> None:
        """Hold the cup rigidly at ``X_ToolObject`` (object frame in the tool frame, 4x4).

        The free cup actor (if any) leaves the scene and the cup becomes a collision shape of
        the link the tool frame is fixed to (a driven/locked joint would let it spin). It
        never collides with the hand links. Only one attachment per scene: PhysX shapes
        cannot be detached again.
        """
        if self.held_shape is not None:
            raise RuntimeError("the cup is already attached (shapes cannot be detached)")
        X = np.asarray(X_ToolObject, dtype=float)
        if self.cup is not None:
            self.scene.remove_entity(self.cup)
            self.cup = None
        obj = self.description.object
        shape = physx_shape(obj.shape, self._material())  # the object's own collision shape
        shape.set_local_pose(sapien_pose(self._X_LinkTool @ X @ obj.X_ObjectShape
                                         @ shape_local_pose(obj.shape)))
        shape.set_density(self.options.object_density)
        shape.set_collision_groups([1, 1, HELD_BIT, 0])
        self._tool_link.attach(shape)
        self.held_shape = shape
        self.X_ToolObject = X.copy()

    def _material(self) -> Any:
        o = self.options
        return self.scene.create_physical_material(o.static_friction, o.dynamic_friction,
                                                   o.restitution)


def place_object(sapien_scene: SapienScene, X_WorldObject: ArrayLike) -> Any:
    """Add (or move) the free cup actor at ``X_WorldObject`` (base centre, 4x4, m), at rest."""
    s = sapien_scene
    if s.held_shape is not None:
        raise RuntimeError("the cup is held by the tool")
    X = np.asarray(X_WorldObject, dtype=float)
    if s.cup is None:
        s.cup = _build_cup(s.scene, s.description.object, s._material(), s.options)
    s.cup.set_pose(sapien_pose(X))
    body = s.cup.find_component_by_type(_rigid_dynamic())
    body.set_linear_velocity([0.0, 0.0, 0.0])
    body.set_angular_velocity([0.0, 0.0, 0.0])
    return s.cup


def _rigid_dynamic() -> type:
    import sapien

    return sapien.physx.PhysxRigidDynamicComponent


def _build_cup(scene: sapien.Scene, obj: ManipulatedObject, material: Any,
               options: SapienSceneOptions) -> Any:
    builder = scene.create_actor_builder()
    shape, color = obj.shape, (0.8, 0.3, 0.2, 1.0)
    if shape.kind != "convex":
        add_shape(builder, shape, obj.X_ObjectShape, material, options.object_density,
                  static=False)
        if options.render:
            add_visual(builder, shape, obj.X_ObjectShape, color)
        return builder.build(name=obj.name)
    # A mesh object's hull: the actor builder reads convex meshes from files only, and the
    # problem carries the vertices (never a path), so the shape joins the built body.
    import sapien

    builder.set_name(obj.name)
    entity = builder.build_entity()
    attach_shape(entity.find_component_by_type(_rigid_dynamic()), shape, obj.X_ObjectShape,
                 material, options.object_density)
    if options.render:
        visual = sapien.render.RenderBodyComponent()
        visual.attach(convex_render_shape(shape, obj.X_ObjectShape, color))
        entity.add_component(visual)
    entity.name = obj.name
    scene.add_entity(entity)
    return entity


def build_sapien_scene(scene: Scene, object_pose: ArrayLike | None = None,
                       options: SapienSceneOptions | None = None,
                       robot: Robot | RobotDescription | None = None) -> SapienScene:
    """Build the physics scene: static obstacles, ``robot`` (a problem's robot or its
    description; default: :func:`~folifarm.shared.robot.default_robot`) fixed at the world
    origin with drives on every joint (locked joints at their locked values), and the cup at
    ``object_pose`` (``X_WorldObject``, 4x4; ``None`` leaves the cup out until
    :func:`place_object` or :meth:`SapienScene.attach_object`). The arm starts at rest in the
    robot's home configuration.
    """
    if robot is None:
        robot = default_robot()
    elif isinstance(robot, RobotDescription):
        robot = load_robot(robot)
    d = robot.description
    options = options or SapienSceneOptions()
    sc = _make_scene(options)
    material = sc.create_physical_material(options.static_friction, options.dynamic_friction,
                                           options.restitution)
    if options.ground_z is not None:
        sc.add_ground(options.ground_z, render=options.render, material=material)

    loader = sc.create_urdf_loader()
    with tempfile.TemporaryDirectory(prefix="folifarm-urdf-") as folder:
        builder = loader.load_file_as_articulation_builder(
            str(resolved_urdf(d, Path(folder), visuals=options.render)))
    if not options.render:
        for lb in builder.link_builders:
            lb.visual_records = []
    names = {lb.name for lb in builder.link_builders}
    jaw = add_jaw(builder, robot, material, options.jaw_density, options.render)
    hand = {link_of_frame(robot, link, names, "robot.gripper.links")[0]
            for link in d.gripper.links}
    pairs = srdf_disabled_pairs(d.srdf) if d.srdf is not None else []
    filter_self_collisions(builder, pairs, hand, rigid=() if jaw is None else (jaw[1],))
    art = builder.build(fix_root_link=True)
    art.set_name(d.name)
    art.set_solver_position_iterations(options.solver_position_iterations)
    art.set_solver_velocity_iterations(options.solver_velocity_iterations)
    for joint in art.get_active_joints():
        # PhysX joint friction is a coefficient on the joint's constraint force: the loader's
        # default (0.05) made the drives stick a few mrad short of their targets.
        joint.set_friction(options.joint_friction)
        joint.set_drive_property(options.drive_stiffness, options.drive_damping)

    result = SapienScene(sc, art, scene, options, robot)
    for obstacle in scene.obstacles:
        ob = sc.create_actor_builder()
        add_shape(ob, obstacle.shape, np.eye(4), material, 1000.0, static=True)
        if options.render:
            add_visual(ob, obstacle.shape, np.eye(4), (0.6, 0.6, 0.6, 1.0))
        ob.set_initial_pose(sapien_pose(obstacle.X_WorldShape))
        result.obstacles[obstacle.name] = ob.build_static(name=obstacle.name)
    result.set_arm_qpos(robot.home)
    if object_pose is not None:
        place_object(result, object_pose)
    return result


def execute_path(sapien_scene: SapienScene, path: ArrayLike, steps_per_waypoint: int = 10,
                 *, start_at_first: bool = True, settle_steps: int = 0) -> float:
    """Drive the arm along ``path`` (``[n, dof]`` rad, the robot's joint order) and
    return the largest tracking error (rad): ``max |reference - arm_qpos()|`` over joints and
    every simulated step, where the reference ramps linearly between consecutive waypoints
    over ``steps_per_waypoint`` steps (with velocity feed-forward).

    ``start_at_first`` teleports the arm to ``path[0]`` first; otherwise it drives there
    from its current drive target. ``settle_steps`` more steps hold the last waypoint (and
    count toward the error).
    """
    s = sapien_scene
    P = np.asarray(path, dtype=float)
    if P.ndim != 2 or P.shape[1] != s.dof or len(P) == 0:
        raise ValueError(f"path must have shape [n, {s.dof}], got {P.shape}")
    dt = s.options.timestep
    m = max(int(steps_per_waypoint), 1)
    if start_at_first:
        s.set_arm_qpos(P[0])
        prev = P[0]
        rest = P[1:]
    else:
        prev = s.drive_target()
        rest = P
    worst = 0.0
    for wp in rest:
        qd = (wp - prev) / (m * dt)
        for k in range(1, m + 1):
            ref = prev + (wp - prev) * (k / m)
            s.set_drive_target(ref, qd)
            s.step()
            worst = max(worst, float(np.max(np.abs(ref - s.arm_qpos()))))
        prev = wp
    s.set_drive_target(prev)
    for _ in range(max(int(settle_steps), 0)):
        s.step()
        worst = max(worst, float(np.max(np.abs(prev - s.arm_qpos()))))
    return worst
