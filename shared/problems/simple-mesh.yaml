# The `simple` task with a mesh object (issue 24): slide a 12.5 cm rounded bottle upright
# 0.46 m across the table without re-grasping. It tests the mesh object end to end: the
# `mesh: {file, scale}` object form (meshes/bottle.stl, written by meshes/make_bottle.py,
# read with trimesh relative to this file; the problem carries its vertices and faces, never
# the path); antipodal grasps sampled on the mesh's convex hull (contact pairs within the
# friction cone on the 5.2 cm body at two heights, inside the Panda's 8 cm opening, from
# approach yaws 60°-300°, two pitches), the open hand clear of the bottle at each grasp;
# placements on the flat base the file's mesh rests on, inset by the hull's footprint; and
# the hull as the one collision shape of construction, the worker, verification, SAPIEN and
# the viewer.
name: simple-mesh
description: Slide a mesh bottle upright 0.46 m across a table, no obstacles, no re-grasp.
robot: panda
scene:
  obstacles:
    - {name: table, box: [1.2, 1.6, 0.05], xyz: [0.4, 0.0, -0.025]}
  supports:
    - {name: table_top, top_of: table}
  object: {name: bottle, mesh: {file: meshes/bottle.stl, scale: 1.0}}
foliations:
  - name: start_placement
    kind: placement
    support: table_top
    poses: [{xy: [0.5, -0.23], yaw: 0.0}]
  - name: slide
    kind: grasp
    grasps: {count: 60, heights: [0.045, 0.065], pitches_deg: [0.0, 30.0], yaw_range_deg: [60.0, 300.0]}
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
