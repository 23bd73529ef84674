"""`softgrasp identify`: fit the body law (neo_hookean, yeoh, hyperfoam) to compression tests.

Input: one or more test files (CSV, text or Excel) fitted jointly (repeats). The header is found
after metadata lines, columns and units are recognised by name, the specimen geometry may come from
the metadata (:mod:`orchestrator.identification.lab_files`); ``--columns map.yaml`` and the options
below say what the file does not (options win). The whole loading curve is fitted (``--max-strain``
cuts it); the laws are compared by AIC (:mod:`orchestrator.identification.fit`). Output in
``--out``: material.yaml (the chosen law: law, E_Pa, nu, shape parameters, provenance; a scenario
reads it with ``material: {file: ...}``), identification.json (every law's estimates, standard
errors, 95 % intervals, correlation, R^2/NRMSE per file and overall, AIC table, warnings), fit.png
(measured vs fitted, residuals, lateral strain) and fit.csv (every point with the model's stress).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import InputError

#: library fields shown as this command's options
OPTION_OF_FIELD = {"fixed": "--fix", "side_mm": "--side-mm", "branch": "--branch", "law": "--law",
                   "platens": "--platens", "max_nfev": "--max-nfev", "files": "FILE"}

LAW_CHOICES = ("neo_hookean", "yeoh", "hyperfoam")


def add_arguments(parser) -> None:
    parser.add_argument("files", nargs="+", help="compression test files (CSV, text or Excel), fitted jointly (repeats)")
    parser.add_argument("--columns", metavar="YAML", help="column map and specimen geometry (see scenarios/compression/columns.yaml)")
    g = parser.add_argument_group("columns (COLUMN or COLUMN:UNIT; override the YAML; recognised by name when omitted)")
    g.add_argument("--displacement", metavar="COL[:UNIT]", help="platen displacement column (e.g. 'Compression (mm)'; unit from the name)")
    g.add_argument("--strain", metavar="COL[:UNIT]", help="nominal or true strain column instead of displacement (unit 1 or %%)")
    g.add_argument("--force", metavar="COL[:UNIT]", help="force column (e.g. 'Load (N)')")
    g.add_argument("--stress", metavar="COL[:UNIT]", help="stress column instead of force (e.g. 'Stress:kPa')")
    g.add_argument("--lateral", metavar="COL[:UNIT]", help="lateral column (then nu is fitted): a length unit is a change of side/diameter, 1 or %% a lateral strain")
    g.add_argument("--time", metavar="COL[:UNIT]", help="time column (orders the points, gives the strain rate)")
    g.add_argument("--kind", metavar="KIND", help="true or engineering strain/stress columns, or strain=true,stress=engineering (default: from the names)")
    g.add_argument("--skip-rows", type=int, metavar="N", help="lines before the header (default: found after metadata lines)")
    g.add_argument("--sheet", help="Excel sheet name or index (default 0)")
    s = parser.add_argument_group("specimen (override the YAML and the file's metadata)")
    s.add_argument("--shape", choices=["cube", "cylinder"], help="specimen shape")
    s.add_argument("--side-mm", type=float, help="cube side, mm")
    s.add_argument("--diameter-mm", type=float, help="cylinder diameter, mm")
    s.add_argument("--height-mm", type=float, help="specimen height, mm")
    f = parser.add_argument_group("fit")
    f.add_argument("--law", default="all", metavar="LAW[,LAW]",
                   help=f"laws to fit and compare by AIC: {', '.join(LAW_CHOICES)} or all (default all)")
    f.add_argument("--platens", choices=["frictionless", "bonded"], default="frictionless",
                   help="frictionless: the homogeneous uniaxial law (default); bonded: the meshed specimen barrels (slower)")
    f.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a law parameter: E=56kPa (bare E in Pa), c2=0.5, alpha=8, alpha2=-2; repeatable")
    f.add_argument("--nu", type=float, help="hold Poisson's ratio (default: fitted to a --lateral column, else 0.39, the paper's foam)")
    f.add_argument("--branch", choices=["loading", "all"], default="loading",
                   help="loading: points up to the largest compression (default); all: unloading too (the law is elastic)")
    f.add_argument("--max-strain", type=float, metavar="PCT", help="drop points beyond this nominal strain, %% (default: the whole curve)")
    f.add_argument("--max-nfev", type=int, default=None, help="residual evaluations per least-squares solve (default 100)")
    f.add_argument("--mesh-nodes", type=int, default=60, help="target nodes of the specimen mesh with --platens bonded (default 60)")
    parser.add_argument("--name", default="material", help="material name in material.yaml (default material)")
    parser.add_argument("--out", type=Path, default=Path("results/identify"), help="output folder (default results/identify)")


def parse_laws(text: str) -> list[str]:
    names = [n.strip().replace("-", "_").lower() for n in text.split(",") if n.strip()]
    if not names:
        raise InputError("give a law or all", field="--law")
    if names == ["all"]:
        return list(LAW_CHOICES)
    out = []
    for n in names:
        if n not in LAW_CHOICES:
            raise InputError(f"unknown law {n!r}; choose {', '.join(LAW_CHOICES)} or all", field="--law")
        if n not in out:
            out.append(n)
    return out


def parse_fixed(items: list[str], laws: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` items to SI values (E with a unit, e.g. 56kPa); names checked against the laws'."""
    from ..identification.fit import check_fixed
    from ..units import to_unit

    fixed = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, text = name.strip(), value.strip()
        if not sep or not name or not text:
            raise InputError(f"expected NAME=VALUE, got {item!r}", field="--fix")
        if name == "nu":
            raise InputError("hold Poisson's ratio with --nu", field="--fix")
        try:
            fixed[name] = float(text)
        except ValueError:
            if name != "E":
                raise InputError(f"{name}: expected a number, got {text!r}", field="--fix") from None
            fixed[name] = to_unit(text, "Pa", name="--fix E")
    return check_fixed(fixed, laws)


