"""Benchmark the deformable-object closing against mesh size, on both closing paths: codegen, gcc,
peak memory, and per path (dynamic relaxation in co-simulation; quasi-static Newton on the Model
Exchange residual) the wall and CPU time of the whole closing stage and its right-hand-side (model)
evaluations, as ratios in one run. For spheres of 80 mm from about 100 nodes up, or for the paper's
objects at the paper's resolution (arguments ``sphere cube cylinder``: their Algorithm-1 grasps, as
committed in fmus/).

Each object runs in a fresh subprocess (peak memory = that process's max RSS, rumoca's codegen
included): the body FMU is built (timed), then a copy of it whose binary counts its model
evaluations (every ``compute_derivatives`` of the generated C, whichever interface asks: the RK45
stages inside the CS doStep, the ME derivative and variable reads) is compiled from the FMU's own
``sources/`` with its recorded flags, and both closings run on that copy (the counter adds one integer
increment per 0.2-0.4 ms evaluation). Without counting (``--no-count``) both run on the plain build and
the dynamic path's evaluations are not known (they happen inside the FMU's RK45).

Writes bench/results/closing.md and closing.png (log-log), or closing_paper.md for the paper's
objects. Ratios are dynamic / quasi-static within a row, and against the first row for the build.
Run: .venv/bin/python bench/closing.py [--no-count] [node counts... | sphere cube cylinder]
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CHILD = r"""
import dataclasses, json, os, resource, sys, tempfile, time
from pathlib import Path
sys.path.insert(0, sys.argv[3])
from closing import counting_copy, read_count, rhs_probe
from orchestrator.geometry.meshing import mesh_primitive
from orchestrator.grasp.liftable import liftable_grasp, paper_grasp
from orchestrator.sim.body import body_fmu
from orchestrator.sim.closing import close_grasp
from orchestrator.sim.options import ClosingOptions
from orchestrator.sim.quasistatic import close_quasistatic
arg, count = sys.argv[1], sys.argv[2] == "1"
if arg.isdigit():
    mesh = mesh_primitive("sphere", {"diameter": 0.08}, target_nodes=int(arg))
    contacts = liftable_grasp(mesh)
else:
    mesh, contacts = paper_grasp(arg)
options = ClosingOptions(end_time=3.0 if arg.isdigit() else 6.0)
planning = {"rho": 50.0, "mu": 0.5}
row = {"object": arg if not arg.isdigit() else "sphere", "nodes": len(mesh.nodes), "edges": int(mesh.quality().n_edges)}
with tempfile.TemporaryDirectory() as tmp:
    if arg.isdigit():
        fmu = body_fmu(mesh, contacts, out=Path(tmp) / "body.fmu", cache_dir=None)
    else:   # the paper objects: the committed FMU in fmus/ (no build)
        fmu = body_fmu(mesh, contacts)
        if not fmu.cached:
            raise SystemExit(f"{arg}: the committed body FMU does not match the generator")
    row.update(facets=sum(len(c) for c in fmu.candidates), codegen_s=fmu.codegen_s, gcc_s=fmu.compile_s,
               committed=bool(fmu.cached and not arg.isdigit()))
    plain = fmu
    if count:
        t0 = time.perf_counter()
        fmu = dataclasses.replace(fmu, path=counting_copy(fmu.path, Path(tmp)))
        row["count_gcc_s"] = time.perf_counter() - t0
    counter = Path(tmp) / "rhs_count.txt"
    os.environ["SOFTGRASP_RHS_COUNT_FILE"] = str(counter)
    for method in ("dynamic", "quasistatic"):
        counter.write_text("")
        t0, c0 = time.perf_counter(), time.process_time()
        if method == "dynamic":
            res = close_grasp(fmu, contacts, planning, options)
        else:
            res = close_quasistatic(fmu, contacts, planning, options, mesh=mesh)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        row[method] = {"wall_s": wall, "cpu_s": cpu, "rhs": read_count(counter) if count else None,
                       "rhs_self": res.stats.get("rhs_evaluations"), "rhs_seconds": res.stats.get("rhs_seconds"),
                       "method": res.method, "fallback": res.fallback_reason, "equilibrium": res.equilibrium,
                       "stable": res.stable, "thresholds": res.thresholds.tolist(), "increments": res.increments,
                       "closing_duration_s": res.closing_duration, "pseudo_time_s": res.stats.get("pseudo_time_s")}
    if "closing" in res.states:   # the ME probe at the quasi-static threshold state (fingers in contact)
        row["probe"] = rhs_probe(plain, mesh, contacts, planning, options, res.states["closing"])
