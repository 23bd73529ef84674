# The paper's lying foam cylinder with Algorithm 1's grasp ranked by its simulated closing (issue 16,
# README "Ranking by the closing"): without the holding constraint (min_holding: 0) the geometric
# choice is unstable in the lift check; the 8 best reachable candidates are closed on one shared body
# FMU (fmus/GraspBodyCylinderRanked.fmu, committed: its build takes 15-30 min and 9 GB) on 2 workers,
# and the stable one with the smallest total threshold force is picked. candidates.csv/.md/.png list
# every candidate with its closing. Straight paths: the fingers press at the planned contacts themselves
# (on the default hand paths two fingers of the geometric choice's breakaway pregrasp close 1:3 and
# touch 5-7 mm away, where that grasp holds: README "Hand paths").
name: cylinder_ranked
description: paper cylinder, paper foam, ranked by the closing (K = 8, no holding constraint)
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
  constraints: {hand_reach: true, min_holding: 0}
  rank_by: closing
  candidates: 8
simulation:
  paths: straight
