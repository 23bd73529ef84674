# The paper's foam cylinder (70 mm diameter, 140 mm long, lying along x; 226 nodes).
# Slow: on the shared 2-core development machine its closing did not finish within 15 min of wall
# time (8.7 min CPU); the stages up to the arm take 1 s (softgrasp run ... --stop-after arm).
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
  # the plain liftable grasp of the cylinder misses the hand's 2 deg tolerance (finger 3 cannot
  # spread): keep only triangles the hand reaches. Its body FMU is built on the first run (~90 s).
  constraints: {hand_reach: true}
