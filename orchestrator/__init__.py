"""softgrasp: grasp planning for 3D deformable objects (Zaidi et al., Appl. Sci. 2020, 10, 8736).

Units: SI inside every module (m, N, Pa, kg, s, rad); millimetres and degrees only at the user's
boundary (scenario files, CLI, summaries), converted where they are read or written.
"""

__version__ = "0.1.0"
