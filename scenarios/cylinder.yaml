# The paper's foam cylinder (70 mm diameter, 140 mm long, lying along x; 226 nodes). Runs in about
# 80 s on the 2-core development machine (closing 71 s, reusing the committed fmus/GraspBodyCylinder.fmu):
# thresholds 0.799 / 1.289 / 0.581 N (dynamic path), held in the lift check.
name: cylinder
description: paper cylinder, paper foam (E = 4.928 MPa, nu = 0.39), density 50 kg/m^3 (not in the paper)
object:
  shape: cylinder
  dimensions: {radius: 35 mm, length: 140 mm}
  axis: x
  nodes: 226
  pose: {xyz_mm: [700, 0, 35], zyz_deg: [0, 0, 0]}
  density: 50 kg/m^3
material:
  E: 4.928 MPa
  nu: 0.39
  mu: 0.5
synthesis:
  # keep only triangles the hand reaches (the default min_holding already gives one here; the
  # paper's criterion alone picks contacts at different heights that only the table keeps up)
  constraints: {hand_reach: true}
# The motors' closing paths (the default, simulation.paths: hand) reach no equilibrium on this
# cylinder yet (issue 15, README "Hand paths"): straight paths along the contact normals.
simulation:
  paths: straight
