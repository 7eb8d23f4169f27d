# Simple foliated structure with obstacles (paper Sec. V, SPEC §2): the same slide as
# `simple`, with a pillar and a block standing between the start and goal placements.
name: simple-obstacles
description: Slide the cup upright 0.46 m across a table around obstacles, no re-grasp.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
    - {name: pillar, cylinder: {radius: 0.025, length: 0.30}, xyz: [0.52, 0.0, 0.15]}
    - {name: block, box: [0.05, 0.05, 0.12], xyz: [0.70, 0.0, 0.06]}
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
    grasps: {count: 100, heights: [0.06, 0.08], pitches_deg: [0.0, 30.0], yaw_range_deg: [110.0, 250.0]}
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
