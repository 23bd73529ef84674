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
# The closing's TorqueSwitch: the paper grasp relies on a breakaway of hand fingers 1 and 3, and with
# the physical clutch (hand.closing_clutch: torque, the default) they close 1:3 from the open hand and
# touch 5 mm from their contacts, two fingers sliding at the friction limit: that grasp holds (lift
# check), but in the execution below the third finger's force falls 29 % as the weight comes on,
# out of the 25 % carry band (README, "Hand paths"). This scenario keeps the pregrasp's breakaway state.
hand: {closing_clutch: pregrasp}
# Emulated execution (orchestrator.execution, README "Execution in simulation"): fingers to the
# contacts by position control, PI force control to the closing's thresholds against the body FMU
# (the plant), lift 200 mm, carry 300 mm, set down; about 15 s more. The robustness table (E, mu
# and mass +-20 %) and the threshold-margin search run in cube_execute.yaml (about 3 min more).
execution:
  thresholds_scale: 1.0
  plant: {E: 1.0, mu: 1.0, mass: 1.0}
  controller: {rate: 200 Hz, drive_tau: 50 ms, min_gain_margin: 10, min_phase_margin: 55 deg}
  sensor: {noise: 2 mN, bias: 3 mN, lag: 10 ms, seed: 0}
  carry: {up: 200 mm, across: 300 mm, peak_acceleration: 2 m/s^2}
  success: {settle_band: 0.05, carry_band: 0.25, slip_tol: 2 mm, drop_tol: 2 mm}
  robustness: {enabled: false}