row["peak_MiB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(row))
"""

#: the counter patched into a copy of the generated C (bench only; never in a shipped FMU)
_DEFINITION = "static void compute_derivatives(ModelInstance* m) {"
_COUNTER = """static unsigned long long softgrasp_rhs_count = 0;
static void compute_derivatives_counted(ModelInstance* m);
static void compute_derivatives(ModelInstance* m) { softgrasp_rhs_count++; compute_derivatives_counted(m); }
static void compute_derivatives_counted(ModelInstance* m) {"""
_FREE = "FMI3_Export void fmi3FreeInstance(fmi3Instance instance) {"
_REPORT = _FREE + """
    {
        const char* path = getenv("SOFTGRASP_RHS_COUNT_FILE");
        FILE* file = path ? fopen(path, "a") : NULL;
        if (file) { fprintf(file, "%llu\\n", softgrasp_rhs_count); fclose(file); }
        softgrasp_rhs_count = 0;
    }"""


def counting_copy(fmu_path: Path, tmp: Path) -> Path:
    """A copy of the FMU ``fmu_path`` whose binary counts its model evaluations and appends the count
    to the file named by $SOFTGRASP_RHS_COUNT_FILE when an instance is freed; compiled from the FMU's
    sources/ with the flags of its extra/org.softgrasp/build.json. RuntimeError when the generated C
    does not have the expected shape (another rumoca version)."""
    import shutil
    import zipfile

    root = tmp / "counted"
    with zipfile.ZipFile(fmu_path) as zf:
        zf.extractall(root)
    flags = json.loads((root / "extra" / "org.softgrasp" / "build.json").read_text())["flags"]
    (src,) = sorted((root / "sources").glob("*.c"))
    text = src.read_text()
    if text.count(_DEFINITION) != 1 or text.count(_FREE) != 1:
        raise RuntimeError(f"{src.name}: not the generated C this counter patches (rumoca 0.9.20)")
    src.write_text(text.replace(_DEFINITION, _COUNTER).replace(_FREE, _REPORT))
    (so,) = sorted((root / "binaries").rglob("*.so"))
    cmd = ["gcc", "-shared", "-fPIC", *flags.split(), "-std=c99", "-w", "-o", str(so), str(src), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    out = tmp / "counted.fmu"
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(p for p in root.rglob("*") if p.is_file()):
            zf.write(path, path.relative_to(root).as_posix())
    shutil.rmtree(root)
    return out


def rhs_probe(fmu, mesh, contacts, parameters: dict, options, state: dict, n: int = 2000, repeats: int = 5) -> dict:
    """The cost of one right-hand-side evaluation of the body FMU ``fmu`` through Model Exchange:
    one instance (fmpy's FMU3Model, called through its ctypes functions as the quasi-static path
    calls them) at the static ``state`` (``QuasiStaticResult.states``: fingers in contact), n times
    fmi3SetContinuousStates + fmi3GetContinuousStateDerivatives (the set marks the state changed,
    so every get recomputes the whole model). Best and median of ``repeats`` loops, us of wall time
    per evaluation, and the best in thread CPU time (``*_cpu_us``: steadier on a shared machine); also at the FMU's initial state (fingers off the body) and the cost of the same two
    ctypes calls on the tiny SingleContact FMU (the call overhead, an upper bound)."""
    import ctypes
    import statistics
    import numpy as np
    from orchestrator.model.interface import AXES, FINGERS, default, fingertip_start, out
    from orchestrator.paths import FMU_DIR
    from orchestrator.sim.closing import G, FingerPaths, closing_parameters
    from orchestrator.sim.options import QuasiStaticOptions
    from orchestrator.sim.quasistatic import _ModelExchange, _StaticBody

    cpu: dict[str, float] = {}

    def loop(me, key: str) -> list[float]:
        out, thread = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.thread_time()
            for _ in range(n):
                me.fmu.fmi3SetContinuousStates(me.fmu.component, me._px, me.nx)
                me.fmu.fmi3GetContinuousStateDerivatives(me.fmu.component, me._pdx, me.nx)
            out.append(1e6 * (time.perf_counter() - t0) / n)
            thread.append(1e6 * (time.thread_time() - c0) / n)
        cpu[key] = min(thread)
        return out

    R = float(parameters.get("R", default("R")))
    track = FingerPaths(contacts, np.array([0.0, 0.0, fmu.z_shift]), R, options.approach_gap, None)
    params = closing_parameters(parameters, options)
    for f in range(FINGERS):
        for k, ax in enumerate(AXES):
            params[fingertip_start(f, ax)] = float(track.starts[f][k])
    weight = float(parameters.get("rho", default("rho"))) * fmu.mass_per_density * G
    body = _StaticBody(fmu, mesh, params, QuasiStaticOptions(), weight)
    try:
        initial = loop(body.me, "initial")
        body.set_load(state["c"], state["z_table"])
        body.me.x[body.iu] = state["u"]
        body.me.x[body.iw] = state["w"]
        contact = loop(body.me, "contact")
        n_contact = int(np.count_nonzero(body.me.get(tuple(out("nContact", f) for f in range(FINGERS)))))
        nx = body.me.nx
    finally:
        body.close()
    tiny = _ModelExchange(FMU_DIR / "SingleContact.fmu", {})
    try:
        overhead = loop(tiny, "overhead")
    finally:
        tiny.close()
    return {"n": n, "repeats": repeats, "states": nx, "fingers_in_contact": n_contact,
            "contact_best_us": min(contact), "contact_median_us": statistics.median(contact),
            "initial_best_us": min(initial), "initial_median_us": statistics.median(initial),
            "overhead_best_us": min(overhead), "contact_best_cpu_us": cpu["contact"], "initial_best_cpu_us": cpu["initial"],
            "overhead_best_cpu_us": cpu["overhead"]}


def read_count(path: Path) -> int:
    """The model evaluations of every instance freed since the file was emptied."""
    return sum(int(line) for line in path.read_text().split())


def _ratio(a, b) -> str:
    return f"{a / b:.0f}" if a and b else "-"


def _x(a, b) -> str:
    return f"{a / b:.1f}" if b else "-"


def _fmt_rhs(v) -> str:
    return "-" if v is None else f"{v:,}"


def main(argv: list[str]) -> None:
    count = "--no-count" not in argv
    rows_file = None
    if "--rows" in argv:   # re-render the tables from the rows a run printed (one JSON or dict per line)
        import ast
        i = argv.index("--rows")
        rows_file = Path(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    sizes = [a for a in argv if a != "--no-count"] or ["100", "187", "300", "450"]
    paper = not all(a.isdigit() for a in sizes)
    rows = []
    if rows_file is not None:
        rows = [ast.literal_eval(line) for line in rows_file.read_text().splitlines() if line.startswith("{")]
        rows = [r for r in rows if r["object"] in sizes or not paper]
    for n in sizes if rows_file is None else []:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", CHILD, str(n), "1" if count else "0", str(ROOT / "bench")],
                              capture_output=True, text=True, cwd=ROOT, timeout=3600)
        if proc.returncode != 0:
            print(f"{n}: failed\n{proc.stderr[-1500:]}", flush=True)
            continue
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(row, flush=True)
    if not rows:
        return
    base = rows[0]
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
    load = os.getloadavg()[0]
    what = ("the paper's objects at the paper's resolution with their committed grasps" if paper
            else "Sphere of 80 mm, Algorithm-1 grasp on liftable points")
    lines = ["# Closing benchmark (`bench/closing.py`)", "",
             f"Machine: {os.cpu_count()} cores, {cpu}, shared (load average {load:.1f} at the end); "
             f"{time.strftime('%Y-%m-%d')}. {what}, paper foam (rho 50 kg/m^3, mu 0.5), gcc -O1, default "
             "ClosingOptions. The closing stage is the same on both paths: settle, approach, the paper's iterative "
             "closing to the first equilibrium that holds 2x the weight, lift check.", "",
             "- **dynamic**: `close_grasp`, dynamic relaxation in co-simulation (the FMU's RK45) with the inertia "
             "scaled x1000; `pseudo s` is its numerical time, not physical.",
             "- **quasi-static**: `close_quasistatic`, Newton on the Model Exchange residual; no time.",
             "- `RHS`: model evaluations (the generated C's `compute_derivatives`), counted in a copy of the FMU "
             + ("built from its sources with a counter (both paths run on that copy)." if count else
                "(not counted in this run: `--no-count`; the quasi-static path's own count)."),
             "- `x`: dynamic / quasi-static in the same row; `us/RHS`: wall time per evaluation (dynamic: the whole "
             "closing over its evaluations; quasi-static: its time inside the FMU calls over its evaluations).",
             "- `dynamic CPU us/RHS`: the dynamic closing's process CPU time over its evaluations (an upper bound "
             "of one evaluation's CPU cost: it includes the co-simulation steps' Python).",
             "- `ME probe us/RHS`: one right-hand side of the body FMU through Model Exchange (fmi3SetContinuousStates + "
             "fmi3GetContinuousStateDerivatives via ctypes, `rhs_probe`) at the quasi-static threshold state (fingers in "
             "contact), best of 5 x 2000 calls: wall time and thread CPU time per evaluation. Issue-18 goal: <= 30 us for "
             "the paper cube.",
             "- `closing ms`: the physical closing duration of both paths, the largest fingertip advance at the "
             "BH8's fingertip speed (0.26 m/s).", "",
             "| object | nodes | springs | contact facets | codegen s (x) | gcc s (x) | peak MiB (x) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        build = ("committed FMU (no build) | - " if r.get("committed") else
                 f"{r['codegen_s']:.1f} ({_x(r['codegen_s'], base['codegen_s'])}) | {r['gcc_s']:.1f} "
                 f"({_x(r['gcc_s'], base['gcc_s'])}) ")
        lines.append(f"| {r['object']} | {r['nodes']} | {r['edges']} | {r['facets']} | {build}| "
                     f"{r['peak_MiB']:.0f} ({r['peak_MiB'] / base['peak_MiB']:.1f}) |")
    lines += ["", "| object | dynamic wall s | quasi-static wall s | wall x | dynamic CPU s | quasi-static CPU s | CPU x | "
              "dynamic RHS | quasi-static RHS | RHS x | us/RHS dyn / qs | dynamic CPU us/RHS | ME probe us/RHS wall / CPU | pseudo s | increments dyn / qs | closing ms | "
              "thresholds dynamic (N) | thresholds quasi-static (N) | largest difference | stable dyn / qs |",
              "|" + "---|" * 20]
    for r in rows:
        d, q = r["dynamic"], r["quasistatic"]
        diff = max(abs(a / b - 1) for a, b in zip(q["thresholds"], d["thresholds"]) if b) * 100
        us_d = f"{1e6 * d['wall_s'] / d['rhs']:.0f}" if d["rhs"] else "-"
        us_q = f"{1e6 * q['rhs_seconds'] / q['rhs_self']:.0f}" if q.get("rhs_self") else "-"
        qpath = "quasi-static" if q["method"] == "quasistatic" else f"fallback ({q['fallback']})"
        pr = r.get("probe")
        probe = (f"{pr['contact_best_us']:.0f} / " + (f"{pr['contact_best_cpu_us']:.0f}" if "contact_best_cpu_us" in pr else "-")
                 if pr else "-")
        lines.append(
            f"| {r['object']} | {d['wall_s']:.1f} | {q['wall_s']:.2f} | {_ratio(d['wall_s'], q['wall_s'])} | "
            f"{d['cpu_s']:.1f} | {q['cpu_s']:.2f} | {_ratio(d['cpu_s'], q['cpu_s'])} | {_fmt_rhs(d['rhs'])} | "
            f"{_fmt_rhs(q['rhs'] if q['rhs'] is not None else q['rhs_self'])} | "
            f"{_ratio(d['rhs'], q['rhs'] or q['rhs_self'])} | {us_d} / {us_q} | "
            + (f"{1e6 * d['cpu_s'] / d['rhs']:.0f}" if d["rhs"] else "-") + f" | {probe} | {d['pseudo_time_s']:.2f} | "
            f"{d['increments']} / {q['increments']} | "
            + " / ".join("-" if x["closing_duration_s"] is None else f"{x['closing_duration_s'] * 1e3:.1f}" for x in (d, q))
            + f" | {' / '.join(f'{x:.4f}' for x in d['thresholds'])} | {' / '.join(f'{x:.4f}' for x in q['thresholds'])} "
            f"({qpath}) | {diff:.2f} % | {d['stable']} / {q['stable']} |")
    if count:
        lines += ["", "Quasi-static RHS counted in the FMU against its own count: "
                  + ", ".join(f"{r['object']} {r['quasistatic']['rhs']:,} / {r['quasistatic']['rhs_self']:,}" for r in rows)
                  + "; gcc of the counting copies: " + ", ".join(f"{r['count_gcc_s']:.0f} s" for r in rows) + "."]
    out = ROOT / "bench" / "results"
    out.mkdir(exist_ok=True)
    (out / ("closing_paper.md" if paper else "closing.md")).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if paper:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    n = [r["nodes"] for r in rows]
    for values, label in (([r["codegen_s"] for r in rows], "codegen"), ([r["gcc_s"] for r in rows], "gcc -O1"),
                          ([r["dynamic"]["wall_s"] for r in rows], "closing, dynamic (wall)"),
                          ([r["quasistatic"]["wall_s"] for r in rows], "closing, quasi-static (wall)")):
        ax.loglog(n, values, "o-", label=label)
    ax.set_xlabel("nodes"); ax.set_ylabel("seconds"); ax.grid(True, which="both", alpha=0.3); ax.legend()
    fig.tight_layout(); fig.savefig(out / "closing.png", dpi=120)


if __name__ == "__main__":
    main(sys.argv[1:])
