# A user mesh: the peanut-shaped foam part in meshes/peanut.stl (mm, 120 x 49 x 49 mm), turned
# 30 deg about z on the table. Synthesis, hand pregrasp and arm only: the closing needs a flat base
# and top (orchestrator.massspring.calibrate_alpha compresses the mesh between its lowest and
# highest nodes; on a rounded body it is singular and the run stops with a clear error). See
# trilobe.yaml for a user mesh that runs through the closing.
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
