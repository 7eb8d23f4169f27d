# Simple foliated structure (paper Sec. V, SPEC §2): slide the cup 0.46 m across a table
# without re-grasping. The Panda's base stands on the table top (world z = 0).
name: simple
description: Slide the cup upright 0.46 m across a table, no obstacles, no re-grasp.
robot: panda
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
