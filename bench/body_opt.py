"""Optimised binaries (issue 18, item 3): the paper cube's grasp body built at several gcc flag sets,
and per build the build time and the closing stage on both paths, as ratios in one run.

Per flag set (default: the project's ``-O1 -finline-small-functions``, ``-O2``, ``-O1``), in a fresh
subprocess at ``nice -n 10``, one after the other:

- the body FMU of ``paper_grasp("cube")`` built into a temporary folder (``body_fmu(..., out=<tmp>,
  cache_dir=<tmp>, opt=flags)``: rumoca's codegen and gcc, nothing cached, ``fmus/`` untouched):
  codegen and gcc wall time, gcc's CPU time (``getrusage(RUSAGE_CHILDREN)``, robust to the other jobs
  on a shared machine), the size of the binary;
- the closing stage (touch, iterative closing to the thresholds, lift check) on the quasi-static
  path (``close_quasistatic``) and on the dynamic path (``close_grasp``, inertia scaled x1000), wall
  and process CPU time, thresholds;
- the cost of one right-hand side through Model Exchange (``bench/closing.py: rhs_probe``: us per
  evaluation at the quasi-static threshold state, best of 5 x 2000 calls).

Ratios are against the first flag set. Thresholds of every build are compared with the first one's
(the flag sets should give the same results to rounding). Writes bench/results/body_opt.md.

Run: ``.venv/bin/python bench/body_opt.py ["-O1 -finline-small-functions" "-O2" "-O1" ...]``
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, resource, sys, tempfile, time, zipfile
from pathlib import Path
sys.path.insert(0, sys.argv[2]); sys.path.insert(0, sys.argv[3])
from closing import rhs_probe
from orchestrator.grasp.liftable import paper_grasp
from orchestrator.sim.body import body_fmu
from orchestrator.sim.closing import close_grasp
from orchestrator.sim.options import ClosingOptions
from orchestrator.sim.quasistatic import close_quasistatic
opt = sys.argv[1]
mesh, contacts = paper_grasp("cube")
options, planning = ClosingOptions(), {"rho": 50.0, "mu": 0.5}
row = {"opt": opt}
with tempfile.TemporaryDirectory(prefix="softgrasp-bench-opt-") as tmp:
    fmu = body_fmu(mesh, contacts, out=Path(tmp) / "body.fmu", cache_dir=Path(tmp) / "cache", opt=opt)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    with zipfile.ZipFile(fmu.path) as zf:
        so = sum(i.file_size for i in zf.infolist() if i.filename.endswith(".so"))
    row.update(codegen_s=fmu.codegen_s, gcc_s=fmu.compile_s, gcc_cpu_s=kids.ru_utime + kids.ru_stime, so_MB=so / 1e6,
               cached=fmu.cached)
    for method in ("quasistatic", "dynamic"):
        t0, c0 = time.perf_counter(), time.process_time()
        if method == "dynamic":
            res = close_grasp(fmu, contacts, planning, options)
        else:
            res = close_quasistatic(fmu, contacts, planning, options, mesh=mesh)
            state = res.states.get("closing")
        row[method] = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "method": res.method,
                       "fallback": res.fallback_reason, "stable": res.stable, "increments": res.increments,
                       "thresholds": res.thresholds.tolist()}
    row["probe"] = rhs_probe(fmu, mesh, contacts, planning, options, state) if state is not None else None
print(json.dumps(row))
"""

FLAGS = ["-O1 -finline-small-functions", "-O2", "-O1"]


def main(argv: list[str]) -> None:
    flags = argv or FLAGS
    rows = []
    for opt in flags:
        proc = subprocess.run(["nice", "-n", "10", sys.executable, "-c", CHILD, opt, str(ROOT), str(ROOT / "bench")],
                              capture_output=True, text=True, cwd=ROOT, timeout=3600)
        if proc.returncode != 0:
            print(f"{opt}: failed\n{proc.stderr[-2000:]}", flush=True)
            continue
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(json.dumps(row), flush=True)
    if rows:
        write(rows)


