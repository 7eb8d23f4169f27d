"""A SAPIEN 3 physics scene built from the project's scene description and the Panda.

Frames and units: the world frame is the robot base frame (``panda_link0`` at the origin),
positions in metres, angles in radians, poses as 4x4 homogeneous matrices ``X_AB`` (frame B
in frame A, see :mod:`folifarm.shared.transforms`). Arm configurations are 7-vectors in the
order of :attr:`folifarm.shared.robot.Robot.joint_names`; the two finger joints are driven to
:attr:`SapienSceneOptions.finger_opening` (the problem's, default
:data:`folifarm.shared.robot.FINGER_OPENING_M`) and never appear in those vectors.

Obstacles are static actors; the cup (``scene.object``, a cylinder, a box or a mesh's
hull: its own collision shape) is a dynamic actor whose frame is the centre of its base, z
up. Shapes and collision groups are made by :mod:`folifarm.workers.sim.shapes` (which
turns PhysX cylinders' local x axis onto z).

``sapien`` is imported inside functions only, so importing this module stays cheap. Without
a GPU only a physics-only scene can be made (``PhysxCpuSystem``); ``render=True`` asks for
the default render-capable scene and fails (without retrying) where there is no device.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from folifarm.shared.robot import FINGER_OPENING_M, TOOL_FRAME, load_panda
from folifarm.shared.scene import ManipulatedObject, Scene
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
    ``finger_opening``: where the finger drives hold each finger (m; the problem's
    ``finger_opening``, which the planner's model locks the fingers at).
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
    finger_opening: float = FINGER_OPENING_M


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
    """A built physics scene: ``scene`` (``sapien.Scene``), ``robot`` (the Panda's
    ``PhysxArticulation``), ``cup`` (the cup's entity, ``None`` when not placed or while
    held), ``obstacles`` (name -> static entity). Made by :func:`build_sapien_scene`."""

    def __init__(self, scene: sapien.Scene, robot: Any, description: Scene,
                 options: SapienSceneOptions) -> None:
        self.scene = scene
        self.robot = robot
        self.description = description
        self.options = options
        self.obstacles: dict[str, Any] = {}
        self.cup: Any | None = None
        self.held_shape: Any | None = None
        self.X_ToolObject: NDArray[np.float64] | None = None
        names = load_panda().joint_names
        joints = {j.get_name(): j for j in robot.get_active_joints()}
        self._arm_joints = [joints[n] for n in names]
        self._finger_joints = [j for n, j in joints.items() if n not in names]
        order = [j.get_name() for j in robot.get_active_joints()]
        self._arm_index = np.array([order.index(n) for n in names], dtype=int)
        self._finger_index = np.array([order.index(j.get_name()) for j in self._finger_joints],
                                      dtype=int)
        self._tool_link = robot.find_link_by_name(TOOL_FRAME)
        self._target = np.zeros(len(names))

    # -- robot state ---------------------------------------------------------------------

    def set_arm_qpos(self, q: ArrayLike) -> None:
        """Teleport the arm to ``q`` (7, rad) at rest; drive targets follow, fingers open."""
        q = np.asarray(q, dtype=float).reshape(-1)
        full = np.asarray(self.robot.get_qpos(), dtype=float).copy()
        full[self._arm_index] = q
        full[self._finger_index] = self.options.finger_opening
        self.robot.set_qpos(full.astype(np.float32))
        self.robot.set_qvel(np.zeros_like(full, dtype=np.float32))
        self.set_drive_target(q)

    def arm_qpos(self) -> NDArray[np.float64]:
        """Current arm joint positions (7, rad)."""
        return np.asarray(self.robot.get_qpos(), dtype=float)[self._arm_index]

    def arm_qvel(self) -> NDArray[np.float64]:
        """Current arm joint velocities (7, rad/s)."""
        return np.asarray(self.robot.get_qvel(), dtype=float)[self._arm_index]

    def set_drive_target(self, q: ArrayLike, qd: ArrayLike | None = None) -> None:
        """Set the arm drives' position target ``q`` (rad) and velocity target ``qd`` (rad/s,
        zero when omitted); finger drives stay at the open width."""
        q = np.asarray(q, dtype=float).reshape(-1)
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float).reshape(-1)
        for j, v, w in zip(self._arm_joints, q, qd, strict=True):
            j.set_drive_target(float(v))
            j.set_drive_velocity_target(float(w))
        for j in self._finger_joints:
            j.set_drive_target(self.options.finger_opening)
        self._target = q.copy()

    def drive_target(self) -> NDArray[np.float64]:
        """The arm drives' current position target (7, rad)."""
        return self._target.copy()

    def tool_pose(self) -> NDArray[np.float64]:
        """``X_WorldTool``: pose of ``panda_hand_tcp`` in the world (4x4, m)."""
        return pose_matrix(self._tool_link.get_entity_pose())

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
        """Drive the arm to ``q`` (7, rad) over ``steps`` steps and return the final error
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
        """Hold the cup rigidly at ``X_ToolObject`` (object frame in ``panda_hand_tcp``, 4x4).

        The free cup actor (if any) leaves the scene and the cup becomes a collision shape of
        the tool link (a driven/locked joint would let it spin). It never collides with the
        hand links. Only one attachment per scene: PhysX shapes cannot be detached again.
        """
        if self.held_shape is not None:
            raise RuntimeError("the cup is already attached (shapes cannot be detached)")
        X = np.asarray(X_ToolObject, dtype=float)
        if self.cup is not None:
            self.scene.remove_entity(self.cup)
            self.cup = None
        obj = self.description.object
        shape = physx_shape(obj.shape, self._material())  # the object's own collision shape
        shape.set_local_pose(sapien_pose(X @ obj.X_ObjectShape @ shape_local_pose(obj.shape)))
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
                       options: SapienSceneOptions | None = None) -> SapienScene:
    """Build the physics scene: static obstacles, the Panda fixed at the world origin with
    drives on every joint (fingers open), and the cup at ``object_pose`` (``X_WorldObject``,
    4x4; ``None`` leaves the cup out until :func:`place_object` or
    :meth:`SapienScene.attach_object`). The arm starts at rest in the home configuration.
    """
    from folifarm.shared.robot import home_configuration

    options = options or SapienSceneOptions()
    sc = _make_scene(options)
    material = sc.create_physical_material(options.static_friction, options.dynamic_friction,
                                           options.restitution)
    if options.ground_z is not None:
        sc.add_ground(options.ground_z, render=options.render, material=material)

    panda = load_panda()
    loader = sc.create_urdf_loader()
    builder = loader.load_file_as_articulation_builder(
        str(panda.files.urdf), srdf_file=str(panda.files.srdf),
        package_dir=str(panda.files.package_dir))
    if not options.render:
        for lb in builder.link_builders:
            lb.visual_records = []
    filter_self_collisions(builder, srdf_disabled_pairs(panda.files.srdf))
    robot = builder.build(fix_root_link=True)
    robot.set_name(panda.name)
    robot.set_solver_position_iterations(options.solver_position_iterations)
    robot.set_solver_velocity_iterations(options.solver_velocity_iterations)
    for joint in robot.get_active_joints():
        # PhysX joint friction is a coefficient on the joint's constraint force: the loader's
        # default (0.05) made the drives stick a few mrad short of their targets.
        joint.set_friction(options.joint_friction)
        joint.set_drive_property(options.drive_stiffness, options.drive_damping)

    result = SapienScene(sc, robot, scene, options)
    for obstacle in scene.obstacles:
        ob = sc.create_actor_builder()
        add_shape(ob, obstacle.shape, np.eye(4), material, 1000.0, static=True)
        if options.render:
            add_visual(ob, obstacle.shape, np.eye(4), (0.6, 0.6, 0.6, 1.0))
        ob.set_initial_pose(sapien_pose(obstacle.X_WorldShape))
        result.obstacles[obstacle.name] = ob.build_static(name=obstacle.name)
    result.set_arm_qpos(home_configuration())
    if object_pose is not None:
        place_object(result, object_pose)
    return result


def execute_path(sapien_scene: SapienScene, path: ArrayLike, steps_per_waypoint: int = 10,
                 *, start_at_first: bool = True, settle_steps: int = 0) -> float:
    """Drive the arm along ``path`` (``[n, 7]`` rad, joint order of ``load_panda()``) and
    return the largest tracking error (rad): ``max |reference - arm_qpos()|`` over joints and
    every simulated step, where the reference ramps linearly between consecutive waypoints
    over ``steps_per_waypoint`` steps (with velocity feed-forward).

    ``start_at_first`` teleports the arm to ``path[0]`` first; otherwise it drives there
    from its current drive target. ``settle_steps`` more steps hold the last waypoint (and
    count toward the error).
    """
    P = np.asarray(path, dtype=float)
    if P.ndim != 2 or P.shape[1] != 7 or len(P) == 0:
        raise ValueError(f"path must have shape [n, 7], got {P.shape}")
    s = sapien_scene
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
