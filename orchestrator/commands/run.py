"""`softgrasp run SCENARIO.yaml`: the whole pipeline of one scenario, written to results/<name>/.

Stages: mesh -> synthesis (Algorithm 1) -> hand pregrasp (Algorithm 2) -> arm IK and approach
trajectory -> closing (quasi-static or dynamic, ``simulation.method``) and lift check -> with an ``execution`` section, the emulated
force-controlled execution (see :mod:`orchestrator.run.pipeline`). Exit codes: 0 done (stable or not,
executed or not: see summary.json), 1 no static equilibrium (the result directory holds the best state
and the traces) or the execution failed with an error (the closing's results are written), 2 a user
error (one line naming the file and the field; nothing written).
"""

from __future__ import annotations

import sys
import time


def add_arguments(parser) -> None:
    parser.add_argument("scenario", help="scenario YAML file (see scenarios/README.md)")
    parser.add_argument("--out", metavar="DIR", help="results root (default: the scenario's outputs.dir, 'results'); "
                        "the run writes DIR/<name>/")
    parser.add_argument("--stop-after", choices=["synthesis", "pregrasp", "arm", "closing"],
                        help="last stage to run (default: the scenario's stop_after, closing = everything)")
    parser.add_argument("--quiet", action="store_true", help="no stage lines on stderr")


def run(args) -> int:
    from ..run.pipeline import run_scenario
    from ..run.scenario import load_scenario

    scn = load_scenario(args.scenario)
    if args.stop_after:
        scn = scn.model_copy(update={"stop_after": args.stop_after})
    t0 = time.perf_counter()

    def progress(stage):
        if not args.quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {scn.name}: {stage}", file=sys.stderr, flush=True)

    rep = run_scenario(scn, args.out, progress=progress)
    s = rep.summary
    syn = s["synthesis"]
    print(f"{scn.name}: contacts {[[round(v, 1) for v in p] for p in syn['points_mm']]} mm, "
          f"Q1 {syn['Q1']:.3f}, Q2 {syn['Q2_mm']:.3f} mm" + (f", epsilon {syn['epsilon']:.4f}" if syn['epsilon'] else ""))
    if "pregrasp" in s:
        print(f"pregrasp: q_M = {s['pregrasp']['q_M']}, joint errors "
              f"{', '.join(f'{v:.2f}' for v in s['pregrasp']['joint_error_deg'])} deg")
    if "arm" in s:
        print(f"arm: joints {[round(v, 2) for v in s['arm']['joints_deg']]} deg, approach {s['arm']['duration_s']:.2f} s")
    for w in s.get("warnings", []):
        print(f"warning: {w}")
    rk = s.get("ranking")
    if rk and rk.get("table"):
        stable = sum(1 for r in rk["table"] if r["stable"])
        print(f"ranking: {rk['candidates_ranked']} candidates closed ({stable} stable) on one body FMU; chosen rank "
              f"{rk['chosen_rank']}: {rk['why']} (candidates.md)")
    if "closing" in s:
        c = s["closing"]
        if c["equilibrium"]:
            how = (f"{c['increments']} increments, {c['closing_duration_s'] * 1e3:.1f} ms at the hand's finger speed"
                   + (f", equilibrium at {c['equilibrium_pseudo_time_s']:.3f} s of pseudo-time" if c["method"] == "dynamic" else ""))
        else:
            how = "NO equilibrium"
        print(f"closing ({c['method']}): thresholds {', '.join(f'{v:.3f}' for v in c['thresholds_N'])} N, {how}")
        if c["fallback_reason"]:
            print(f"closing: the quasi-static path gave way to the dynamic one: {c['fallback_reason']}")
        print(f"lift check: {'stable' if c['stable'] else 'NOT stable'}: {c['reason']}")
    if "execution" in s:
        e = s["execution"]
        if e["status"] == "done":
            k = e["controller"]
            print(f"controller: PI at {k['rate_hz']:g} Hz, GM {k['gain_margin_db']:.1f} dB, PM {k['phase_margin_deg']:.0f} deg, "
                  f"crossover {k['crossover_hz']:.2f} Hz, bandwidth {k['bandwidth_hz']:.2f} Hz, settling {k['settling_time_s']:.3f} s")
        print(f"execution: {'SUCCESS' if e['success'] else 'FAILED'}: {e['reason']}")
        rob = e.get("robustness")
        if rob:
            print(f"robustness: {rob['passed']}/{rob['cases']} cases succeed" + (f" (failed: {', '.join(rob['failed'])})" if rob["failed"] else ""))
        m = e.get("threshold_margin")
        if m:
            print(f"threshold margin: smallest scale surviving {', '.join(m['cases'])}: {m['smallest_scale']} "
                  f"(tried {m['scales_tried']})")
    print(f"wrote {rep.out_dir}/ ({', '.join(s['files'])}) in {s['timings_s']['total']:.1f} s")
    if rep.status == "no_equilibrium":
        fallback = s["closing"].get("fallback_reason")
        why = f" (the quasi-static path found none either: {fallback})" if fallback else ""
        print(f"softgrasp run: error: {scn.source}: simulation.end_time: the closing reached no static equilibrium "
              f"within {scn.simulation.end_time:g} s of pseudo-time{why}; the best state and the traces are in "
              f"{rep.out_dir}", file=sys.stderr)
        return 1
    if rep.status == "execution_error":
        print(f"softgrasp run: error: {scn.source}: execution: {s['execution']['reason']}"
              + (f" ({s['execution']['write_error']})" if s["execution"].get("write_error") else "")
              + f"; the closing's results are in {rep.out_dir}", file=sys.stderr)
        return 1
    return 0
