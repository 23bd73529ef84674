# Column map of the synthetic tests in this folder (softgrasp identify --columns columns.yaml).
# Units are any pint unit; compression recorded negative is detected and flipped.
specimen: {shape: cylinder, diameter_mm: 40, height_mm: 30}
columns:
  time: {column: "Time (s)", unit: s}
  displacement: {column: "Crosshead (mm)", unit: mm}
  force: {column: "Load (N)", unit: N}
  # lateral: {column: "Diameter change (mm)", unit: mm}   # optional (then nu is fitted); recognised by name here
# files:                                                  # optional per-specimen geometry
#   synthetic_cylinder_2.csv: {height_mm: 29.8}
