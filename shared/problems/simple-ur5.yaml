# The `simple` task on the `ur5` preset (issue 24): a 6-DoF arm whose URDF ends at the
# tool0 flange, holding the cup with the preset's parametric parallel-jaw gripper. It tests
# that nothing assumes the Panda: 6 joints, another tool frame (between the generated pads),
# gripper links that are not in the URDF, the UR5's own roadmap. The UR5's base stands on
# the table top (world z = 0).
name: simple-ur5
description: The UR5 slides the cup upright 0.46 m across a table, no obstacles, no re-grasp.
robot: ur5
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
  supports:
    - {name: table_top, top_of: table}
  object: {name: cup, radius: 0.035, height: 0.10}
foliations:
  - name: start_placement
    kind: placement
    support: table_top
    poses: [{xy: [0.5, -0.23], yaw: 0.0}]
  - name: slide
    kind: grasp
    grasps: {count: 100, heights: [0.06, 0.08], pitches_deg: [0.0, 30.0], yaw_range_deg: [60.0, 300.0]}
    constraint: {tilt_tolerance: 0.1, slide_on: table_top, height_tolerance: 0.005}
  - name: goal_placement
    kind: placement
    support: table_top
    poses: [{xy: [0.5, 0.23], yaw: 0.0}]
intersect:
  - [start_placement, slide]
  - [slide, goal_placement]
start: {foliation: start_placement, index: 0, q: home}
goal: {foliation: goal_placement, index: 0, q: home}
construction: {ik_tries: 10, max_solutions: 2, pregrasp_distance: 0.09, approach_step: 0.01}
