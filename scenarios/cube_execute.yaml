# The paper's cube (as cube.yaml) with the whole execution study of the emulated robot: the nominal
# execution, the robustness table (the plant's E, mu and mass each +-20 % against the planning model)
# and the search for the smallest scale of the closing's thresholds that survives friction -20 %,
# mass +20 % and both (the scales tried from 0.5 up until one passes). About 6 minutes on 2 cores
# (one execution is about 15 s; 6 for the table, 3 per scale tried).
# Run with: softgrasp run scenarios/cube_execute.yaml
name: cube-execute
description: paper cube, paper foam, density 50 kg/m^3 (not in the paper); execution robustness study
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
execution:
  thresholds_scale: 1.0
  plant: {E: 1.0, mu: 1.0, mass: 1.0}
  controller: {rate: 200 Hz, drive_tau: 50 ms, min_gain_margin: 10, min_phase_margin: 55 deg}
  sensor: {noise: 2 mN, bias: 3 mN, lag: 10 ms, seed: 0}
  carry: {up: 200 mm, across: 300 mm, peak_acceleration: 2 m/s^2}
  success: {settle_band: 0.05, carry_band: 0.25, slip_tol: 2 mm, drop_tol: 2 mm}
  robustness:
    enabled: true
    E: 0.2
    mu: 0.2
    mass: 0.2
    margin_scales: [0.5, 0.75, 1.0, 1.25, 1.5]
