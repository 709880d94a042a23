"""The ``stewartsim`` command line: build the FMUs, run a system, reproduce the paper.

Each subcommand is one function registered with :func:`subcommand`, which names it,
declares its arguments and examples; :func:`main` builds the parser from the registry
and dispatches. Adding ``diagnose`` or ``tune`` is one more decorated function::

    @subcommand("tune", help="fit controller gains", arguments=[arg("system")])
    def _tune(args) -> int:
        ...
        return 0

Handlers return the exit status: 0 done, 1 the run failed (an FMU error; what was
recorded is saved), 2 bad input (a system, scenario or option that does not check).
Times on the command line are in s, values SI.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

__all__ = ["Subcommand", "subcommand", "arg", "build_parser", "main"]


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


EXAMPLES = """\
examples:
  stewartsim build                                  # every FMU into fmus/fmi2 and fmus/fmi3
  stewartsim run systems/kinematics_loop --stop-time 5
  stewartsim run systems/tank_simulator --record 'fk.pose.*' 'servo.actuator[*].position' \\
      --output results/tank/run.csv
  stewartsim run systems/fk_alone --scenario measured.csv --interpolation hold
  stewartsim reproduce                              # the paper's closed-loop study
"""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one sub-parser per registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="stewartsim",
        description="FMI co-simulation of Stewart motion platforms: build the component "
                    "FMUs, run systems described as SSP files, reproduce the paper's study.",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for cmd in _COMMANDS.values():
        doc = (cmd.handler.__doc__ or cmd.help).strip()
        p = sub.add_parser(cmd.name, help=cmd.help, description=doc,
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
    """Parse ``argv`` (default ``sys.argv[1:]``) and run the subcommand; returns the exit status."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if not args.command:
        parser.print_help(sys.stderr)
        return 2
    cmd = _COMMANDS[args.command]
    if cmd.passthrough:
        args.rest = extra + list(args.rest)
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return cmd.handler(args)


# ---- build ------------------------------------------------------------------------------
@subcommand("build", help="generate, compile and package the component FMUs",
            passthrough=True, examples="""
                stewartsim build
                stewartsim build InverseKinematics ForwardKinematics -j 4
                stewartsim build --help""")
def _build(args) -> int:
    """Build the FMUs (stewartsim.fmubuild); every argument goes to it."""
    from . import fmubuild
    return fmubuild.main(args.rest)


# ---- run --------------------------------------------------------------------------------
def _error(message: str) -> int:
    print(f"stewartsim: error: {message}", file=sys.stderr)
    return 2


@subcommand("run", help="simulate a system (SSP) and write the results as CSV + JSON",
            arguments=[
                arg("system", help="system folder with SystemStructure.ssd, an .ssd or an .ssp"),
                arg("--scenario", metavar="CSV",
                    help="drive unconnected inputs from a CSV: a 'time' column (s) and "
                         "columns named component.variable (SI)"),
                arg("--interpolation", choices=["linear", "hold"], default="linear",
                    help="between scenario samples (default: linear)"),
                arg("--start-time", type=float, metavar="T0",
                    help="s (default: the system's startTime)"),
                arg("--stop-time", type=float, metavar="T",
                    help="s (default: the system's stopTime, else the scenario's end)"),
                arg("--step", type=float, metavar="H",
                    help="base communication step, s (default: the system's baseStepSize)"),
                arg("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel",
                    help="gauss-seidel: data-flow order, exact for algebraic chains; "
                         "jacobi: all from the previous values, as libcosim (default: "
                         "gauss-seidel)"),
                arg("--record", nargs="+", metavar="VAR",
                    help="component.variable to record; shell patterns allowed "
                         "('fk.pose.*'); default: every output"),
                arg("--interval", type=int, default=1, metavar="N",
                    help="record every N base steps (default: 1)"),
                arg("--output", "-o", type=Path, metavar="FILE",
                    help="CSV to write, side file FILE.json (default: "
                         "results/<system>/run.csv)"),
                arg("--parameters", metavar="SSV",
                    help="an .ssv of parameter values named component.variable, applied "
                         "on top of the system's"),
                arg("--fmi-version", type=int, choices=[2, 3],
                    help="use the FMI 3 (or 2) build of the repository's FMUs"),
                arg("--quiet", "-q", action="store_true",
                    help="no progress bar and no summary"),
            ],
            examples="""
                stewartsim run systems/kinematics_loop --stop-time 5 --step 0.001
                stewartsim run systems/tank_simulator --algorithm jacobi --record 'fk.pose.*'
                stewartsim run systems/tank_simulator --parameters no_compensation.ssv -o off.csv
                stewartsim run my_system.ssp --scenario measured.csv --interpolation hold""")
