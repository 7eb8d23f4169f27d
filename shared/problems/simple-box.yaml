# The `simple` task with a box instead of a cup (issue 24): slide a 5 x 5 x 12 cm box
# upright 0.46 m across the table without re-grasping. It tests the box object end to end:
# the `box:` object form, grasps closing on the box's parallel vertical faces (5 cm apart,
# inside the Panda's 8 cm opening; from the sides at 90°, 180° and 270°, two heights, two
# pitches), placements and the slide region inset by the box's half-diagonal footprint, and
# the box as the one collision shape of construction, the worker, verification, SAPIEN and
# the viewer.
name: simple-box
description: Slide a box upright 0.46 m across a table, no obstacles, no re-grasp.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
  supports:
    - {name: table_top, top_of: table}
  object: {name: box, box: [0.05, 0.05, 0.12]}
foliations:
  - name: start_placement
    kind: placement
    support: table_top
    poses: [{xy: [0.5, -0.23], yaw: 0.0}]
  - name: slide
    kind: grasp
    grasps: {count: 12, heights: [0.06, 0.09], pitches_deg: [0.0, 30.0], yaw_range_deg: [60.0, 300.0]}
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
