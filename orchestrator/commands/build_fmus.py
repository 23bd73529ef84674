"""`softgrasp build-fmus`: regenerate the generated Modelica members and build fmus/*.fmu."""

from __future__ import annotations

from pathlib import Path


def add_arguments(parser) -> None:
    from ..fmu.build import DEFAULT_OPT, OPT_CHOICES
    from ..fmu.library import FMU_DIR, LIBRARY_MODELS

    parser.add_argument("models", nargs="*", default=list(LIBRARY_MODELS), help=f"models to build (default: {' '.join(LIBRARY_MODELS)})")
    parser.add_argument("--out", type=Path, default=FMU_DIR, help="output folder (default: fmus/)")
    parser.add_argument("--opt", default=DEFAULT_OPT, choices=OPT_CHOICES, help=f"gcc flags (default: {DEFAULT_OPT})")
    parser.add_argument("--check", action="store_true", help="only report whether fmus/ is stale against modelica/")
    parser.add_argument("--paper-bodies", action="store_true",
                        help="also build the grasp bodies of the paper's sphere, cube and cylinder (5-15 min each at -O2) and the "
                        "bodies of scenarios/peanut.yaml and cylinder_ranked.yaml (15-30 min, 9 GB)")


def run(args) -> int:
    from ..errors import InputError
    from ..fmu.library import LIBRARY_MODELS, build_library, stale_files, stale_fmus

    unknown = [m for m in args.models if m not in LIBRARY_MODELS]
    if unknown:
        raise InputError(f"unknown model {unknown[0]!r}; choose from {', '.join(LIBRARY_MODELS)}", field="models")
    from ..errors import BuildError
    from ..fmu.build import compiler_problem

    problem = compiler_problem()
    if problem is not None:  # before any work (the check compares against fresh builds too)
        raise BuildError(f"cannot build FMUs here: {problem}")
    if args.check:
        files = stale_files()
        fmus = stale_fmus(args.models, opt=args.opt)
        for name in files:
            print(f"stale generated Modelica: modelica/SoftGrasp/{name}")
        for name, entries in fmus.items():
            print(f"stale FMU: fmus/{name}.fmu ({', '.join(entries[:4])})")
        print("fmus/ is up to date" if not (files or fmus) else "run `softgrasp build-fmus` and commit")
        return 1 if (files or fmus) else 0
    for r in build_library(args.out, args.models, opt=args.opt, progress=lambda n: print(f"building {n} ...", flush=True)):
        print(f"  {r.fmu.name}: {r.modelica_lines} Modelica lines, {r.c_lines} C lines, codegen {r.codegen_s:.1f} s, gcc {r.opt} {r.compile_s:.1f} s")
    if args.paper_bodies:
        from ..sim.body import PAPER_FMU_NAMES, build_paper_body

        for name in PAPER_FMU_NAMES:
            print(f"building the grasp body of the paper's {name} ...", flush=True)
            b = build_paper_body(name, args.out)
            print(f"  {b.path.name}: codegen {b.codegen_s:.1f} s, gcc {b.compile_s:.1f} s{' (up to date)' if b.cached else ''}")
        from ..run.committed import SCENARIO_BODIES, build_scenario_body

        for name, scenario in SCENARIO_BODIES.items():
            print(f"building the grasp body of scenarios/{scenario} ...", flush=True)
            b = build_scenario_body(name, args.out)
            print(f"  {b.path.name}: {b.grasps} grasp(s), codegen {b.codegen_s:.1f} s, gcc {b.compile_s:.1f} s"
                  f"{' (up to date)' if b.cached else ''}")
    return 0
