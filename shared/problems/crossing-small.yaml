# SMOKE TEST ONLY (the benchmark problem is `crossing`): a small crossing structure with two
# low walls (4 cm high: the hand passes over them, only the cup must go around) and 4 x 7
# cells. Every planner solves it in about one loop, the baselines without re-grasping, so it
# does not discriminate between task planners; it is kept as a quick end-to-end check.
name: crossing-small
description: Slide the cup through a maze of low walls, re-grasping on free grid cells.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
    - {name: wall_a, box: [0.36, 0.06, 0.04], xyz: [0.43, 0.0, 0.02]}
    - {name: wall_b, box: [0.06, 0.24, 0.04], xyz: [0.50, -0.25, 0.02]}
  supports:
    - {name: table_top, top_of: table}
  object: {name: cup, radius: 0.035, height: 0.10}
foliations:
  - name: cells
    kind: placement
    support: table_top
    grid: {x: [0.35, 0.65], y: [-0.3, 0.3], spacing: 0.10}
  - name: slide
    kind: grasp
    grasps: {count: 100, heights: [0.065, 0.08], pitches_deg: [0.0, 30.0], yaw_range_deg: [60.0, 300.0]}
    constraint: {tilt_tolerance: 0.1, slide_on: table_top, height_tolerance: 0.005}
    min_placements: 2
intersect:
  - [cells, slide]
start: {foliation: cells, xy: [0.35, -0.2], q: home}
goal: {foliation: cells, xy: [0.35, 0.2], q: home}
construction: {ik_tries: 6, max_solutions: 2, pregrasp_distance: 0.09, approach_step: 0.01}
