# A user mesh: the peanut-shaped foam part in meshes/peanut.stl (mm, 120 x 49 x 49 mm), turned
# 30 deg about z on the table. As meshed it rests on a single lowest node, 22.8 mm from below its
# centre of mass: the run first turns it onto its resting pose (object.settle, the default: it tips
# 0.29 deg onto its second lobe, as a real one settles before the robot sees it), then plans and
# closes on that. Its body FMU is committed (fmus/GraspBodyPeanut.fmu; a build takes 4-10 min where the
# generated text differs); the quasi-static closing takes about 1 s (thresholds 0.280 / 0.355 / 0.132 N, held in the lift check).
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
# Straight closing paths along the normals: the motors' paths (simulation.paths: hand, the default)
# reach only 2 mm past the pregrasp (a broken-away finger on its outer-joint stop, issue 15); on them
# the quasi-static path finds no equilibrium and the dynamic fallback holds the peanut after 14
# increments (0.488 / 0.596 / 0.104 N, about 7 min).
simulation:
  paths: straight
