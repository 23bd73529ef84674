"""The `softgrasp` command line. Each sub-command lives in `orchestrator/commands/<name>.py` with
`add_arguments(parser)` and `run(args) -> int`; modules are imported only when their command runs,
so `softgrasp --help` stays fast (pinocchio and fmpy are slow to import).

Every failure a user can act on ends in one line ``softgrasp <command>: error: ...`` naming the
file and the field, exit code 2, nothing written: bad options (argparse), :class:`SoftGraspError`,
and failed file operations (a full disk, a read-only or missing folder). An interrupt (Ctrl-C,
SIGINT, or SIGTERM, which is handled the same way) stops at once, cleans the temporary files and
exits 130. Anything else is a bug: one line and exit 70 (``SOFTGRASP_TRACEBACK=1`` shows the
traceback). Warnings are printed as one line each.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import warnings

from .errors import BuildError, InputError, SoftGraspError

#: command name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "contact": ("orchestrator.commands.contact", "single-contact indentation with the paper's foam (the default job)"),
    "build-fmus": ("orchestrator.commands.build_fmus", "build the FMI 3.0 FMUs of the Modelica library into fmus/"),
    "synth": ("orchestrator.commands.synth", "initial grasp synthesis (Algorithm 1): 3 contacts on a primitive or mesh, with quality metrics"),
    "pregrasp": ("orchestrator.commands.pregrasp", "hand pregrasp (Algorithm 2), arm IK and approach trajectory for 3 contacts"),
    "run": ("orchestrator.commands.run", "the whole pipeline of one scenario YAML (synthesis, pregrasp, arm, closing, lift check) into results/<name>/"),
    "identify": ("orchestrator.commands.identify", "fit the body law (neo_hookean, yeoh, hyperfoam; AIC) to compression tests (CSV/Excel) and write material.yaml"),
    "execute": ("orchestrator.commands.execute", "emulated execution: force-controlled closing to the planned thresholds, lift, carry, set down; robustness to E, mu, mass"),
    "batch": ("orchestrator.commands.batch", "many scenarios (files, dirs, globs; sweeps) in parallel, resumable, with a summary table"),
    "export-ssp": ("orchestrator.commands.export_ssp", "a run's body FMU with the parameters of its closing as an SSP 1.0 package for other tools"),
}

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_BUG = 70


class OneLineParser(argparse.ArgumentParser):
    """argparse with its errors as one line (``prog: error: ...``) and exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="softgrasp", description="softgrasp: grasp planning for 3D deformable objects with a Barrett hand on a 6-DOF arm (Modelica/FMI 3.0 co-simulation).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    text = str(message).strip().replace("\n", " ")
    print(f"softgrasp: warning: {text}", file=file or sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            print(f"softgrasp: error: unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}", file=sys.stderr)
            return EXIT_USAGE
        parser.print_help()
        return 0
    name, rest = argv[0], argv[1:]
    module = importlib.import_module(COMMANDS[name][0])
    cmd_parser = OneLineParser(prog=f"softgrasp {name}", description=COMMANDS[name][1])
    module.add_arguments(cmd_parser)
    try:
        args = cmd_parser.parse_args(rest)
    except SystemExit as exc:
        return int(exc.code or 0)
    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt) if _main_thread() else None
    warnings.showwarning = _one_line_warning
    try:
        from .files import clean_stale_scratch

        clean_stale_scratch()  # scratch folders of processes that died (kill -9)
        return int(module.run(args) or 0)
    except BuildError as exc:  # the compiler's own output is kept as it is
        print(f"softgrasp {name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except InputError as exc:
        print(f"softgrasp {name}: error: {_one_line(_as_option(exc, module))}", file=sys.stderr)
        return EXIT_USAGE
    except SoftGraspError as exc:
        print(f"softgrasp {name}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"softgrasp {name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        from .files import describe_os_error

        print(f"softgrasp {name}: error: {describe_os_error(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print(f"softgrasp {name}: error: out of memory", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # a bug: one line, the traceback on request
        if os.environ.get("SOFTGRASP_TRACEBACK"):
            raise
        print(f"softgrasp {name}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              "(a bug: please report it; SOFTGRASP_TRACEBACK=1 shows the traceback)", file=sys.stderr)
        return EXIT_BUG
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _as_option(exc: InputError, module) -> InputError:
    """The error with its field shown as the command's option when the field is a library argument
    the command sets from an option (its ``OPTION_OF_FIELD``: ``jobs`` -> ``--jobs``). Fields of
    files (a scenario's dotted fields) stay."""
    if exc.source is not None or not exc.field:
        return exc
    head, _, rest = exc.field.partition(".")
    mapped = getattr(module, "OPTION_OF_FIELD", {}).get(head)
    if mapped is None:
        return exc
    return exc.with_context(field=mapped + (f" {rest}" if rest else ""))


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
