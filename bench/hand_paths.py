"""Hand-path against straight-path closing thresholds on the bundled scenarios (issue 15, item 2).

    python bench/hand_paths.py [sphere cube cylinder trilobe] [--dynamic]

Runs each scenario's pipeline (no execution) twice, ``simulation.paths: hand`` (the motors through the
TorqueSwitch model, the default) and ``straight`` (lines along the inward normals), on the quasi-static
path (and the dynamic one with ``--dynamic``), and writes bench/results/hand_paths.md: per-finger
thresholds (synthesis contact order), their relative difference, the motor counts and the inner-joint
strain-gauge torque at the hand path's thresholds, and the tangential load of the fingers.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.run.pipeline import run_scenario  # noqa: E402
from orchestrator.run.scenario import load_scenario  # noqa: E402


def run(name: str, paths: str, method: str):
    scn = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    scn = scn.model_copy(update={"simulation": scn.simulation.model_copy(update={"paths": paths, "method": method}),
                                 "execution": None})
    t = time.perf_counter()
    rep = run_scenario(scn, write=False)
    return rep.summary, time.perf_counter() - t


def main(argv):
    names = [a for a in argv if not a.startswith("--")] or ["sphere", "cube", "cylinder", "trilobe"]
    methods = ["quasistatic"] + (["dynamic"] if "--dynamic" in argv else [])
    lines = ["# Hand paths against straight paths (closing thresholds)", "",
             "Thresholds per synthesis contact (FMU finger order), N; diff = hand / straight - 1. Counts and "
             "tau_inner (the strain-gauge torque J^T f about the inner joint) at the hand path's thresholds, "
             "ft/fn the tangential load of each finger on the hand path. Written by bench/hand_paths.py.", "",
             "| object | method | straight N | hand N | diff | hand increments | counts q_M | tau_inner N m | ft/fn (hand) | equilibrium (hand / straight) | wall s (hand / straight) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        for method in methods:
            sh, th = run(name, "hand", method)
            ss, ts_ = run(name, "straight", method)
            ch, cs = sh["closing"], ss["closing"]
            h, s = np.array(ch["thresholds_N"]), np.array(cs["thresholds_N"])
            rows = sorted(ch.get("thresholds_hand", []), key=lambda r: r["fmu_finger"])
            counts = " / ".join(f"{r['counts']:.0f}" for r in rows)
            tau = " / ".join(f"{r['tau_inner_Nm']:.3f}" for r in rows)
            ftfn = " / ".join(f"{t / max(n, 1e-12):.2f}" for t, n in zip(ch["tangential_N"], ch["thresholds_N"]))
            fmt = lambda v: " / ".join(f"{x:.3f}" for x in v)  # noqa: E731
            diff = " / ".join(f"{x:+.1%}" for x in h / s - 1)
            lines.append(f"| {name} | {ch['method']} | {fmt(s)} | {fmt(h)} | {diff} | {ch['increments']} | {counts} | "
                         f"{tau} | {ftfn} | {ch['equilibrium']} / {cs['equilibrium']} | {th:.0f} / {ts_:.0f} |")
            print(lines[-1], flush=True)
    out = ROOT / "bench" / "results" / "hand_paths.md"
    out.write_text("\n".join(lines) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main(sys.argv[1:])
