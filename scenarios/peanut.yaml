# A user mesh: the peanut-shaped foam part in meshes/peanut.stl (mm, 120 x 49 x 49 mm), turned
# 30 deg about z on the table: a rounded body resting on a single lowest node. Synthesis, hand
# pregrasp and arm only by default: its closing runs (body FMU built on the first run, 94 s; closing
# 4 min for 6 s of numerical time) but reaches no static equilibrium yet: at rest (kinetic energy
# 1e-10 of weight x radius) the net force stays at 8.5 % of its 0.07 N weight (tolerance 5 %).
# Remove `stop_after` to try it.
name: peanut
description: non-primitive shape from an STL file, paper foam
object:
  mesh: meshes/peanut.stl
  mesh_scale: 0.001      # the file is in mm
  nodes: 200
  pose: {xyz_mm: [650, 50, 24.4], zyz_deg: [30, 0, 0]}
  density: 50 kg/m^3
material:
  E: 4.928 MPa
  nu: 0.39
  mu: 0.5
stop_after: arm
# The motors' closing paths (simulation.paths: hand, the default) cannot close this grasp: a
# broken-away finger stalls on its outer-joint stop (issue 15): straight paths along the normals.
simulation:
  paths: straight
