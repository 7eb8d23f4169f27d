# SMOKE TEST ONLY (the benchmark problem is `sequential`): a roomy shelf (0.33 m between the
# boards, the start 0.13 m behind the upper board's front edge). Most drag grasps fit, so every
# planner solves it in one or two loops; kept as a quick end-to-end check.
name: sequential-small
description: Drag the cup out of a shelf's lower level, re-grasp, deliver it upright to the level above.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
    - {name: lower_board, box: [0.50, 0.60, 0.02], xyz: [0.60, 0.0, 0.09]}
    - {name: upper_board, box: [0.30, 0.60, 0.02], xyz: [0.70, 0.0, 0.44]}
    - {name: back_wall, box: [0.02, 0.60, 0.50], xyz: [0.86, 0.0, 0.35]}
    - {name: left_wall, box: [0.50, 0.02, 0.50], xyz: [0.60, 0.31, 0.35]}
    - {name: right_wall, box: [0.50, 0.02, 0.50], xyz: [0.60, -0.31, 0.35]}
  supports:
    - {name: lower_level, top_of: lower_board}
    - {name: upper_level, top_of: upper_board}
  object: {name: cup, radius: 0.035, height: 0.10}
foliations:
  - name: start_placement
    kind: placement
    support: lower_level
    poses: [{xy: [0.68, 0.0]}]
  - name: drag
    kind: grasp
    grasps: {count: 100, heights: [0.06, 0.08], pitches_deg: [0.0, 15.0], yaw_range_deg: [120.0, 240.0]}
    constraint: {tilt_tolerance: 0.1, slide_on: lower_level, height_tolerance: 0.005}
  - name: intermediate_placement
    kind: placement
    support: lower_level
    poses: [{xy: [0.48, 0.0]}]
  - name: deliver
    kind: grasp
    grasps: {count: 100, heights: [0.06, 0.08], pitches_deg: [0.0, 20.0], yaw_range_deg: [120.0, 240.0]}
    constraint: {tilt_tolerance: 0.1}
  - name: goal_placement
    kind: placement
    support: upper_level
    poses: [{xy: [0.68, 0.0]}]
intersect:
  - [start_placement, drag]
  - [drag, intermediate_placement]
  - [intermediate_placement, deliver]
  - [deliver, goal_placement]
start: {foliation: start_placement, index: 0, q: home}
goal: {foliation: goal_placement, index: 0, q: home}
construction: {ik_tries: 10, max_solutions: 2, pregrasp_distance: 0.09, approach_step: 0.01}
