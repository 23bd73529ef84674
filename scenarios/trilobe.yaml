# A user mesh with a flat base and top: the three-lobed foam block in meshes/trilobe.stl (mm;
# r = 38 (1 + 0.12 cos 3 theta) mm extruded 50 mm; generated with trimesh), turned 20 deg about z.
# Its body FMU is built on the first run (106 s here) and cached under .cache/fmus/; the closing
# takes about 70 s (thresholds 0.353 / 0.342 / 0.362 N, held in the lift check). Session 1's
# closing never finished: a fingertip beside a concave lobe counted the plane of a neighbouring
# facet as a huge penetration (fixed in the generator, version 2).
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
