# A sweep on the paper cube: 2 Young's moduli x 2 friction coefficients = 4 runs named
# cube-sweep--E=3_MPa--mu=0.4 ... Material values are FMU parameters: all four reuse the committed
# fmus/GraspBodyCube.fmu. Run with: softgrasp batch scenarios/cube_sweep.yaml --jobs 2
name: cube-sweep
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
sweep:
  material.E: [3 MPa, 4.928 MPa]
  material.mu: [0.4, 0.6]
