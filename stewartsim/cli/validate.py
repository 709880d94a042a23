"""``stewartsim validate``: apply a fitted model (an .ssv) to a new record without refitting; nominal vs fitted errors."""

from __future__ import annotations

from pathlib import Path

from stewartsim.cli import arg, default_output, resolve_system, subcommand, system_name

__all__: list[str] = []

_ARGUMENTS = [
    arg("system", help="system folder, or a name under systems/ (e.g. emps)"),
    arg("data", help="measured record: CSV with a time column, or MATLAB .mat"),
    arg("--parameters", required=True, metavar="FITTED.ssv",
        help="SSP parameter values to apply (fitted.ssv that stewartsim diagnose writes)"),
    arg("--inputs", metavar="FITTED_INPUTS.json",
        help="input paths to apply (fitted_inputs.json that stewartsim diagnose writes when it finds one; "
             "default: that file beside FITTED.ssv, when there is one)"),
    arg("--map", dest="map_file", help="MAP file (default: <system>/<name>.map.toml)"),
    arg("--output", help="report folder (default: results/<system>/<record stem>/validation/ of the checkout)"),
    arg("--backend", default="fmu", help="fmu (default) or a backend the system's study provides (numpy for emps)"),
    arg("--effects", help="effects TOML instead of the system's (its initial, skip and study settings)"),
    arg("--skip", type=float, default=None, metavar="SECONDS", help="start of the record left out, s"),
    arg("--segment", metavar="START:STOP",
        help="only the record's rows with START <= time < STOP, s (either may be empty: 0:30, 30:)"),
]


def _command(args) -> str:
    from stewartsim.report.provenance import command_line

    argv = [args.system, args.data, "--parameters", args.parameters]
    for option, value in (("--inputs", args.inputs), ("--map", args.map_file), ("--output", args.output),
                          ("--effects", args.effects),
                          ("--skip", args.skip), ("--segment", args.segment)):
        if value is not None:
            argv += [option, str(value)]
    if args.backend != "fmu":
        argv += ["--backend", args.backend]
    return command_line("stewartsim validate", argv)


@subcommand("validate", help="apply a fitted model (an .ssv of parameter values) to a new record without "
                             "refitting: nominal vs fitted errors",
            arguments=_ARGUMENTS, examples="""
                stewartsim diagnose emps ../shared/data/emps/DATA_EMPS.mat --segment 0:12 --output /tmp/emps_fit
                stewartsim validate emps ../shared/data/emps/DATA_EMPS.mat --parameters /tmp/emps_fit/fitted.ssv --segment 12:""")
def _validate(args) -> int:
    """Apply a fitted model to a record it was not fitted on: run the nominal model and the
    model with the parameter values of FITTED.ssv (as `stewartsim diagnose` writes them
    beside its report) on the record's inputs, and report both models' errors on every
    compared signal (validation.md, validation.json, validation.png). Nothing is refitted.
    Input paths the diagnosis found (a record column fed to an additive input with a fitted
    gain and lag, in fitted_inputs.json beside FITTED.ssv, or --inputs) are applied from the
    new record's column of the same name.

    Exit status: 0 done, 1 a run failed, 2 bad input (system, record, MAP, parameter file,
    a parameter the model does not have).
    """
    from stewartsim.diagnosis.run import parse_segment
    from stewartsim.diagnosis.validate import validate_record

    system = resolve_system(args.system)
    output = Path(args.output) if args.output else default_output(system_name(system), Path(args.data).stem,
                                                                  "validation")
    val = validate_record(system, args.data, args.parameters, args.map_file, output=output, backend=args.backend,
                          effects=args.effects, skip=args.skip, segment=parse_segment(args.segment),
                          command=_command(args), inputs=args.inputs)
    for s in val.signals:
        print(f"{s.signal}: RMSE {s.rmse['nominal']:.4g} -> {s.rmse['fitted']:.4g} {s.unit} "
              f"({abs(100 * s.reduction):.1f} % {'lower' if s.reduction >= 0 else 'higher'}), fitted {s.rmse['fitted'] / max(s.noise_floor, 1e-300):.3g} x noise floor")
    for note in val.notes:
        print(note)
    print(f"report: {output / 'validation.md'} ({val.elapsed:.1f} s)")
    return 0
