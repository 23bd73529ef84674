# The paper's foam cube (80 mm edge, 162 nodes) grasped by the Barrett hand on the Viper arm.
# Default synthesis options, so the contacts are the paper's Algorithm-1 grasp and the grasp-body
# FMU is the committed fmus/GraspBodyCube.fmu (no build): about a minute end to end.
name: cube
description: paper cube, paper foam (E = 4.928 MPa, nu = 0.39), density 50 kg/m^3 (not in the paper)
object:
  shape: cube
  dimensions: {edge: 80 mm}
  nodes: 162
  pose: {xyz_mm: [700, 0, 40], zyz_deg: [0, 0, 0]}
  density: 50 kg/m^3
material:
  E: 4.928 MPa
  nu: 0.39
  mu: 0.5
