"""`softgrasp execute`: plan the closing on a paper object, then emulate its execution (force-controlled
closing to the thresholds, lift, carry, set down) against the body FMU, optionally with a perturbed
plant and the robustness table. See :mod:`orchestrator.sim.execution`."""

from __future__ import annotations

import json
import time
from pathlib import Path


def add_arguments(parser) -> None:
    from ..model.interface import FOAM_DENSITY, FRICTION, PAPER_FOAM
    from ..sim.options import CarryPath, DesignSpec, SensorModel

    parser.add_argument("--object", choices=["cube", "sphere", "cylinder"], default="cube", help="paper object (default cube)")
    parser.add_argument("--rho", type=float, default=FOAM_DENSITY, help=f"planning density [kg/m3] (default {FOAM_DENSITY:g})")
    parser.add_argument("--mu", type=float, default=FRICTION, help=f"planning friction coefficient (default {FRICTION:g})")
    parser.add_argument("--E-MPa", type=float, default=PAPER_FOAM.E / 1e6, dest="E_MPa", help="planning Young's modulus [MPa]")
    parser.add_argument("--plant-E", type=float, default=1.0, metavar="FACTOR", help="plant E / planning E (default 1)")
    parser.add_argument("--plant-mu", type=float, default=1.0, metavar="FACTOR", help="plant mu / planning mu (default 1)")
    parser.add_argument("--plant-mass", type=float, default=1.0, metavar="FACTOR", help="plant rho / planning rho (default 1)")
    parser.add_argument("--thresholds", type=float, nargs=3, metavar="N", help="planned per-finger thresholds [N] "
                        "(default: computed by the closing on the planning model)")
    parser.add_argument("--method", choices=["quasistatic", "dynamic"], default="quasistatic",
                        help="closing path of the planning (default quasistatic: static equilibria by Newton, the dynamic "
                        "relaxation as fallback)")
    parser.add_argument("--scale", type=float, default=1.0, help="thresholds x this factor (default 1)")
    parser.add_argument("--rate", type=float, default=DesignSpec().rate, help="controller rate [Hz, FMU clock]")
    parser.add_argument("--a-peak", type=float, default=CarryPath().peak_acceleration,
                        help="physical peak acceleration of the carry [m/s2]")
    parser.add_argument("--seed", type=int, default=SensorModel().seed, help="sensor-noise seed")
    parser.add_argument("--robustness", action="store_true", help="also run E, mu, mass +-20 %% (7 executions, ~3 min each on 2 shared cores)")
    parser.add_argument("--margin", action="store_true", help="also search the smallest threshold scale that survives "
                        "mu -20 %%, mass +20 %% and both (3 executions per scale)")
    parser.add_argument("--scales", type=float, nargs="+", default=[0.5, 0.75, 1.0, 1.25, 1.5], help="scales tried by --margin")
    parser.add_argument("--out", type=Path, default=Path("results") / "execution", help="output folder (default results/execution)")


def run(args) -> int:
    import math

    import numpy as np

    from ..errors import InputError
    from ..files import atomic_directory, check_output_dir
    from ..grasp.liftable import paper_grasp
    from ..sim.body import body_fmu
    from ..sim.closing import close_grasp
    from ..sim.quasistatic import close_quasistatic
    from ..sim.execution import (WORST_CASES, CarryPath, DesignSpec, SensorModel, design_controller, execute, perturbed,
                                 robustness, threshold_margin, write_execution_outputs, write_robustness)
    from ..sim.options import ClosingOptions

    for name in ("rho", "mu", "E_MPa", "plant_E", "plant_mu", "plant_mass", "scale", "rate", "a_peak"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"must be a finite number > 0, got {value}", field="--" + name.replace("_", "-"))
    if args.margin and not all(math.isfinite(v) and v > 0 for v in args.scales):
        raise InputError(f"every scale must be a finite number > 0, got {args.scales}", field="--scales")
    if args.thresholds and not all(math.isfinite(v) and v > 0 for v in args.thresholds):
        raise InputError(f"must be finite numbers > 0, got {args.thresholds}", field="--thresholds")
    out = check_output_dir(args.out, field="--out")  # before any work: nothing is written on a refusal
    t0 = time.perf_counter()
    mesh, contacts = paper_grasp(args.object)
    fmu = body_fmu(mesh, contacts, R=0.01)
    planning = {"E": args.E_MPa * 1e6, "rho": args.rho, "mu": args.mu}
    if args.thresholds:
        if min(args.thresholds) <= 0:
            raise InputError(f"must be > 0, got {args.thresholds}", field="--thresholds")
        thresholds = np.array(args.thresholds) * args.scale
    else:
        if args.method == "quasistatic":
            plan = close_quasistatic(fmu, contacts, planning, ClosingOptions(), mesh=mesh)
        else:
            plan = close_grasp(fmu, contacts, planning, ClosingOptions())
        if plan.fallback_reason:
            print(f"planning closing: the quasi-static path gave way to the dynamic one: {plan.fallback_reason}")
        if not plan.equilibrium:
            print(f"planning closing failed: {plan.reason}")
            return 1
        thresholds = plan.thresholds * args.scale
    spec = DesignSpec(rate=args.rate)
    sensor = SensorModel(seed=args.seed)
    design = design_controller(thresholds, planning, sensor=sensor, spec=spec)
    path = CarryPath(peak_acceleration=args.a_peak)
    plant = perturbed(planning, {"E": args.plant_E, "mu": args.plant_mu, "rho": args.plant_mass})
    res = execute(fmu, contacts, thresholds, planning, plant, design=design, path=path)
    n = design.nominal
    print(f"thresholds {', '.join(f'{x:.3f}' for x in thresholds)} N; PI at {design.rate:g} Hz: GM {n['gain_margin_db']:.1f} dB, "
          f"PM {n['phase_margin_deg']:.0f} deg, crossover {n['crossover_hz']:.2f} Hz, settling {n['settling_time_s']:.3f} s")
    print(("SUCCESS: " if res.success else "FAILED: ") + res.reason)
    table = mtable = None
    if args.robustness:
        table, _ = robustness(fmu, contacts, thresholds, planning, design=design, path=path)
        print(table[["case", "success", "settle_err_max_pct", "carry_dev_max_pct", "object_slip_mm", "finger_slip_max_mm"]].to_string(index=False))
    margin = None
    if args.margin:
        margin, mtable = threshold_margin(fmu, contacts, thresholds, planning, scales=args.scales, path=path)
        print(mtable[["case", "scale", "success", "object_slip_mm", "finger_slip_max_mm"]].to_string(index=False))
        print(f"smallest threshold scale surviving {', '.join(WORST_CASES)}: {margin}")
    with atomic_directory(out, field="--out", command="execute") as tmp:
        files = write_execution_outputs(res, tmp)
        if table is not None:
            files += write_robustness(table, tmp)
        if mtable is not None:
            mtable.to_csv(tmp / "threshold_margin.csv", index=False)
            files.append(tmp / "threshold_margin.csv")
        (tmp / "execute_summary.json").write_text(json.dumps(
            {"object": args.object, "planning": planning, "plant": plant, "thresholds_N": thresholds.tolist(),
             "success": res.success, "reason": res.reason, "threshold_margin": margin, "wall_s": time.perf_counter() - t0,
             "files": [f.name for f in files]}, indent=2))
    print(f"wrote {args.out} ({time.perf_counter() - t0:.0f} s)")
    return 0 if res.success else 1
