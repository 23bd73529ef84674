# A user mesh with a flat base and top: the three-lobed foam block in meshes/trilobe.stl (mm;
# r = 38 (1 + 0.12 cos 3 theta) mm extruded 50 mm; generated with trimesh), turned 20 deg about z.
# Its body FMU is built on the first run (156 s here) and cached under .cache/fmus/. Slow: on the
# shared 2-core development machine its closing had not finished after 25 min of wall time
# (18.6 min CPU; stopped). The stages up to the arm take 2 s (--stop-after arm).
name: trilobe
description: non-primitive user mesh (STL in mm), paper foam, density 50 kg/m^3 (not in the paper)
object:
  mesh: meshes/trilobe.stl
  mesh_scale: 0.001      # the file is in mm
  nodes: 200
  pose: {xyz_mm: [700, 0, 25], zyz_deg: [20, 0, 0]}
  density: 50 kg/m^3
material:
  E: 4.928 MPa
  nu: 0.39
  mu: 0.5
