"""Generate the SYNTHETIC compression tests of this folder (not lab data).

Two repeats of a crosshead-controlled compression of a foam cylinder (diameter 40 mm, height 30 mm)
to 60 % strain and back, written like a testing machine's export: time in s, crosshead displacement
in mm and load in N, both negative in compression, and the change of the diameter in mm (a
video extensometer; positive: expansion). The stress is the hyperfoam law's homogeneous uniaxial
response -- exactly the CompressionTest FMU's between frictionless platens -- with known parameters,
plus Gaussian noise; the law is elastic, so unloading retraces loading.

    law   = hyperfoam, alpha = 8, alpha2 = -2 (a foam with a plateau, then densification)
    E     = 4.928 MPa, nu = 0.39 (the paper's foam, Zaidi et al. 2020, section 4), frac2 = 0.3
    noise: SD 0.5 % of the largest force on the load, SD 2 um on the displacement, SD 5 um on the
           diameter; readings rounded to 1 um and 0.01 N; 2 mm/min, one reading per second; seeds 1, 2.

Regenerate with:  .venv/bin/python scenarios/compression/make_synthetic.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from orchestrator.identification.fit import homogeneous
from orchestrator.model.material import Hyperfoam

HERE = Path(__file__).resolve().parent
TRUE = Hyperfoam(E=4.928e6, nu=0.39, alpha=8, alpha2=-2, frac2=0.3)
DIAMETER, HEIGHT = 0.040, 0.030       # m
MAX_STRAIN = 0.60
SPEED = 2e-3 / 60                     # m/s (2 mm/min)
FORCE_NOISE, DISP_NOISE, DIAMETER_NOISE = 0.005, 2e-6, 5e-6


def make(seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    d_max = MAX_STRAIN * HEIGHT
    t_load = d_max / SPEED
    t = np.arange(0.0, 2 * t_load + 0.5, 1.0)
    d = np.where(t <= t_load, SPEED * t, np.maximum(2 * d_max - SPEED * t, 0.0))
    stress, lateral = homogeneous(TRUE, d / HEIGHT)
    force = stress * math.pi * DIAMETER ** 2 / 4
    force = force + FORCE_NOISE * force.max() * rng.standard_normal(len(t))
    d_read = d + DISP_NOISE * rng.standard_normal(len(t))
    dd = lateral * DIAMETER + DIAMETER_NOISE * rng.standard_normal(len(t))
    return pd.DataFrame({"Time (s)": t, "Crosshead (mm)": np.round(-d_read * 1e3, 3), "Load (N)": np.round(-force, 2),
                         "Diameter change (mm)": np.round(dd * 1e3, 3)})


def main() -> None:
    for seed in (1, 2):
        path = HERE / f"synthetic_cylinder_{seed}.csv"
        frame = make(seed)
        frame.to_csv(path, index=False)
        print(f"wrote {path.name}: {len(frame)} rows, max load {-frame['Load (N)'].min():.1f} N")


if __name__ == "__main__":
    main()
