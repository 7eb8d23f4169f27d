# Crossing foliated structure at the authors' scale (paper Sec. V, SPEC §2), the benchmark
# version (`crossing-small` is the smoke test). What makes it hard:
# * 6 x 8 grid of cells 0.10 m apart (x 0.25..0.75, y -0.35..0.35); the cells under the two
#   maze walls are dropped (39 placement manifolds at construction seed 0), every one
#   intersected with every one of the 100 sliding grasps (25 approach yaws all around the
#   cup x 2 heights x 2 pitches; 90 kept, 1752 intersections).
# * A sliding cup stays on the table (its base centre over the table top inset by its
#   radius; before issue 10's fix a "slide" could swing it round the back of the robot, off
#   the table, and so skip the maze).
# * The walls are 0.12 m tall: taller than the cup (0.10 m) and than the hand holding it
#   (grasp heights 6.5-8 cm), low enough for the forearm to reach over. They form an S-shaped
#   maze closed on the far side by far_wall (x 0.81): start (0.35, -0.35) and goal
#   (0.35, 0.35) lie on opposite sides of both walls, 0.7 m apart; the cup must go out
#   along the near corridor, through the 0.24 m gap between wall_a's end (x 0.57) and
#   far_wall, back along the middle corridor (0.39 m between wall faces) and round wall_b's
#   near end (x < 0.34, next to the robot): two U-turns, a path of about 1.7 m.
# * The hand keeps its side of the cup for a whole slide (yaw_tolerance 0.5 rad: the cup's
#   heading stays within 29 degrees of its placement's), and it cannot pass over a wall:
#   where the maze turns back, the hand is on the wrong side for the next leg, so a plan
#   re-grasps on a free cell at the turns (7 slides in a trial plan). No grasp
#   reaches both the start and the goal cell, so every task sequence re-grasps at least
#   once; which cells and grasps connect is what the planners must find out, and most
#   candidate slides fail (they cross a wall, or need the hand where a wall is).
# Measured (issue 10, `folifarm bench paper`, 2 s per motion task, 2 cores): see
# BENCHMARKS.md. A probe of 1 s slides between neighbouring cells (8 grasps per pair, the
# closest pair of IK solutions) connects the start to the goal only through the S (15
# cells). Trials of this layout: with the heading free, mtg solved in 1-4 loops (about 15 %
# of its tasks failing); with 0.25 m walls the near corridor's slides all failed (the arm
# must reach over the wall) and the start cell was cut off.
name: crossing
description: Slide the cup through an S-shaped maze of walls taller than it, re-grasping on free grid cells.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
    - {name: wall_a, box: [0.77, 0.06, 0.12], xyz: [0.185, -0.225, 0.06]}
    - {name: wall_b, box: [0.51, 0.06, 0.12], xyz: [0.595, 0.225, 0.06]}
    - {name: far_wall, box: [0.04, 0.90, 0.12], xyz: [0.83, 0.0, 0.06]}
  supports:
    - {name: table_top, top_of: table}
  object: {name: cup, radius: 0.035, height: 0.10}
foliations:
  - name: cells
    kind: placement
    support: table_top
    grid: {x: [0.25, 0.75], y: [-0.35, 0.35], spacing: 0.10}
  - name: slide
    kind: grasp
    grasps: {count: 100, heights: [0.065, 0.08], pitches_deg: [0.0, 30.0], yaw_range_deg: [0.0, 360.0]}
    constraint: {tilt_tolerance: 0.1, slide_on: table_top, height_tolerance: 0.005, yaw_tolerance: 0.5}
    min_placements: 2
intersect:
  - [cells, slide]
start: {foliation: cells, xy: [0.35, -0.35], q: home}
goal: {foliation: cells, xy: [0.35, 0.35], q: home}
construction: {ik_tries: 10, max_solutions: 2, pregrasp_distance: 0.09, approach_step: 0.01}
