# The paper's foam cylinder (70 mm diameter, 140 mm long, lying along x; 226 nodes). Closes along the
# hand's motor paths (the default simulation.paths: hand, hand.closing_clutch: torque) on the
# quasi-static path in about 20 s end to end on the 2-core development machine (reusing
# fmus/GraspBodyCylinder.fmu where its source matches): thresholds 0.322 / 0.501 / 0.196 N, held in the
# lift check. Two of its fingers' pregrasps rely on a TorqueSwitch breakaway, so they close 1:3 and
# touch 6.7-7.3 mm from the planned contacts (README "Hand paths"); on straight paths
# (simulation.paths: straight) the thresholds are 0.803 / 1.295 / 0.586 N.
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
