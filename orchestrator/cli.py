"""The `softgrasp` command line. Each sub-command lives in `orchestrator/commands/<name>.py` with
`add_arguments(parser)` and `run(args) -> int`; modules are imported only when their command runs,
so `softgrasp --help` stays fast (pinocchio and fmpy are slow to import)."""

from __future__ import annotations

import argparse
import importlib
import sys

from .errors import SoftGraspError

#: command name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "contact": ("orchestrator.commands.contact", "single-contact indentation with the paper's foam (the default job)"),
    "build-fmus": ("orchestrator.commands.build_fmus", "build the FMI 3.0 FMUs of the Modelica library into fmus/"),
    "synth": ("orchestrator.commands.synth", "initial grasp synthesis (Algorithm 1): 3 contacts on a primitive or mesh, with quality metrics"),
    "pregrasp": ("orchestrator.commands.pregrasp", "hand pregrasp (Algorithm 2), arm IK and approach trajectory for 3 contacts"),
    "run": ("orchestrator.commands.run", "the whole pipeline of one scenario YAML (synthesis, pregrasp, arm, closing, lift check) into results/<name>/"),
    "identify": ("orchestrator.commands.identify", "fit the foam's E and beta to compression tests (CSV/Excel) with the CompressionTest FMU in the loop"),
    "execute": ("orchestrator.commands.execute", "emulated execution: force-controlled closing to the planned thresholds, lift, carry, set down; robustness to E, mu, mass"),
    "batch": ("orchestrator.commands.batch", "many scenarios (files, dirs, globs; sweeps) in parallel, resumable, with a summary table"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="softgrasp", description="softgrasp: grasp planning for 3D deformable objects with a Barrett hand on a 6-DOF arm (Modelica/FMI 3.0 co-simulation).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"softgrasp: error: unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}", file=sys.stderr)
            return 2
        parser.print_help()
        return 0
    name, rest = argv[0], argv[1:]
    module = importlib.import_module(COMMANDS[name][0])
    cmd_parser = argparse.ArgumentParser(prog=f"softgrasp {name}", description=COMMANDS[name][1])
    module.add_arguments(cmd_parser)
    args = cmd_parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except SoftGraspError as exc:
        print(f"softgrasp {name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"softgrasp {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
