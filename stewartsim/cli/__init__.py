"""The ``stewartsim`` command line: one module per subcommand on one registry.

Each subcommand is a module of this package (:data:`COMMANDS` lists them in the order
``--help`` shows them) whose handler is registered with :func:`subcommand`, which names
it and declares its arguments and examples; :func:`main` builds the parser from the
registry and dispatches. A new job is one more module with one decorated function::

    @subcommand("tune", help="fit controller gains", arguments=[arg("system")])
    def _tune(args) -> int:
        ...
        return 0

Exit status, one table for every subcommand (README, "Exit status"): 0 done, 1 a run
failed (an FMU error; what was recorded is saved), 2 bad input (a system, record, MAP,
SPEC or option that does not check), 3 an infeasible SPEC. A handler returns 0 or raises;
:func:`main` turns the exception into the status through
:func:`stewartsim.errors.exit_status` and prints ``stewartsim <command>: error: ...``.
Times on the command line are in s, values SI.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import os
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from stewartsim.errors import EXIT_BAD_INPUT, InputError, exit_status
from stewartsim.paths import RESULTS, SYSTEMS

__all__ = ["Subcommand", "subcommand", "arg", "build_parser", "main", "COMMANDS",
           "resolve_system", "system_name", "default_output", "output_folder",
           "progress_bar"]

#: the subcommand modules, in the order of ``stewartsim --help``
COMMANDS = ("build", "run", "reproduce", "diagnose", "tune", "rsps_report", "bench", "compare", "cueing", "sweep", "validate", "record")


@dataclass
class Subcommand:
    """One registered subcommand."""

    name: str
    help: str
    handler: Callable[[argparse.Namespace], int]
    arguments: list[tuple[tuple, dict]] = field(default_factory=list)
    examples: str = ""
    passthrough: bool = False


_COMMANDS: dict[str, Subcommand] = {}


def arg(*names: str, **kwargs) -> tuple[tuple, dict]:
    """An argument of a subcommand, as for ``ArgumentParser.add_argument``."""
    return names, kwargs


def subcommand(name: str, help: str, arguments=(), examples: str = "",
               passthrough: bool = False):
    """Register the decorated ``handler(args) -> int`` as subcommand ``name``.

    ``passthrough`` hands every argument after the name to the handler unparsed
    (``args.rest``), for subcommands that own a parser of their own.
    """
    def register(handler):
        _COMMANDS[name] = Subcommand(name, help, handler, list(arguments),
                                     textwrap.dedent(examples).strip(), passthrough)
        return handler
    return register


def _load_commands() -> dict[str, Subcommand]:
    for module in COMMANDS:
        importlib.import_module(f"{__name__}.{module}")
    return _COMMANDS


def resolve_system(system: str | Path, where: str = "the command line") -> Path:
    """A system given as a folder, an .ssd or .ssp file, or a name under systems/.

    Raises :class:`~stewartsim.errors.InputError` naming the value, where it came from
    and the systems that exist.
    """
    p = Path(system)
    if p.exists():
        return p
    named = SYSTEMS / str(system)
    if named.exists():
        return named
    known = sorted(d.name for d in SYSTEMS.iterdir() if d.is_dir()) if SYSTEMS.is_dir() else []
    raise InputError(f"system {str(system)!r} (from {where}) is neither a path nor a name "
                     f"under {SYSTEMS}; systems: {', '.join(known) or 'none'}")


def system_name(system: str | Path) -> str:
    """The name a system's results are filed under: its folder's (or file's stem's) name."""
    p = Path(system)
    if p.suffix in (".ssd", ".ssp"):
        return p.parent.name if p.name == "SystemStructure.ssd" else p.stem
    return p.resolve().name if p.exists() else p.name


def default_output(*parts: str) -> Path:
    """The default output folder of a job: ``results/<parts...>`` of the checkout (never
    relative to the current directory)."""
    return RESULTS.joinpath(*parts)


def output_folder(path: str | Path, option: str = "--output") -> Path:
    """Check a job's output folder before any work is done: create it, and raise
    :class:`~stewartsim.errors.InputError` naming ``option`` and the path when it is a file
    or cannot be written (so a long run never fails at its last step)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {p}: is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {p}: cannot create the folder ({exc.strerror})") from exc
    if not os.access(p, os.W_OK | os.X_OK):
        raise InputError(f"{option} {p}: the folder is not writable")
    return p


def progress_bar(total: float, quiet: bool, unit: str = "s"):
    """A tqdm bar on stderr counting ``total`` (simulated seconds by default), or None
    when quiet or stderr is not a terminal."""
    if quiet or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit=unit, unit_scale=False, file=sys.stderr, leave=False,
                bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} " + unit
                           + " [{elapsed}<{remaining}]")


EXAMPLES = """\
examples:
  stewartsim build                                  # every FMU into fmus/fmi2 and fmus/fmi3
  stewartsim run systems/kinematics_loop --stop-time 5
  stewartsim run systems/tank_simulator --record 'fk.pose.*' --output /tmp/tank.csv
  stewartsim reproduce                              # paper 000's closed-loop study
  stewartsim diagnose emps ../shared/data/emps/DATA_EMPS.mat
  stewartsim tune systems/emps --spec systems/emps/tune.toml
  stewartsim rsps-report                            # paper 001's 6-RSPS study
  stewartsim compare results/emps /tmp/emps         # same numbers as the committed report?

exit status (every command): 0 done, 1 a run failed, 2 bad input, 3 infeasible SPEC.
`stewartsim COMMAND --help` shows a job's options and examples.
"""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one sub-parser per registered subcommand."""
    commands = _load_commands()
    parser = argparse.ArgumentParser(
        prog="stewartsim",
        description="FMI co-simulation of Stewart motion platforms: build the component "
                    "FMUs, run systems described as SSP files, reproduce the papers' "
                    "studies, hold models against measured data, tune servo gains.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for cmd in commands.values():
        doc = (cmd.handler.__doc__ or cmd.help).strip()
        p = sub.add_parser(cmd.name, help=cmd.help, description=inspect.cleandoc(doc),
                           epilog=("examples:\n" + textwrap.indent(cmd.examples, "  "))
                           if cmd.examples else None,
                           formatter_class=argparse.RawDescriptionHelpFormatter,
                           add_help=not cmd.passthrough)
        if cmd.passthrough:
            p.add_argument("rest", nargs=argparse.REMAINDER)
        for names, kwargs in cmd.arguments:
            p.add_argument(*names, **kwargs)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and run the subcommand; returns the exit
    status (the table above). Argument errors exit with 2, as argparse does."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if not args.command:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    cmd = _COMMANDS[args.command]
    if cmd.passthrough:
        args.rest = extra + list(args.rest)
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return cmd.handler(args)
    except KeyboardInterrupt:
        print(f"stewartsim {cmd.name}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the one place errors become exit statuses
        status = exit_status(exc)
        if status == 1 and not getattr(exc, "exit_code", None):
            raise  # a bug, not a failed run: keep the traceback
        kind = {1: "run failed", 2: "error", 3: "infeasible"}.get(status, "error")
        print(f"stewartsim {cmd.name}: {kind}: {exc}", file=sys.stderr)
        return status


if __name__ == "__main__":
    sys.exit(main())