def _run(args) -> int:
    """Simulate a system described as SSP and write what was recorded.

    The CSV has a 'time' column (s) and one column per recorded variable (SI); the
    JSON side file names the system, the algorithm and step, every parameter applied
    and the SHA-256 of every FMU. Both are written atomically. If an FMU fails, what
    was recorded up to the failure is written with "complete": false and the error,
    and the exit status is 1.
    """
    from .execution import Execution
    from .observer import Recorder, write_results
    from .scenario import Scenario
    from .slave import SlaveError
    from .ssp import SystemFileError, load_system
    from .validation import SystemValidationError

    try:
        system = load_system(args.system, parameters=args.parameters,
                             fmi_version=args.fmi_version)
        if args.start_time is not None:
            system.start_time = args.start_time
        ex = Execution(system, step_size=args.step, algorithm=args.algorithm)
        scenario = None
        if args.scenario:
            scenario = Scenario.from_csv(args.scenario, interpolation=args.interpolation)
            ex.set_scenario(scenario)
        stop = args.stop_time
        if stop is None:
            stop = system.stop_time if system.stop_time is not None else \
                (scenario.end_time if scenario else None)
        if stop is None:
            return _error(f"system {system.name!r} has no stopTime; give --stop-time")
        rec = ex.add_observer(Recorder(args.record or ex.output_names(), interval=args.interval))
        ex.setup(stop_time=stop)
    except (SystemFileError, SystemValidationError, ValueError, FileNotFoundError) as exc:
        return _error(str(exc))
    except SlaveError as exc:
        return _error(f"could not set up the system: {exc}")
    output = args.output or Path("results") / system.name / "run.csv"
    if not args.quiet:
        order = " -> ".join(ex.order)
        print(f"{system.name}: {order}; {ex.algorithm.name}, step {ex.step_size:g} s, "
              f"to {stop:g} s", file=sys.stderr)
        if ex.feedback:
            print(f"  feedback, one step late: {', '.join(ex.feedback)}", file=sys.stderr)
    bar = _progress(stop - ex.start_time, args.quiet)
    done = [ex.start_time]

    def progress(execution) -> None:
        if bar is not None:
            bar.update(execution.time - done[0])
            done[0] = execution.time

    status, error = 0, None
    t0 = time.perf_counter()
    try:
        total = round((stop - ex.start_time) / ex.step_size)
        ex.run(stop, callback=progress, callback_every=max(1, min(5000, total // 200 or 1)))
    except SlaveError as exc:
        status, error = 1, str(exc)
    except KeyboardInterrupt:
        status, error = 130, "interrupted"
    finally:
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
        meta = ex.metadata()
        ex.close()
    csv_path, json_path = write_results(output, rec, meta, complete=status == 0, error=error)
    if error:
        print(f"stewartsim: run failed: {error}", file=sys.stderr)
        print(f"  kept what was recorded up to {ex.time:g} s: {csv_path} ({len(rec)} rows), "
              f"{json_path}", file=sys.stderr)
        return status
    if not args.quiet:
        simulated = ex.time - ex.start_time
        rtf = simulated / wall if wall > 0 else float("inf")
        print(f"wrote {csv_path} ({len(rec)} rows x {len(rec.names)} variables) and "
              f"{json_path.name}; {simulated:g} s simulated in {wall:.2f} s "
              f"({rtf:.0f}x real time)", file=sys.stderr)
    return 0


def _progress(total: float, quiet: bool):
    """A tqdm bar on stderr counting simulated seconds, or None (quiet or not a terminal)."""
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, unit="s", unit_scale=False, file=sys.stderr, leave=False,
                bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")


# ---- diagnose ---------------------------------------------------------------------------
@subcommand("diagnose", help="hold a system against measured data: find the residual, trace it "
                             "to the effects the model lacks, report before and after",
            passthrough=True, examples="""
                stewartsim diagnose emps ../shared/data/emps/DATA_EMPS.mat
                stewartsim diagnose systems/emps measured.csv --map systems/emps/emps.map.toml
                stewartsim diagnose --help""")
def _diagnose(args) -> int:
    """Run stewartsim.diagnose on a system and a record; writes results/<system>/."""
    from . import diagnose
    return diagnose.main(list(args.rest))


# ---- tune -------------------------------------------------------------------------------
@subcommand("tune", help="design servo gains for a SPEC on the linear loop, verify them in "
                         "the co-simulation",
            arguments=[
                arg("system", help="system folder with SystemStructure.ssd, an .ssd or an .ssp"),
                arg("--spec", required=True, metavar="SPEC",
                    help="TOML: goals, test signals, search bounds (see systems/*/tune.toml)"),
                arg("--output", "-o", type=Path, metavar="DIR",
                    help="report folder (default: results/tuning/<system>)"),
                arg("--quiet", "-q", action="store_true", help="no progress lines"),
            ],
            examples="""
                stewartsim tune systems/emps --spec systems/emps/tune.toml
                stewartsim tune systems/tank_simulator --spec systems/tank_simulator/tune.toml
                stewartsim run systems/emps --parameters results/tuning/emps/emps_tuned.ssv""")
def _tune(args) -> int:
    """Tune the gains of a system's MotionController / ActuatorServo loop (stewartsim.tune).

    Writes plots, report.md (predicted against co-simulated metrics), the tuned gains as
    an .ssv for `stewartsim run --parameters` and tuning.json. Exit status 3: the SPEC
    is infeasible within the bounds (the goal that cannot be met is named; no gains
    are written); 1: a run failed or the co-simulation contradicts the model.
    """
    from . import tune
    return tune.main(args.system, args.spec, args.output, quiet=args.quiet)


# ---- reproduce --------------------------------------------------------------------------
@subcommand("reproduce", help="the Tank Simulator study of paper 000 into results/tank_simulator/",
            passthrough=True, examples="""
                stewartsim reproduce                       # full study (about a minute)
                stewartsim reproduce --quick --output /tmp/r
                stewartsim reproduce --help""")
def _reproduce(args) -> int:
    """Run the Tank Simulator study of paper 000 and write results/tank_simulator/."""
    from . import reproduce
    return reproduce.main(list(getattr(args, "rest", None) or []))


if __name__ == "__main__":
    sys.exit(main())
