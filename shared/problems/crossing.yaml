# Crossing foliated structure at the authors' scale (paper Sec. V, SPEC §2), the benchmark
# version. What makes it hard:
# * 6 x 8 grid of cells 0.10 m apart (x 0.25..0.75, y -0.35..0.35); the cells under the two
#   walls are dropped, every other cell is a placement manifold, intersected with every one
#   of the 100 sliding grasps (25 approach yaws all around the cup x 2 heights x 2 pitches).
# * The walls are 0.12 m tall (the hand holds the cup 6.5-8 cm above the table, so it cannot
#   pass over them) and form an S-shaped maze: start and goal are 0.7 m apart on opposite
#   sides, the cup must go round the far end of wall_a and the near end of wall_b (two
#   U-turns) and the hand must stay clear of the walls on the way.
# * The middle corridor is 0.24 m wide between the wall faces, little more than the Panda
#   hand is wide, so many slides through it fail motion planning within the budget.
# Measured (issue 10, mtg --local, 2 s per task): seeds 0-3 took 1, 1, 8 and 11 loops. The
# cup's yaw is free while it slides, so one grasp can sometimes go all the way in a single
# slide; the difficulty is that the long slides fail often, and learning which cells and
# grasps give short feasible slides (re-grasping) is what pays.
name: crossing
description: Slide the cup through an S-shaped maze of tall walls, re-grasping on free grid cells.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
    - {name: wall_a, box: [0.45, 0.06, 0.25], xyz: [0.375, -0.15, 0.125]}
    - {name: wall_b, box: [0.45, 0.06, 0.25], xyz: [0.625, 0.15, 0.125]}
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
