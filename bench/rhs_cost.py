"""The cost of one right-hand side of a grasp-body FMU without Python (issue 18, item 1), for the paper
cube: a C loop (bench/rhs_cost.c, dlopen of the FMU's binary) times n fmi3SetContinuousStates +
fmi3GetContinuousStateDerivatives at the quasi-static threshold state (fingers in contact; thread CPU
time, best of 5), and, when valgrind is installed, callgrind counts the instructions of one evaluation
by function (deterministic: independent of the other jobs on a shared machine).

Run: ``.venv/bin/python bench/rhs_cost.py [FMU ...]`` (default fmus/GraspBodyCube.fmu; any build of the
paper cube's body, e.g. at other gcc flags). Writes bench/results/rhs_cost.md.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.grasp.liftable import paper_grasp  # noqa: E402
from orchestrator.model.interface import AXES, FINGERS, TABLE_HEIGHT, fingertip_command, fingertip_start  # noqa: E402
from orchestrator.paths import FMU_DIR  # noqa: E402
from orchestrator.sim.body import body_fmu  # noqa: E402
from orchestrator.sim.closing import G, FingerPaths, closing_parameters  # noqa: E402
from orchestrator.sim.options import ClosingOptions, QuasiStaticOptions  # noqa: E402
from orchestrator.sim.quasistatic import _StaticBody, close_quasistatic  # noqa: E402

PLANNING = {"rho": 50.0, "mu": 0.5}


def dump_state(fmu, mesh, contacts, state: dict, out: Path) -> None:
    """Parameters, inputs and the state vector (in the FMU's order) of ``state`` for rhs_cost.c."""
    o = ClosingOptions()
    track = FingerPaths(contacts, np.array([0.0, 0.0, fmu.z_shift]), 0.01, o.approach_gap, None)
    params = closing_parameters(PLANNING, o)
    for f in range(FINGERS):
        for k, ax in enumerate(AXES):
            params[fingertip_start(f, ax)] = float(track.starts[f][k])
    body = _StaticBody(fmu, mesh, params, QuasiStaticOptions(), PLANNING["rho"] * fmu.mass_per_density * G)
    try:
        body.set_load(state["c"], state["z_table"])
        body.me.x[body.iu] = state["u"]
        body.me.x[body.iw] = state["w"]
        me = body.me
        inputs = {fingertip_command(f, ax): float(state["c"][f, k]) for f in range(FINGERS) for k, ax in enumerate(AXES)}
        inputs[TABLE_HEIGHT] = float(state["z_table"])
        out.write_text(f"{len(params)}\n" + "".join(f"{me.vr[n]} {float(v)!r}\n" for n, v in params.items())
                       + f"{len(inputs)}\n" + "".join(f"{me.vr[n]} {v!r}\n" for n, v in inputs.items())
                       + f"{me.nx}\n" + "".join(f"{float(v)!r}\n" for v in me.x))
    finally:
        body.close()


def measure(path: Path, mesh, contacts, tmp: Path) -> dict:
    ref = body_fmu(mesh, contacts)
    fmu = dataclasses.replace(ref, path=path)
    res = close_quasistatic(fmu, contacts, PLANNING, ClosingOptions(), mesh=mesh)
    root = tmp / path.stem
    with zipfile.ZipFile(path) as zf:
        zf.extractall(root)
        flags = json.loads(zf.read("extra/org.softgrasp/build.json"))["flags"]
    md = (root / "modelDescription.xml").read_text()
    token = re.search(r'instantiationToken="([^"]+)"', md).group(1)
    (so,) = sorted((root / "binaries").rglob("*.so"))
    state = tmp / f"{path.stem}.state"
    dump_state(fmu, mesh, contacts, res.states["closing"], state)
    exe = tmp / "rhs_cost"
    if not exe.exists():
        subprocess.run(["gcc", "-O2", "-std=c99", "-I", str(root / "sources"), "-o", str(exe), str(ROOT / "bench" / "rhs_cost.c"),
                        "-ldl"], check=True)
    best = []
    for _ in range(3):
        out = subprocess.run([str(exe), str(so), token, str(state), "2000"], capture_output=True, text=True, check=True).stdout
        best.append(float(re.search(r"best ([0-9.]+) us", out).group(1)))
    row = {"fmu": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else path.name, "flags": flags,
           "cpu_best_us": min(best), "cpu_runs_us": best, "thresholds": res.thresholds.tolist()}
    if shutil.which("valgrind"):
        counts = {}
        for n in (10, 30):   # the difference of two runs: one evaluation, without the set-up
            cg = tmp / f"cg.{path.stem}.{n}"
            subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={cg}", str(exe), str(so), token,
                            str(state), str(n)], capture_output=True, check=True)
            ann = subprocess.run(["callgrind_annotate", str(cg)], capture_output=True, text=True, check=True).stdout
            per = {}
            for line in ann.splitlines():
                m = re.match(r"\s*([\d,]+) \([ \d.]+%\)\s+(\S+):(\S+)", line)
                if m:
                    per[m.group(3)] = per.get(m.group(3), 0) + int(m.group(1).replace(",", ""))
            total = re.search(r"([\d,]+) \(100.0%\)\s+PROGRAM TOTALS", ann)
            per["TOTAL"] = int(total.group(1).replace(",", ""))
            counts[n] = per
        evals = 5 * (30 - 10)
        diff = {k: (counts[30].get(k, 0) - counts[10].get(k, 0)) / evals for k in counts[30]}
        row["instructions"] = {k: v for k, v in sorted(diff.items(), key=lambda kv: -kv[1]) if v > 500}
    return row


