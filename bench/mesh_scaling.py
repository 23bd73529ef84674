"""Bigger meshes (issue 18, item 4): the paper's cube (80 mm foam) meshed at about 200, 500, 1000 and
2000 nodes with its Algorithm-1 grasp on the liftable points; per size the build cost, split into
rumoca's codegen and gcc, and the quasi-static closing stage on the built body.

Each size runs in two fresh subprocesses, one at a time, at ``nice -n 10``:

1. **build**: the body's Modelica text (``body_modelica``), rumoca's ``fmi3`` codegen (in-process:
   wall time and the process's peak RSS, which is rumoca's peak) and gcc at the default flags
   (``orchestrator.fmu.build.DEFAULT_OPT``; wall time, CPU time and gcc's peak RSS from
   ``getrusage(RUSAGE_CHILDREN)``), through ``body_fmu(..., out=<tmp>, cache_dir=<tmp>)`` (a fresh
   build, nothing cached). The generated C's size is read from the FMU's ``sources/``.
2. **close**: ``close_quasistatic`` on that FMU (the default closing path: touch, iterative closing
   to the thresholds, lift check), wall and CPU time, and the cost of one right-hand side
   (``bench/closing.py: rhs_probe``, Model Exchange, us per evaluation at the threshold state).

The parent watches the resident memory of each subprocess tree every 0.5 s and kills it above
``--max-rss-gb`` (14 GB): the row then says where it stopped. A size is skipped when a smaller one
already failed its build for memory. Writes bench/results/mesh_scaling.md.

Run: ``.venv/bin/python bench/mesh_scaling.py [node counts...]`` (default 200 500 1000 2000).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

BUILD = r"""
import json, resource, sys, time, zipfile
from pathlib import Path
sys.path.insert(0, sys.argv[3])
from orchestrator.geometry.meshing import paper_object
from orchestrator.grasp.liftable import liftable_grasp
from orchestrator.sim.body import body_fmu
n, out = int(sys.argv[1]), Path(sys.argv[2])
t0 = time.perf_counter()
mesh = paper_object("cube", target_nodes=n)
contacts = liftable_grasp(mesh)
t_mesh = time.perf_counter() - t0
c0 = resource.getrusage(resource.RUSAGE_SELF)
fmu = body_fmu(mesh, contacts, out=out / "body.fmu", cache_dir=out / "cache")
self_ = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
with zipfile.ZipFile(fmu.path) as zf:
    c_bytes = sum(i.file_size for i in zf.infolist() if i.filename.startswith("sources/") and i.filename.endswith(".c"))
    so_bytes = sum(i.file_size for i in zf.infolist() if i.filename.endswith(".so"))
src = Path(fmu.path)
print(json.dumps({"nodes": len(mesh.nodes), "tets": len(mesh.tets), "edges": int(mesh.quality().n_edges),
                  "facets": sum(len(c) for c in fmu.candidates), "mesh_grasp_s": t_mesh,
                  "codegen_s": fmu.codegen_s, "gcc_s": fmu.compile_s, "gcc_cpu_s": kids.ru_utime + kids.ru_stime,
                  "build_self_cpu_s": (self_.ru_utime + self_.ru_stime) - (c0.ru_utime + c0.ru_stime),
                  "codegen_peak_MiB": self_.ru_maxrss / 1024,
                  "c_MB": c_bytes / 1e6, "so_MB": so_bytes / 1e6}))
"""

CLOSE = r"""
import dataclasses, json, resource, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[3]); sys.path.insert(0, sys.argv[4])
from closing import rhs_probe
from orchestrator.geometry.meshing import paper_object
from orchestrator.grasp.liftable import liftable_grasp
from orchestrator.sim.body import body_fmu
from orchestrator.sim.options import ClosingOptions
from orchestrator.sim.quasistatic import close_quasistatic
n, out = int(sys.argv[1]), Path(sys.argv[2])
mesh = paper_object("cube", target_nodes=n)
contacts = liftable_grasp(mesh)
fmu = body_fmu(mesh, contacts, out=out / "body.fmu", cache_dir=out / "cache")   # the cached build of step 1
assert fmu.cached, "the body was rebuilt"
options, planning = ClosingOptions(), {"rho": 50.0, "mu": 0.5}
t0, c0 = time.perf_counter(), time.process_time()
res = close_quasistatic(fmu, contacts, planning, options, mesh=mesh)
row = {"close_wall_s": time.perf_counter() - t0, "close_cpu_s": time.process_time() - c0, "method": res.method,
       "fallback": res.fallback_reason, "equilibrium": res.equilibrium, "stable": res.stable,
       "thresholds": res.thresholds.tolist(), "increments": res.increments,
       "rhs": res.stats.get("rhs_evaluations"), "rhs_seconds": res.stats.get("rhs_seconds"),
       "reason": res.reason}
