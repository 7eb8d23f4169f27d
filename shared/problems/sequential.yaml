# Sequential foliated structure (paper Sec. V, SPEC §2), the benchmark version
# (`sequential-small` is the smoke test). What makes it hard:
# * The lower level is tight: 0.17 m between the lower board's top (z 0.10) and the upper
#   board's underside (z 0.27), and the cup starts 0.17 m deep under the upper board. The
#   hand holds the cup 6-8 cm above the board, so the wrist and forearm must reach in nearly
#   flat: only 17 of the 100 drag grasps fit at all (construction seed 0), and about half
#   of the drags of those that fit time out at 2 s.
# * The drag is 0.23 m out along the lower board to an intermediate placement just in front
#   of the upper board (cup edge 1.5 cm from the board's front edge); from there the cup is
#   delivered upright (tilt <= 0.1 rad) onto the upper board, so it must rise almost
#   straight up past the upper board's front edge (z 0.29) and then move 0.23 m in, under a
#   top board only 0.20 m above the upper level: 35 of 100 deliver grasps are kept, and
#   3 of 10 sampled deliveries solved within 2 s (9 of 10 before this redesign, which had a
#   0.19 m lower level, a 0.26 m upper one and the intermediate placement 2 cm further out).
# Measured with `folifarm bench paper`, 2 s per motion task: see BENCHMARKS.md.
name: sequential
description: Drag the cup out of a tight shelf level, re-grasp, deliver it upright over the upper board's edge.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
    - {name: lower_board, box: [0.50, 0.60, 0.02], xyz: [0.60, 0.0, 0.09]}
    - {name: upper_board, box: [0.30, 0.60, 0.02], xyz: [0.70, 0.0, 0.28]}
    - {name: top_board, box: [0.30, 0.60, 0.02], xyz: [0.70, 0.0, 0.50]}
    - {name: back_wall, box: [0.02, 0.60, 0.60], xyz: [0.86, 0.0, 0.30]}
    - {name: left_wall, box: [0.50, 0.02, 0.60], xyz: [0.60, 0.31, 0.30]}
    - {name: right_wall, box: [0.50, 0.02, 0.60], xyz: [0.60, -0.31, 0.30]}
  supports:
    - {name: lower_level, top_of: lower_board}
    - {name: upper_level, top_of: upper_board}
  object: {name: cup, radius: 0.035, height: 0.10}
foliations:
  - name: start_placement
    kind: placement
    support: lower_level
    poses: [{xy: [0.72, 0.0]}]
  - name: drag
    kind: grasp
    grasps: {count: 100, heights: [0.06, 0.08], pitches_deg: [0.0, 15.0], yaw_range_deg: [120.0, 240.0]}
    constraint: {tilt_tolerance: 0.1, slide_on: lower_level, height_tolerance: 0.005}
  - name: intermediate_placement
    kind: placement
    support: lower_level
    poses: [{xy: [0.49, 0.0]}]
  - name: deliver
    kind: grasp
    grasps: {count: 100, heights: [0.06, 0.08], pitches_deg: [0.0, 20.0], yaw_range_deg: [120.0, 240.0]}
    constraint: {tilt_tolerance: 0.1}
  - name: goal_placement
    kind: placement
    support: upper_level
    poses: [{xy: [0.72, 0.0]}]
intersect:
  - [start_placement, drag]
  - [drag, intermediate_placement]
  - [intermediate_placement, deliver]
  - [deliver, goal_placement]
start: {foliation: start_placement, index: 0, q: home}
goal: {foliation: goal_placement, index: 0, q: home}
construction: {ik_tries: 10, max_solutions: 2, pregrasp_distance: 0.09, approach_step: 0.01}
