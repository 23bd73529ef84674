"""`softgrasp export-ssp RESULT_DIR`: the body FMU of a run with the parameters of its closing, as an SSP
1.0 package (``<RESULT_DIR>/<scenario>.ssp`` by default) that other tools open as it is.

The package (see :mod:`orchestrator.fmu.ssp`): ``SystemStructure.ssd`` (the FMU as a component with
its inputs, outputs and parameters, units, the planned per-finger thresholds as an annotation),
``resources/<body>.fmu`` and ``resources/<scenario>.ssv`` (every parameter the closing set, the
fingertips' initial centres included). Bad input (not a result folder, a result without a closing, an
FMU that is gone) stops with one line naming the file and the field; nothing is written then.
"""

from __future__ import annotations

from pathlib import Path

OPTION_OF_FIELD = {"out": "--out", "fmu": "--fmu"}


def add_arguments(parser) -> None:
    parser.add_argument("result", metavar="RESULT_DIR", help="folder of a `softgrasp run` result (holds summary.json)")
    parser.add_argument("--out", type=Path, metavar="FILE.ssp", help="the package to write (default: RESULT_DIR/<scenario>.ssp)")
    parser.add_argument("--fmu", type=Path, metavar="FILE.fmu",
                        help="the body FMU, if it is neither in fmus/ nor in the build cache (its SHA-256 must be the run's)")


def run(args) -> int:
    from ..fmu.ssp import export_result

    out, inputs = export_result(args.result, args.out, fmu=args.fmu)
    th = ", ".join(f"{v:.3f}" for v in inputs.plan.thresholds)
    print(f"{inputs.name}: {inputs.fmu.name} with {len(inputs.parameters)} parameters, thresholds {th} N")
    for note in inputs.notes:
        print(f"note: {note}")
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB)")
    return 0
