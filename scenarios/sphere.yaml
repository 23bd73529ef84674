# The paper's foam sphere (80 mm diameter, 182 nodes); body FMU fmus/GraspBodySphere.fmu.
name: sphere
description: paper sphere, paper foam (E = 4.928 MPa, nu = 0.39), density 50 kg/m^3 (not in the paper)
object:
  shape: sphere
  dimensions: {diameter: 80 mm}
  nodes: 182
  pose: {xyz_mm: [700, 0, 40], zyz_deg: [0, 0, 0]}
  density: 50 kg/m^3
material:
  E: 4.928 MPa
  nu: 0.39
  mu: 0.5
