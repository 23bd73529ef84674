"""Benchmark of the ranking by the closing (issue 16): K candidates on 2 workers against one closing.

For each object, in one process: the single-grasp run's stages (Algorithm 1, hand, arm, and the
closing with its lift check on the geometric choice's body FMU: the committed one for the paper
objects), then the ranking of the same scenario with ``rank_by: closing``: the candidates (synthesis,
hand and arm of each), the shared body FMU (built once; its build is reported separately and
excluded from the ratio), the K closings on the workers. Ratio: the ranking's wall time (candidates
+ closings) over the single run's closing. The shared body's build cost (codegen, gcc, lines of C)
is compared with the single-grasp body's, and the geometric choice closed on the shared body with
the same grasp on its own body (their thresholds must agree).

    python bench/ranking.py                       # cube sphere cylinder, K = 8, 2 workers
    python bench/ranking.py cylinder0 --sequential   # the cylinder with min_holding 0; also one by one

``cylinder0`` is scenarios/cylinder.yaml with ``min_holding: 0`` (the issue's test case). Writes
bench/results/ranking.md (and ranking.jsonl, one line per object).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from orchestrator.run import ranking as rkm  # noqa: E402
from orchestrator.run.pipeline import plan_arm, plan_hand, prepare_object, run_closing, synthesize_grasp  # noqa: E402
from orchestrator.run.resolve import resolve  # noqa: E402
from orchestrator.run.scenario import validate  # noqa: E402

RESULTS = REPO / "bench" / "results"


def scenario(name: str, k: int, workers: int, fallback: bool = True):
    base = "cylinder" if name == "cylinder0" else name
    path = REPO / "scenarios" / f"{base}.yaml"
    doc = yaml.safe_load(path.read_text())
    syn = doc.setdefault("synthesis", {})
    if name == "cylinder0":
        syn.setdefault("constraints", {})["min_holding"] = 0
    syn.update(rank_by="closing", candidates=k, rank_workers=workers, rank_fallback=fallback)
    return resolve(validate(doc, source=str(path)))


def c_lines(fmu: Path) -> int:
    with zipfile.ZipFile(fmu) as z:
        return sum(z.read(n).count(b"\n") for n in z.namelist() if n.startswith("sources/") and n.endswith(".c"))


def bench(name: str, k: int, workers: int, sequential: bool, fallback: bool = True) -> dict:
    run = scenario(name, k, workers, fallback)
    obj = prepare_object(run)
    # the single-grasp run's stages
    t0 = time.perf_counter()
    syn = synthesize_grasp(run, obj)
    hand = plan_hand(run, obj, syn)
    plan_arm(run, obj, hand)
    t_plan = time.perf_counter() - t0
    from orchestrator.grasp.liftable import GraspContacts
    from orchestrator.sim.body import needs_build

    clo = None
    own = not needs_build(obj.mesh, GraspContacts(syn.points, syn.normals), R=run.fingertip_radius,
                          options=run.closing, law=run.law)
    if own:   # the single-grasp body is committed or cached: the single run's closing as it is
        t0 = time.perf_counter()
        clo = run_closing(run, obj, syn, hand)
        t_single_own = time.perf_counter() - t0 - clo.build_s
    # the ranking, as rank_candidates runs it: one set of workers (started first) plans and closes
    t0 = time.perf_counter()
    with rkm.worker_pool(run.synthesis) as pool:
        cands, skipped = rkm.prepare_candidates(run, obj, k, pool=pool)
        t_cands = time.perf_counter() - t0
        t0 = time.perf_counter()
        fmu = rkm.shared_body(run, obj, cands)
        t_build = time.perf_counter() - t0
        t0 = time.perf_counter()
        jobs = rkm.closing_jobs(run, obj, cands, fmu)
        t_jobs = time.perf_counter() - t0
        outcomes = rkm.run_closings(jobs, workers=workers, pool=pool)
        t_close = time.perf_counter() - t0
    # one closing in this process: the geometric choice on the shared body (same thresholds as on its own)
    t0 = time.perf_counter()
    one = rkm.close_job(*jobs[0])
    t_single_shared = time.perf_counter() - t0
    t_single = t_single_own if clo is not None else t_single_shared
    rkm.collect(cands, outcomes, run.body_parameters, fmu, False)
    chosen, why = rkm.choose(cands, False)
    t_seq = None
    if sequential:
        t0 = time.perf_counter()
        rkm.run_closings(jobs, workers=1)
        t_seq = time.perf_counter() - t0
    geo = cands[0]
    same = clo is not None and geo.result is not None and clo.result.equilibrium and geo.result.equilibrium
    diff = (float(np.max(np.abs(geo.result.thresholds - clo.result.thresholds) / clo.result.thresholds))
            if same else None)
    from orchestrator.sim.body import body_spec

    kw = dict(R=run.fingertip_radius, gap=run.closing.approach_gap, max_depth=run.closing.max_depth, law=run.law)
    single_facets = [len(c) for c in body_spec(obj.mesh, geo.contacts, **kw)[0].contact_facets]
    row = {
        "object": name + ("" if fallback else " (rank_fallback false)"), "K": k, "ranked": len(cands), "skipped": len(skipped), "workers": workers,
        "single_plan_s": t_plan, "single_closing_s": t_single, "single_on_own_body": clo is not None,
        "single_closing_own_s": t_single_own if clo is not None else None, "single_closing_shared_s": t_single_shared,
        "single_method": one[2].method if one[2] is not None else None,
        "ratio_run": (t_cands + t_close) / (t_plan + t_single),
        "candidates_s": t_cands, "closings_s": t_close, "closing_jobs_s": t_jobs, "sequential_closings_s": t_seq,
        "ratio_ranking": (t_cands + t_close) / t_single, "ratio_closings": t_close / t_single,
        "closing_walls_s": [c.wall_s for c in cands],
        "shared_build_s": t_build, "shared_cached": bool(fmu.cached), "shared_codegen_s": fmu.codegen_s,
        "shared_compile_s": fmu.compile_s, "shared_c_lines": c_lines(fmu.path),
        "shared_facets": [len(c) for c in fmu.candidates], "single_facets": single_facets,
        "single_c_lines": c_lines(clo.fmu.path) if clo is not None else None,
        "single_fmu": clo.fmu.path.name if clo is not None else None,
        "geometric_same_thresholds_rel": diff, "geometric_stable": bool(geo.metrics["stable"]),
        "chosen_rank": cands[chosen].rank, "chosen_stable": bool(cands[chosen].metrics["stable"]), "why": why,
        "stable": sum(bool(c.metrics["stable"]) for c in cands),
        "fallbacks": sum(bool(c.result is not None and c.result.fallback_reason) for c in cands),
        "load_average": os.getloadavg(),
    }
    return row


def fmt(v, p=3):
    return "-" if v is None else f"{v:.{p}g}"


def write(rows: list[dict], append: bool = True) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    md = ["# Ranking grasps by their closing (issue 16)", "",
          "`python bench/ranking.py " + " ".join(r["object"] for r in rows) + "`: per object in one process, the "
          "single-grasp run's closing (quasi-static, with the lift check, on the geometric choice's body FMU) and "
          f"the ranking of K = {rows[0]['K']} candidates on {rows[0]['workers']} worker processes (local executor) "
          "on one shared body FMU. Ranking = candidates (Algorithm 1, hand and arm of each: the first in this process, "
          "the rest on the workers) + the closings (the same workers, started before the candidates: their start-up "
          "is in the candidates' time); the shared body's one-off build is excluded and reported below. "
          "2-core machine (load average in the last column): wall times vary between runs.", "",
          "| object | one closing s (own body / shared body) | single run s (plan + closing) | candidates s | K closings s "
          "| ranking / one closing | K closings / one closing | ranking / single run | sequential K closings s | stable "
          "| chosen rank | geometric choice stable | load |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['object']} | {fmt(r['single_closing_own_s'])} / {fmt(r['single_closing_shared_s'])} "
                  f"| {fmt(r['single_plan_s'] + r['single_closing_s'])} | {fmt(r['candidates_s'])} | {fmt(r['closings_s'])} "
                  f"| **{fmt(r['ratio_ranking'])}** | {fmt(r['ratio_closings'])} | {fmt(r['ratio_run'])} "
                  f"| {fmt(r['sequential_closings_s'])} "
                  f"| {r['stable']}/{r['ranked']} | {r['chosen_rank']} | {'yes' if r['geometric_stable'] else 'no'} "
                  f"| {r['load_average'][0]:.1f} |")
    md += ["", "One closing: the single-grasp run's closing on the geometric choice's own body when that body is "
           "committed or cached, else (-) the same grasp closed in this process on the shared body; the ratios use the "
           "former when there is one."]
    md += ["", "Goal: the ranking at most 3x one closing. " + "; ".join(
        f"{r['object']}: {fmt(r['ratio_ranking'])}x ({'met' if r['ratio_ranking'] <= 3 else 'missed'})" for r in rows)
        + ".", "",
        "## The shared body against the single-grasp body", "",
        "| object | facets per finger, single | shared | lines of C, single | shared | x | shared build s (codegen / gcc, "
        "wall) | geometric choice: thresholds on the shared body vs its own, largest relative difference |",
        "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        build = ("cached (built earlier)" if r["shared_cached"] else
                 f"{r['shared_codegen_s']:.0f} / {r['shared_compile_s']:.0f}")
        lines = "-" if r["single_c_lines"] is None else f"{r['single_c_lines']:,}"
        ratio = "-" if r["single_c_lines"] is None else f"{r['shared_c_lines'] / r['single_c_lines']:.2f}"
        md.append(f"| {r['object']} | {' / '.join(map(str, r['single_facets']))} | {' / '.join(map(str, r['shared_facets']))} "
                  f"| {lines} | {r['shared_c_lines']:,} | {ratio} "
                  f"| {build} | {fmt(r['geometric_same_thresholds_rel'], 2)} |")
    md += ["", "Against the median closing of the candidates (a quasi-static closing of a typical grasp): " + "; ".join(
        f"{r['object']}: median {np.median(r['closing_walls_s']):.2f} s, ranking {(r['candidates_s'] + r['closings_s']) / np.median(r['closing_walls_s']):.1f}x, "
        f"K closings {r['closings_s'] / np.median(r['closing_walls_s']):.1f}x" for r in rows) + "."]
    md += ["", "Per-candidate closing walls (s, in the workers): " + "; ".join(
        f"{r['object']}: " + ", ".join(f"{w:.1f}" for w in r["closing_walls_s"]) for r in rows), ""]
    path = RESULTS / "ranking.md"
    path.write_text("\n".join(md) + "\n")
    if append:
        with (RESULTS / "ranking.jsonl").open("a") as fh:
            for r in rows:
                fh.write(json.dumps(r) + "\n")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("objects", nargs="*", default=["cube", "sphere", "cylinder"])
    ap.add_argument("--candidates", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sequential", action="store_true", help="also close the K candidates one by one")
    ap.add_argument("--no-fallback", action="store_true", help="also rank with rank_fallback: false")
    ap.add_argument("--rows", action="store_true", help="only render ranking.md from the last row of each object "
                    "in ranking.jsonl")
    a = ap.parse_args(argv)
    if a.rows:
        last = {}
        for line in (RESULTS / "ranking.jsonl").read_text().splitlines():
            r = json.loads(line)
            last[r["object"]] = r
        print(write(list(last.values()), append=False))
        return 0
    rows = []
    for name in a.objects:
        rows.append(bench(name, a.candidates, a.workers, a.sequential))
        print(json.dumps(rows[-1]), flush=True)
        if a.no_fallback:
            rows.append(bench(name, a.candidates, a.workers, a.sequential, fallback=False))
            print(json.dumps(rows[-1]), flush=True)
    print(write(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
