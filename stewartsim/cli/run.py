"""``stewartsim run``: simulate a system (SSP) and write what was recorded as CSV + JSON."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from stewartsim.cli import arg, default_output, progress_bar, subcommand
from stewartsim.errors import InputError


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
                         "results/<system>/run.csv of the checkout)"),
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
    and the exit status is 1. An FMU that asks to terminate the simulation (FMI 3
    terminateSimulation or earlyReturn, FMI 2 fmi2Terminated after a Discard) ends the
    run the same way: the samples up to where the run ended, "complete": false, the
    side file's "terminated" naming the FMU, how it asked and the time, exit status 1.
    """
    from stewartsim.master.execution import Execution
    from stewartsim.master.observer import Recorder, ResultStream, check_output
    from stewartsim.master.scenario import Scenario
    from stewartsim.fmi.slave import SlaveError
    from stewartsim.system.ssp import load_system

    if args.output is not None:
        check_output(args.output)
    if args.interval is not None and args.interval < 1:
        raise InputError(f"--interval must be >= 1, got {args.interval}")
    if args.step is not None and not args.step > 0:
        raise InputError(f"--step must be > 0 s, got {args.step:g}")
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
            raise InputError(f"system {system.name!r} has no stopTime; give --stop-time")
        if stop < ex.start_time:
            raise InputError(f"stop time {stop:g} s is before the start time "
                             f"{ex.start_time:g} s")
        output = check_output(args.output or default_output(system.name, "run.csv"))
        rec = ex.add_observer(Recorder(args.record or ex.output_names(), interval=args.interval))
        ex.setup(stop_time=stop)
    except SlaveError as exc:
        raise InputError(f"could not set up the system: {exc}") from exc
    try:
        stream = ResultStream(output, rec, ex.metadata())
    except BaseException:
        ex.close()
        raise
    with stream:
        return _simulate(args, ex, rec, stream, stop, SlaveError)


def _simulate(args, ex, rec, stream, stop: float, slave_error: type) -> int:
    """Run the set-up execution ``ex`` to ``stop`` while ``stream`` writes ``rec``."""
    if not args.quiet:
        order = " -> ".join(ex.order)
        print(f"{ex.system.name}: {order}; {ex.algorithm.name}, step {ex.step_size:g} s, "
              f"to {stop:g} s", file=sys.stderr)
        if ex.feedback:
            print(f"  feedback, one step late: {', '.join(ex.feedback)}", file=sys.stderr)
    bar = progress_bar(stop - ex.start_time, args.quiet)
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
    except slave_error as exc:
        status, error = 1, str(exc)
    except KeyboardInterrupt:
        status, error = 130, "interrupted"
    finally:
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
        meta = ex.metadata()
        ex.close()
    csv_path, json_path = stream.finish(meta, complete=status == 0, error=error)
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