def main(argv: list[str]) -> None:
    paths = [Path(a).resolve() for a in argv] or [FMU_DIR / "GraspBodyCube.fmu"]
    mesh, contacts = paper_grasp("cube")
    rows = []
    with tempfile.TemporaryDirectory(prefix="softgrasp-bench-rhs-") as tmp:
        for p in paths:
            row = measure(p, mesh, contacts, Path(tmp))
            rows.append(row)
            print(json.dumps(row), flush=True)
    lines = ["# One right-hand side of the paper cube's body, without Python (`bench/rhs_cost.py`)", "",
             f"{time.strftime('%Y-%m-%d %H:%M')}, 2-core shared machine. The quasi-static threshold state (fingers in "
             "contact); `bench/rhs_cost.c` calls fmi3SetContinuousStates + fmi3GetContinuousStateDerivatives 2000 x 5 "
             "times (the set marks the state changed, so every call recomputes the model): best thread CPU time per "
             "evaluation over 3 runs. Instructions: callgrind, one evaluation (the difference of a 150- and a 50-"
             "evaluation run), by function; deterministic. Goal of issue 18: <= 30 us.", "",
             "| FMU | flags | CPU us per RHS (best; runs) | instructions per RHS | of which compute_algebraics | libm (log, fmax, pow, sqrt) | compute_derivatives |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        ins = r.get("instructions", {})
        libm = sum(v for k, v in ins.items() if any(f in k for f in ("log", "fmax", "pow", "sqrt")))
        alg = sum(v for k, v in ins.items() if k.startswith("compute_algebraics"))   # .constprop.0 at -O2
        lines.append(f"| {r['fmu']} | `{r['flags']}` | {r['cpu_best_us']:.1f} ({', '.join(f'{x:.0f}' for x in r['cpu_runs_us'])}) | "
                     + (f"{ins.get('TOTAL', 0):,.0f} | {alg:,.0f} | {libm:,.0f} | "
                        f"{ins.get('compute_derivatives', 0):,.0f} |" if ins else "- | - | - | - |"))
    out = ROOT / "bench" / "results" / "rhs_cost.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1:])