if "closing" in res.states:
    row["probe"] = rhs_probe(fmu, mesh, contacts, planning, options, res.states["closing"], n=300, repeats=3)
row["close_peak_MiB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(row))
"""


def _tree_rss(pid: int) -> tuple[int, int]:
    """Resident memory of the process tree of ``pid`` and of its compiler processes (cc1), bytes."""
    import psutil
    try:
        p = psutil.Process(pid)
        procs = [p, *p.children(recursive=True)]
    except psutil.NoSuchProcess:
        return 0, 0
    total = cc1 = 0
    for q in procs:
        try:
            rss = q.memory_info().rss
            total += rss
            if q.name() == "cc1":
                cc1 += rss
        except psutil.NoSuchProcess:
            pass
    return total, cc1


def run_child(code: str, args: list[str], max_rss: float, timeout: float) -> tuple[dict | None, str, float, tuple]:
    """Run ``code`` in a niced subprocess (its own process group); (json row or None, error text,
    wall s, (largest sampled tree RSS, largest sampled cc1 RSS) in bytes). Killed above ``max_rss``
    bytes or after ``timeout`` s."""
    cmd = ["nice", "-n", "10", sys.executable, "-c", code, *args]
    t0 = time.perf_counter()
    log_out, log_err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")   # no pipe to fill up
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log_out, stderr=log_err, text=True, start_new_session=True)
    peak, peak_cc1, why = 0, 0, ""
    while proc.poll() is None:
        rss, cc1 = _tree_rss(proc.pid)
        peak, peak_cc1 = max(peak, rss), max(peak_cc1, cc1)
        if rss > max_rss:
            why = f"killed at {rss / 2**30:.1f} GiB RSS (limit {max_rss / 2**30:.0f})"
        elif time.perf_counter() - t0 > timeout:
            why = f"killed after {timeout:.0f} s"
        if why:
            os.killpg(proc.pid, signal.SIGKILL)
            break
        time.sleep(0.5)
    proc.wait()
    log_out.seek(0), log_err.seek(0)
    stdout, stderr = log_out.read(), log_err.read()
    log_out.close(), log_err.close()
    wall = time.perf_counter() - t0
    if not why and proc.returncode != 0:
        why = stderr.strip().splitlines()[-1][-300:] if stderr.strip() else f"exit {proc.returncode}"
    if why:
        return None, why, wall, (peak, peak_cc1)
    return json.loads(stdout.strip().splitlines()[-1]), "", wall, (peak, peak_cc1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("nodes", nargs="*", type=int, default=[200, 500, 1000, 2000])
    ap.add_argument("--max-rss-gb", type=float, default=14.0)
    ap.add_argument("--timeout", type=float, default=3600.0, help="per subprocess, s")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "mesh_scaling.md")
    ap.add_argument("--render", action="store_true", help="only rewrite the table from the JSON-lines rows")
    a = ap.parse_args()
    if a.render:
        rows = list({r["target"]: r for r in map(json.loads, a.out.with_suffix(".jsonl").read_text().splitlines())}.values())
        write(sorted(rows, key=lambda r: r["target"]), a.out)
        return
    max_rss = a.max_rss_gb * 2**30
    rows = []
    memory_failed = False
    for n in a.nodes:
        row = {"target": n}
        if memory_failed:
            row["error"] = "skipped: a smaller size exceeded the memory limit"
            rows.append(row)
            continue
        with tempfile.TemporaryDirectory(prefix="softgrasp-bench-mesh-") as tmp:
            built, err, wall, peak = run_child(BUILD, [str(n), tmp, str(ROOT)], max_rss, a.timeout)
            row["build_wall_s"], row["build_sampled_peak_GiB"] = wall, peak[0] / 2**30
            row["gcc_peak_MiB"] = peak[1] / 2**20 or None   # sampled every 0.5 s
            if built is None:
                row["error"] = f"build: {err}"
                memory_failed = "RSS" in err
            else:
                row.update(built)
                closed, err, wall, peak = run_child(CLOSE, [str(n), tmp, str(ROOT), str(ROOT / "bench")], max_rss,
                                                    a.timeout)
                row["close_process_wall_s"] = wall
                if closed is None:
                    row["error"] = f"close: {err}"
                else:
                    row.update(closed)
        print(json.dumps(row), flush=True)
        with open(a.out.with_suffix(".jsonl"), "a") as log:
            log.write(json.dumps(row) + "\n")
        # every row measured so far, the latest per target
        rows = list({r["target"]: r for r in map(json.loads, a.out.with_suffix(".jsonl").read_text().splitlines())}.values())
        write(sorted(rows, key=lambda r: r["target"]), a.out)


def write(rows: list[dict], out: Path) -> None:
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    load = os.getloadavg()
    from orchestrator.fmu.build import DEFAULT_OPT
    lines = ["# Mesh scaling (`bench/mesh_scaling.py`)", "",
             f"Machine: {os.cpu_count()} cores, {cpu}, shared with other jobs (load average {load[0]:.1f} / "
             f"{load[1]:.1f} / {load[2]:.1f} at the end of this run); {time.strftime('%Y-%m-%d %H:%M')}. The paper's "
             f"80 mm foam cube meshed at each target, Algorithm-1 grasp on liftable points, neo-Hookean body, gcc "
             f"`{DEFAULT_OPT}`, every step at `nice -n 10`, one size at a time. Wall times are inflated by the other "
             "jobs on the 2 cores; gcc's CPU time is the contention-free figure.", "",
             "Issue-18 goals: a 200-node body built in under 45 s; 1000 nodes built in under 5 minutes within 12 GB and "
             "closed in under 30 s.", "",
             "| target | nodes | tets | edges | contact facets | codegen s (CPU s) | codegen peak GiB | C MB | gcc s (CPU s) | "
             "gcc peak GiB | build s (codegen + gcc) | quasi-static closing s (CPU s) | path | increments | us/RHS wall / CPU (ME probe) | "
             "thresholds N | stable |",
             "|" + "---|" * 17]
    for r in rows:
        if "nodes" not in r:
            lines.append(f"| {r['target']} | - | - | - | - | - | - | - | - | - | - | - | - | - | - | - | {r.get('error', '')} |")
            continue
        close = (f"{r['close_wall_s']:.1f} ({r['close_cpu_s']:.1f})" if "close_wall_s" in r else r.get("error", "-"))
        probe = r.get("probe")
        us = (f"{probe['contact_best_us']:.0f} / " + (f"{probe['contact_best_cpu_us']:.0f}" if "contact_best_cpu_us" in probe
                                                         else "-")) if probe else "-"
        path = r.get("method", "-") + (f" (fallback: {r['fallback']})" if r.get("fallback") else "")
        thr = " / ".join(f"{x:.3f}" for x in r["thresholds"]) if "thresholds" in r else "-"
        gcc_peak = f"{r['gcc_peak_MiB'] / 1024:.2f}" if r.get("gcc_peak_MiB") else "-"
        cg_cpu = f" ({r['build_self_cpu_s']:.0f})" if r.get("build_self_cpu_s") is not None else ""
        lines.append(
            f"| {r['target']} | {r['nodes']} | {r['tets']} | {r['edges']} | {r['facets']} | {r['codegen_s']:.0f}{cg_cpu} | "
            f"{r['codegen_peak_MiB'] / 1024:.2f} | {r['c_MB']:.1f} | {r['gcc_s']:.0f} ({r['gcc_cpu_s']:.0f}) | "
            f"{gcc_peak} | {r['codegen_s'] + r['gcc_s']:.0f} | {close} | {path} | "
            f"{r.get('increments', '-')} | {us} | {thr} | {r.get('stable', '-')} |")
    lines += ["", "Codegen: wall time, and in brackets the build process's own CPU time (rumoca runs in it; gcc is "
              "a child; the Modelica text generation included, the mesh and grasp excluded). Codegen peak: the build process's max RSS (Python + the "
              "mesh + rumoca in-process); gcc peak: the compiler's (cc1) RSS sampled every 0.5 s (`-`: not sampled "
              "in that run). gcc CPU s: user + system time of the compiler processes. `us/RHS`: one Model Exchange right-hand side at the threshold state, best "
              "of 3 x 300 calls. Errors, if any, are in the last column."]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
