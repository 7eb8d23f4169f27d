# Crossing foliated structure at the authors' scale (paper Sec. V, SPEC §2), the benchmark
# version (`crossing-small` is the smoke test). What makes it hard:
# * 6 x 8 grid of cells 0.10 m apart (x 0.25..0.75, y -0.35..0.35); the 10 cells under the
#   two maze walls are dropped, every other cell (38) is a placement manifold, intersected
#   with every one of the 100 sliding grasps (25 approach yaws all around the cup x 2
#   heights x 2 pitches; 85 kept, 1314 intersections at construction seed 0).
# * The walls are 0.25 m tall: the hand holds the cup 6.5-8 cm above the table and cannot
#   pass over them, so the hand, not only the cup, must go round. They form an S-shaped
#   maze closed on the far side by far_wall (x 0.81): start and goal are 0.7 m apart on
#   opposite sides, and the cup must pass the 0.17 m gap between wall_a's end and
#   far_wall, then go back along the middle corridor (0.24 m between wall faces) and round
#   wall_b's near end (x < 0.34, next to the robot): two U-turns, four 90-degree turns.
# * The gaps are narrower than the Panda hand is wide (about 0.20 m across the fingers):
#   a slide can carry the cup into a gap cell only with the hand trailing on one side, so
#   which side the hand grasps from decides which walls a slide can pass, and long slides
#   through both gaps mostly time out; re-grasping on free cells (gap cells included) is
#   what works.
# Measured (issue 10, this geometry, `folifarm bench paper`, 2 s per motion task, 2 loaded
# cores): see BENCHMARKS.md. Before this redesign (0.12 m walls, no far wall, wide gaps)
# 6 of 12 sampled start->goal direct slides solved within 2 s; with it 2 of 12 (0.25 m walls,
# before the gaps were narrowed to 0.17 m).
name: crossing
description: Slide the cup through an S-shaped maze of tall walls, re-grasping on free grid cells.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
    - {name: wall_a, box: [0.50, 0.06, 0.25], xyz: [0.39, -0.15, 0.125]}
    - {name: wall_b, box: [0.51, 0.06, 0.25], xyz: [0.595, 0.15, 0.125]}
    - {name: far_wall, box: [0.04, 0.90, 0.25], xyz: [0.83, 0.0, 0.125]}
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
    constraint: {tilt_tolerance: 0.1, slide_on: table_top, height_tolerance: 0.005}
    min_placements: 2
intersect:
  - [cells, slide]
start: {foliation: cells, xy: [0.35, -0.35], q: home}
goal: {foliation: cells, xy: [0.35, 0.35], q: home}
construction: {ik_tries: 10, max_solutions: 2, pregrasp_distance: 0.09, approach_step: 0.01}