def write(rows: list[dict]) -> None:
    base = rows[0]
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    load = os.getloadavg()
    gcc = subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True).stdout.strip()

    def x(v, b):
        return f"{v / b:.2f}" if b else "-"

    lines = ["# Optimisation level of the grasp body (`bench/body_opt.py`)", "",
             f"Machine: {os.cpu_count()} cores, {cpu}, shared with other jobs (load average {load[0]:.1f} / {load[1]:.1f} / "
             f"{load[2]:.1f} at the end); gcc {gcc}; {time.strftime('%Y-%m-%d %H:%M')}. The paper cube's grasp body "
             "(164 nodes, neo-Hookean) built into a temporary folder at each flag set (codegen + gcc, no cache; "
             "`fmus/` untouched), then the whole closing stage on both paths, paper foam, default `ClosingOptions`. "
             "One run, the flag sets one after the other, each in a fresh process at `nice -n 10`; `(x)`: ratio "
             "to the first row. Wall times carry the noise of the other jobs; CPU times are the steadier figure.", "",
             "| flags | codegen s | gcc s (x) | gcc CPU s (x) | .so MB | us/RHS best (x) | quasi-static wall s (x) | "
             "quasi-static CPU s (x) | dynamic wall s (x) | dynamic CPU s (x) | build + quasi-static s | "
             "build + dynamic s |",
             "|" + "---|" * 12]
    for r in rows:
        q, d, p = r["quasistatic"], r["dynamic"], r["probe"]
        pb = base["probe"]
        us = f"{p['contact_best_us']:.0f} ({x(p['contact_best_us'], pb['contact_best_us'])})" if p and pb else "-"
        build = r["codegen_s"] + r["gcc_s"]
        lines.append(
            f"| `{r['opt']}` | {r['codegen_s']:.1f} | {r['gcc_s']:.0f} ({x(r['gcc_s'], base['gcc_s'])}) | "
            f"{r['gcc_cpu_s']:.0f} ({x(r['gcc_cpu_s'], base['gcc_cpu_s'])}) | {r['so_MB']:.2f} | {us} | "
            f"{q['wall_s']:.2f} ({x(q['wall_s'], base['quasistatic']['wall_s'])}) | "
            f"{q['cpu_s']:.2f} ({x(q['cpu_s'], base['quasistatic']['cpu_s'])}) | "
            f"{d['wall_s']:.1f} ({x(d['wall_s'], base['dynamic']['wall_s'])}) | "
            f"{d['cpu_s']:.1f} ({x(d['cpu_s'], base['dynamic']['cpu_s'])}) | {build + q['wall_s']:.0f} | "
            f"{build + d['wall_s']:.0f} |")
    lines += ["", "| flags | quasi-static path | thresholds quasi-static N | thresholds dynamic N | largest difference to "
              "the first row (qs / dyn) | stable qs / dyn | increments qs / dyn |", "|" + "---|" * 7]
    for r in rows:
        q, d = r["quasistatic"], r["dynamic"]
        dq = max(abs(a - b) for a, b in zip(q["thresholds"], base["quasistatic"]["thresholds"]))
        dd = max(abs(a - b) for a, b in zip(d["thresholds"], base["dynamic"]["thresholds"]))
        path = q["method"] + (f" (fallback: {q['fallback']})" if q["fallback"] else "")
        lines.append(f"| `{r['opt']}` | {path} | {' / '.join(f'{v:.6f}' for v in q['thresholds'])} | "
                     f"{' / '.join(f'{v:.6f}' for v in d['thresholds'])} | {dq:.1e} / {dd:.1e} N | "
                     f"{q['stable']} / {d['stable']} | {q['increments']} / {d['increments']} |")
    lines += ["", "`us/RHS`: one Model Exchange right-hand side (fmi3SetContinuousStates + "
              "fmi3GetContinuousStateDerivatives through ctypes) at the quasi-static threshold state, best of 5 x 2000 "
              "calls. `build + path`: what an on-demand body costs before its thresholds are known."]
    out = ROOT / "bench" / "results" / "body_opt.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1:])
