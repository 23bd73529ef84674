"""Hand-path against straight-path closing thresholds on the bundled scenarios (issue 15, item 2).

    python bench/hand_paths.py [sphere cube cylinder trilobe] [--dynamic cube] [--pregrasp]

Runs each scenario's pipeline (no execution) on the quasi-static path with ``simulation.paths: straight``
(lines along the inward normals) and ``hand`` (the motors through the TorqueSwitch model, the default
``hand.closing_clutch: torque``), with ``--pregrasp`` also with ``closing_clutch: pregrasp`` (the fingers
keep the pregrasp's breakaway state, the behaviour before), and for the objects after ``--dynamic`` the
hand paths on the dynamic path too. Writes bench/results/hand_paths.md: per-finger thresholds (synthesis
contact order), their relative difference, the motor counts and the inner-joint strain-gauge torque at the
hand path's thresholds, the fingers' tangential load, how far each hand path's reference is from its
contact (the touch "miss") and the lift verdicts; then the dynamic against the quasi-static thresholds.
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


def scenario(name: str, paths: str, method: str, clutch: str = "torque"):
    scn = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    return scn.model_copy(update={"simulation": scn.simulation.model_copy(update={"paths": paths, "method": method}),
                                  "hand": scn.hand.model_copy(update={"closing_clutch": clutch}),
                                  "execution": None})


def run(name: str, paths: str, method: str, clutch: str = "torque", *, report: bool = False):
    t, cpu = time.perf_counter(), time.process_time()
    rep = run_scenario(scenario(name, paths, method, clutch), write=False)
    out = (rep.summary, time.perf_counter() - t, time.process_time() - cpu)
    return out + (rep,) if report else out


def straight_at_touches(name: str, rep) -> tuple[np.ndarray | None, str]:
    """The control: straight paths along the FMU's contact normals through the points where the hand paths
    touched (same body FMU, quasi-static). Separates where the fingers touch from how obliquely they close.
    Returns the thresholds (None: the body's candidates do not cover those lines) and a note."""
    from orchestrator.grasp.liftable import GraspContacts
    from orchestrator.model.interface import out
    from orchestrator.run.pipeline import _options
    from orchestrator.sim.body import uncovered_facets
    from orchestrator.sim.quasistatic import close_quasistatic

    run_o = _options(scenario(name, "hand", "quasistatic"))
    clo, obj = rep.stages["closing"], rep.stages["object"]
    touch = clo.result.trace[clo.result.trace.step == "touch"].iloc[0]
    shift = np.array([0.0, 0.0, clo.fmu.z_shift])
    R, gap, depth = run_o.fingertip_radius, run_o.closing.approach_gap, run_o.closing.max_depth
    n = np.array([[touch[out("n", f, ax)] for ax in "xyz"] for f in range(3)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = np.array([[touch[out("c", f, ax)] for ax in "xyz"] for f in range(3)]) - shift
    points = c - R * n
    s = np.linspace(0.0, gap + depth, 401)
    wp = points[None] + (R + gap) * n[None] - s[:, None, None] * n[None]
    missing = uncovered_facets(clo.fmu, obj.mesh, [wp[:, f] for f in range(3)], R)
    if any(missing):
        return None, f"not covered by the body's candidates ({sum(map(len, missing))} facets)"
    r = close_quasistatic(clo.fmu, GraspContacts(points, n), run_o.body_parameters, run_o.closing,
                          run_o.quasistatic, mesh=obj.mesh, paths=wp)
    return r.thresholds, "held" if r.equilibrium and r.stable else ("not held" if r.equilibrium else "no equilibrium")


def fmt(v, f="{:.3f}"):
    return " / ".join(f.format(x) for x in v)


def verdict(c) -> str:
    if not c["equilibrium"]:
        return "no equilibrium"
    return "held" if c["stable"] else "not held"


def main(argv):
    dyn_at = argv.index("--dynamic") if "--dynamic" in argv else None
    dynamic = [] if dyn_at is None else [a for a in argv[dyn_at + 1:] if not a.startswith("--")]
    head = argv if dyn_at is None else argv[:dyn_at]
    names = [a for a in head if not a.startswith("--")] or ["sphere", "cube", "cylinder", "trilobe"]
    lines = ["# Hand paths against straight paths (closing thresholds)", "",
             "Quasi-static path. Thresholds per synthesis contact (FMU finger order), N; diff = hand / straight - 1. "
             "Counts and tau_inner (the strain-gauge torque J^T f about the inner joint) at the hand path's "
             "thresholds, clutch the TorqueSwitch's torque there (it slips at 0.5 N m), ft/fn the tangential "
             "load of each finger on the hand path, miss: how far each hand "
             "path's reference tip centre is from its planned one (the fingers whose pregrasp relies on a "
             "TorqueSwitch breakaway close 1:3 from the open hand and touch off their contacts). "
             "Written by bench/hand_paths.py on a shared 2-core machine (wall times vary 2-5x with the load).", "",
             "| object | straight N | hand N | diff | increments (hand / straight) | counts q_M | tau_inner N m | "
             "clutch N m | ft/fn (hand) | miss mm | lift (hand / straight) | wall s (hand / straight) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    control = ["", "## Where the fingers touch, or how they close", "",
               "Straight paths along the contact normals through the points where the hand paths touched "
               "(same body FMU, quasi-static): the difference to the planned straight paths is the contacts' "
               "location, the difference to the hand paths the obliqueness of the hand's closing.", "",
               "| object | straight, planned contacts N | straight, the hand's touches N | hand N | "
               "location: touches / planned - 1 | obliqueness: hand / touches - 1 | lift (touches) |",
               "|---|---|---|---|---|---|---|"]
    pregrasp_rows = ["", "## Hand paths with the pregrasp's breakaway kept (`hand.closing_clutch: pregrasp`)", "",
                     "| object | hand (pregrasp clutch) N | diff to straight | increments | closing | method | lift |",
                     "|---|---|---|---|---|---|---|"]
    hand_qs = {}
    for name in names:
        sh, th, _, rep = run(name, "hand", "quasistatic", report=True)
        ss, ts_, _ = run(name, "straight", "quasistatic")
        ch, cs = sh["closing"], ss["closing"]
        hand_qs[name] = ch
        h, s = np.array(ch["thresholds_N"]), np.array(cs["thresholds_N"])
        rows = sorted(ch.get("thresholds_hand", []), key=lambda r: r["fmu_finger"])
        counts = " / ".join(f"{r['counts']:.0f}" for r in rows) or "-"
        tau = " / ".join(f"{r['tau_inner_Nm']:.3f}" for r in rows) or "-"
        clutch = " / ".join(f"{r['clutch_torque_Nm']:.3f}" for r in rows) or "-"
        ftfn = " / ".join(f"{t / max(n, 1e-12):.2f}" for t, n in zip(ch["tangential_N"], ch["thresholds_N"]))
        diff = " / ".join(f"{x:+.1%}" for x in h / s - 1)
        miss = fmt(ch.get("hand_path_miss_mm") or [0, 0, 0], "{:.1f}")
        lines.append(f"| {name} | {fmt(s)} | {fmt(h)} | {diff} | {ch['increments']} / {cs['increments']} | {counts} | "
                     f"{tau} | {clutch} | {ftfn} | {miss} | {verdict(ch)} / {verdict(cs)} | {th:.0f} / {ts_:.0f} |")
        print(lines[-1], flush=True)
        st, note = straight_at_touches(name, rep)
        if st is None:
            control.append(f"| {name} | {fmt(s)} | {note} | {fmt(h)} | - | - | - |")
        else:
            control.append(f"| {name} | {fmt(s)} | {fmt(st)} | {fmt(h)} | {' / '.join(f'{x:+.1%}' for x in st / s - 1)} | "
                           f"{' / '.join(f'{x:+.1%}' for x in h / st - 1)} | {note} |")
        print(control[-1], flush=True)
        if "--pregrasp" in argv:
            sp, _, _ = run(name, "hand", "quasistatic", "pregrasp")
            cp = sp["closing"]
            p = np.array(cp["thresholds_N"])
            method = cp["method"] + (f" (fallback: {cp['fallback_reason'][:90]}...)" if cp.get("fallback_reason") else "")
            pregrasp_rows.append(f"| {name} | {fmt(p)} | {' / '.join(f'{x:+.1%}' for x in p / s - 1)} | "
                                 f"{cp['increments']} | {'at max_depth' if cp['residuals'].get('at_max_depth') else 'capacity'} | "
                                 f"{method} | {verdict(cp)}: {cp['reason'][:80]} |")
            print(pregrasp_rows[-1], flush=True)
    lines += control
    if "--pregrasp" in argv:
        lines += pregrasp_rows
    if dynamic:
        lines += ["", "## Dynamic against quasi-static closing on hand paths", "",
                  "Thresholds per synthesis contact, N; diff = dynamic / quasi-static - 1.", "",
                  "| object | quasi-static N | dynamic N | diff | increments (dynamic / quasi-static) | lift (dynamic) | "
                  "dynamic wall / CPU s |", "|---|---|---|---|---|---|---|"]
        for name in dynamic:
            ch = hand_qs.get(name) or run(name, "hand", "quasistatic")[0]["closing"]
            sd, tw, tc = run(name, "hand", "dynamic")
            cd = sd["closing"]
            q, d = np.array(ch["thresholds_N"]), np.array(cd["thresholds_N"])
            lines.append(f"| {name} | {fmt(q)} | {fmt(d)} | {' / '.join(f'{x:+.2%}' for x in d / q - 1)} | "
                         f"{cd['increments']} / {ch['increments']} | {verdict(cd)} | {tw:.0f} / {tc:.0f} |")
            print(lines[-1], flush=True)
    out = ROOT / "bench" / "results" / "hand_paths.md"
    out.write_text("\n".join(lines) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main(sys.argv[1:])
