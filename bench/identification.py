"""Benchmark `softgrasp identify`'s fit (issue 13): wall time and model evaluations per 1200-point
test to 60-67 % strain, all three laws compared by AIC, for a synthetic curve of each law (frictionless
platens: the closed-form homogeneous law) and for a bonded specimen (the meshed tet network solved by
Newton in the loop, one law).

The old mass-spring fit (the CompressionTest FMU in the loop, E and beta) is gone, so the in-run
ratio is against one quasi-static ramp of the committed fmus/CompressionTestCube.fmu to 60 % strain
(1 ms steps, 1 s): the cost of a single FMU evaluation of the same curve, the unit the old fit
paid about 33 times per identification. Every curve is SYNTHETIC (generated here, seeded noise).

Writes bench/results/identification.md.  Run: .venv/bin/python bench/identification.py
"""

from __future__ import annotations

import os
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.identification.fit import BondedModel, homogeneous, identify  # noqa: E402
from orchestrator.identification.lab_files import CompressionTest, Specimen  # noqa: E402
from orchestrator.model.material import make_law  # noqa: E402

N = 1200
CASES = [  # label, law, parameters, max strain, lateral column
    ("silicone (yeoh, nu 0.49 given)", "yeoh", dict(E=56e3, nu=0.49, c2=0.02, c3=0.06), 0.67, False),
    ("rubber (neo_hookean, lateral)", "neo_hookean", dict(E=1e6, nu=0.45), 0.6, True),
    ("foam (hyperfoam 8/-2, lateral)", "hyperfoam", dict(E=4.928e6, nu=0.39, alpha=8, alpha2=-2, frac2=0.3), 0.6, True),
]


def synthetic(law, max_strain, lateral, spec, seed=1, n=N):
    rng = np.random.default_rng(seed)
    e = np.linspace(max_strain / n, max_strain, n)
    s, lat = homogeneous(law, e)
    return CompressionTest("synthetic", spec, e, s + 0.005 * s.max() * rng.standard_normal(n),
                           lat + 0.001 * rng.standard_normal(n) if lateral else None)


def fmu_ramp_seconds() -> float:
    from orchestrator.fmu.cosim import CoSimulation, FMUModel
    from orchestrator.model.interface import law_values

    law = make_law("yeoh", E=56e3, nu=0.49, c2=0.02, c3=0.06)
    t0 = time.perf_counter()
    with CoSimulation(FMUModel.load(ROOT / "fmus" / "CompressionTestCube.fmu"), law_values(law),
                      outputs=["stress", "strain"]) as sim:
        for i in range(1000):
            s = (i + 1) / 1000
            sim.step(1e-3, {"dRef": 0.04 * 0.6 * s * s * (3 - 2 * s)})
    return time.perf_counter() - t0


def main() -> None:
    spec = Specimen("cylinder", 0.05, 0.03)
    rows = []
    for label, name, params, e_max, lateral in CASES:
        t = synthetic(make_law(name, **params), e_max, lateral, spec)
        t0 = time.perf_counter()
        res = identify([t], nu=None if lateral else params["nu"])
        wall = time.perf_counter() - t0
        rows.append((label, "frictionless", "all 3", res.fit.label, res.fit.r2,
                     res.fit.estimates["E"] / params["E"] - 1, res.evaluations, wall))
        print(rows[-1], flush=True)
    # bonded: data of the bonded mesh itself, 200 points to 40 % (the model is the mesh; each evaluation
    # is a Newton compression)
    law = make_law("neo_hookean", E=1e6, nu=0.3)
    bspec = Specimen("cylinder", 0.04, 0.03)
    e = np.linspace(0.002, 0.4, 200)
    s, _ = BondedModel([CompressionTest("p", bspec, e, e)]).at(law, bspec, e)
    rng = np.random.default_rng(2)
    t = CompressionTest("bonded", bspec, e, s + 0.003 * s.max() * rng.standard_normal(len(e)))
    for laws in (["neo_hookean"], ["yeoh"]):
        t0 = time.perf_counter()
        res = identify([t], laws=laws, platens="bonded", nu=0.3)
        wall = time.perf_counter() - t0
        rows.append(("rubber, bonded mesh (neo_hookean data)", "bonded", laws[0], res.fit.label, res.fit.r2,
                     res.fit.estimates["E"] / 1e6 - 1, res.evaluations, wall))
        print(rows[-1], flush=True)
    ramp = fmu_ramp_seconds()
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    lines = ["# Identification benchmark (`softgrasp identify`'s fit)", "",
             f"Machine: {os.cpu_count()} cores, {cpu}; {platform.system()} {platform.release()}; {date.today()}.", "",
             f"Synthetic curves (seeded noise: 0.5 % of the peak stress; lateral strain 0.001), {N} points unless said.",
             f"Ratio: the fit's wall time over one quasi-static ramp of fmus/CompressionTestCube.fmu to 60 % "
             f"(1000 steps of 1 ms) in this run: {ramp:.2f} s. Goal of issue 13: under 30 s per file.", "",
             "| data | platens | laws fitted | chosen | R^2 | E error | model evaluations | wall s | x one FMU ramp |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, platens, laws, chosen, r2, err, ev, wall in rows:
        lines.append(f"| {label} | {platens} | {laws} | {chosen} | {r2:.5f} | {err * 100:+.2f} % | {ev} | {wall:.2f} | "
                     f"{wall / ramp:.2f} |")
    lines += ["", "Frictionless model evaluations are closed-form curves of the law (microseconds to milliseconds); "
              "bonded evaluations are static compressions of the gmsh specimen mesh (60 nodes) by Newton. "
              "The bonded rows fit 200 points to 40 %."]
    out = ROOT / "bench" / "results" / "identification.md"
    out.write_text("\n".join(lines) + "\n")
    print(out.read_text())


if __name__ == "__main__":
    main()