def run(args) -> int:
    import numpy as np
    import pandas as pd

    from ..files import atomic_directory, check_output_dir
    from ..identification.fit import identify
    from ..identification.lab_files import column_map_from_options, load_column_map, read_tests
    from ..identification.report import plot_fit, summary_lines, write_material

    check_output_dir(args.out, field="--out")  # before any work: nothing is written on a refusal
    base = load_column_map(args.columns) if args.columns else None
    cmap = column_map_from_options(base, columns={q: getattr(args, q) for q in ("displacement", "strain", "force", "stress", "lateral", "time")},
                                   shape=args.shape, side_mm=args.side_mm, diameter_mm=args.diameter_mm,
                                   height_mm=args.height_mm, sheet=args.sheet, skip_rows=args.skip_rows, kind=args.kind)
    laws = parse_laws(args.law)
    if args.nu is not None and not (math.isfinite(args.nu) and 0 <= args.nu <= 0.495):
        raise InputError(f"must be in [0, 0.495], got {args.nu}", field="--nu")
    if args.max_nfev is not None and args.max_nfev < 1:
        raise InputError(f"must be at least 1, got {args.max_nfev}", field="--max-nfev")
    if args.max_strain is not None and not (math.isfinite(args.max_strain) and 0 < args.max_strain < 100):
        raise InputError(f"must be in (0, 100) %, got {args.max_strain}", field="--max-strain")
    if not 20 <= args.mesh_nodes <= 2000:
        raise InputError(f"must be in [20, 2000], got {args.mesh_nodes}", field="--mesh-nodes")
    fixed = parse_fixed(args.fix, laws)
    tests = read_tests(args.files, cmap, branch=args.branch,
                       max_strain=args.max_strain / 100 if args.max_strain is not None else None)
    for t in tests:
        print(f"{t.name}: {t.n} points, {t.specimen.describe()}, strain up to {np.max(t.strain) * 100:.3g} %"
              + (", lateral strain" if t.lateral is not None else "") + "".join(f"; {n}" for n in t.notes))
        if np.max(t.strain) >= 0.95:
            raise InputError(f"nominal strain reaches {np.max(t.strain) * 100:.4g} %: the specimen would be flat; "
                             "check the displacement unit and the height, or cut with --max-strain", source=t.source)
    res = identify(tests, laws=laws, platens=args.platens, fixed=fixed, nu=args.nu,
                   nu_source="given (--nu)" if args.nu is not None else None, mesh_nodes=args.mesh_nodes,
                   max_nfev=args.max_nfev, progress=lambda m: print("  " + m, flush=True))
    out = args.out
    doc = res.to_dict()
    with atomic_directory(out, field="--out", command="identify") as tmp:
        write_material(res, tmp / "material.yaml", args.name)
        (tmp / "identification.json").write_text(json.dumps(doc, indent=2, default=_json_default) + "\n")
        plot_fit(res, tmp / "fit.png")
        rows = []
        for t in tests:
            model = res.model_stress(t)
            frame = pd.DataFrame({"file": t.name, "line": t.lines, "strain": t.strain, "stress_Pa": t.stress,
                                  "model_stress_Pa": model, "residual_Pa": model - t.stress})
            if t.input_kind == "displacement/force":
                frame["displacement_m"] = t.displacement
                frame["force_N"] = t.force
                frame["model_force_N"] = model * t.specimen.area
            if t.lateral is not None:
                frame["lateral_strain"] = t.lateral
                frame["model_lateral_strain"] = res.model_lateral(t)
            rows.append(frame)
        pd.concat(rows, ignore_index=True).to_csv(tmp / "fit.csv", index=False, float_format="%.10g")
    for line in summary_lines(res):
        print(line)
    for w in res.warnings:
        print(f"warning: {w}")
    print(f"wrote {out / 'material.yaml'}, {out / 'identification.json'}, {out / 'fit.png'}, {out / 'fit.csv'}")
    return 0


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
