"""Validation: a fitted model (an .ssv of parameter values) held against a new record without refitting.

:func:`validate_record` is what ``stewartsim validate`` does: it loads the system, the
record through its MAP (cut to a segment if asked) and the parameter values that
``stewartsim diagnose`` wrote (``fitted.ssv``), runs the nominal and the fitted model on
the record's inputs, and reports both models' errors on every compared signal
(``validation.md``, ``validation.json``, ``validation.png``). Nothing is fitted: the figures
are what the fitted model predicts on data it never saw.

SI inside; the markdown shows display units (:mod:`stewartsim.report.units`).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stewartsim.data.residuals import fit_percent, ljung_box, relative_error, rmse
from stewartsim.diagnosis.acceptance import noise_floor, start_transient
from stewartsim.errors import InputError

__all__ = ["SignalValidation", "Validation", "read_parameters", "validate_record", "write_validation"]


@dataclass
class SignalValidation:
    """One compared signal under the nominal and the fitted model (after the skip).

    Attributes
    ----------
    signal : str
    unit : str
        SI unit.
    noise_floor : float
        Of the measured signal (:func:`~stewartsim.diagnosis.acceptance.noise_floor`), SI.
    rmse : dict of str -> float
        "nominal", "fitted" -> RMSE, SI.
    relative_error : dict of str -> float
        -> ``100 ||y - yhat|| / ||y||``, %.
    fit : dict of str -> float
        -> fit %, ``100 (1 - ||y - yhat|| / ||y - mean y||)``.
    ljung_box_p : dict of str -> float
        -> Ljung-Box p of the residual.
    """

    signal: str
    unit: str
    noise_floor: float
    rmse: dict = field(default_factory=dict)
    relative_error: dict = field(default_factory=dict)
    fit: dict = field(default_factory=dict)
    ljung_box_p: dict = field(default_factory=dict)

    @property
    def reduction(self) -> float:
        """``1 - RMSE_fitted / RMSE_nominal`` (NaN when the nominal RMSE is 0)."""
        n = self.rmse.get("nominal", 0.0)
        return 1.0 - self.rmse["fitted"] / n if n > 0 else float("nan")


@dataclass
class Validation:
    """A fitted model's errors on a record (see :func:`validate_record`).

    Attributes
    ----------
    system : str
    parameters : dict of str -> float
        The applied values, SI.
    signals : list of SignalValidation
    time : ndarray, s
    measured, nominal_outputs, fitted_outputs : dict of str -> ndarray
    skip : int
        Samples at the start left out of every figure.
    unmapped : list of str
        Record columns no MAP entry uses.
    elapsed : float, s
    notes : list of str
        Warnings (a start transient of the fitted model's residual).
    """

    system: str
    parameters: dict
    signals: list
    time: np.ndarray
    measured: dict
    nominal_outputs: dict
    fitted_outputs: dict
    skip: int = 0
    unmapped: list = field(default_factory=list)
    elapsed: float = 0.0
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready summary (no arrays)."""
        return {"system": self.system, "parameters": dict(self.parameters), "samples": int(self.time.size),
                "t_start": float(self.time[0]), "t_stop": float(self.time[-1]), "skip": self.skip,
                "unmapped_columns": list(self.unmapped), "elapsed_s": self.elapsed, "notes": list(self.notes),
                "signals": [{"signal": s.signal, "unit": s.unit, "noise_floor": s.noise_floor, "rmse": s.rmse,
                             "relative_error": s.relative_error, "fit": s.fit, "ljung_box_p": s.ljung_box_p,
                             "rmse_reduction": s.reduction} for s in self.signals]}


def read_parameters(path: str | Path) -> dict[str, float]:
    """``{instance.parameter: value}`` of an .ssv file (as ``diagnose`` writes ``fitted.ssv``).

    Raises
    ------
    InputError
        A missing or unreadable file, or a value that is not a number.
    """
    from stewartsim.system.ssp import read_ssv

    path = Path(path)
    if not path.exists():
        raise InputError(f"parameter file {path} does not exist")
    try:
        params = read_ssv(path)
    except Exception as exc:  # SystemFileError and XML errors: a bad input file
        raise InputError(f"parameter file {path}: {exc}") from None
    out = {}
    for p in params:
        if isinstance(p.value, bool) or not isinstance(p.value, (int, float)):
            raise InputError(f"parameter file {path}: {p.name} = {p.value!r} is not a number")
        out[p.name] = float(p.value)
    return out


def _signal(name: str, unit: str, y, nominal, fitted, a: int) -> SignalValidation:
    sv = SignalValidation(signal=name, unit=unit, noise_floor=noise_floor(y[a:]))
    for key, yhat in (("nominal", nominal), ("fitted", fitted)):
        yy, hh = y[a:], yhat[a:]
        with np.errstate(all="ignore"):
            sv.rmse[key] = rmse(yy, hh)
            sv.relative_error[key] = relative_error(yy, hh) if np.any(yy != 0) else float("nan")
            sv.fit[key] = fit_percent(yy, hh) if np.ptp(yy) > 0 else float("nan")
        sv.ljung_box_p[key] = ljung_box(yy - hh, None).pvalue
    return sv


def _with_paths(ctx, sim, inputs_file, values: dict):
    """`sim` with the input paths of `inputs_file` (``fitted_inputs.json``) fed from the record's
    columns; their gains and lags go into `values`. InputError naming a column the record lacks."""
    from stewartsim.diagnosis.inputs import InputPathSimulator, read_paths
    from stewartsim.diagnosis.simulator import FmuSimulator

    paths = read_paths(inputs_file)
    if not paths:
        return sim
    missing = sorted({p.column for p, _, _ in paths if p.column not in ctx.unmapped_values})
    if missing:
        raise InputError(f"input-path file {inputs_file} feeds column(s) {', '.join(missing)}, which the record "
                         f"does not have beside its mapped ones (it has: {', '.join(ctx.unmapped) or 'none'})")
    driven_inputs = {k: np.asarray(v, dtype=float) for k, v in ctx.inputs.items()}
    driven_inputs.update({p.target: np.zeros(ctx.time.size) for p, _, _ in paths})
    driven = FmuSimulator(ctx.system_dir, driven_inputs, list(sim.outputs), time=ctx.time, parameters=ctx.initial)
    for p, gain, lag in paths:
        values[p.gain_parameter], values[p.lag_parameter] = gain, lag
    return InputPathSimulator(sim, driven, [p for p, _, _ in paths], ctx.unmapped_values, ctx.time)


def validate_record(system, data, parameters, map_file=None, *, output=None, backend: str = "fmu",
                    effects=None, skip: float | None = None, segment=None, command: str = "",
                    inputs=None) -> Validation:
    """Run the nominal and the fitted model on a record and report both models' errors.

    Parameters
    ----------
    system : str or Path
        A folder with SystemStructure.ssd, or the name of one under systems/.
    data : str or Path
        CSV or .mat record.
    parameters : str or Path
        An .ssv of ``instance.parameter`` values (``fitted.ssv`` of ``stewartsim diagnose``).
    map_file : str or Path, optional
        Default ``<system>/<name>.map.toml``.
    output : str or Path, optional
        Report folder; None writes nothing.
    backend : str
        "fmu" or a backend of the system's study extension.
    effects : str or Path, optional
        Effects TOML (for its ``[diagnosis]`` ``initial``, ``skip`` and ``study``); default the system's.
    skip : float, optional
        Start left out of every figure, s (default the effects file's ``skip``, else 0).
    segment : (start, stop), optional
        Only the record's rows with ``start <= time < stop``, s.
    command : str
        Written into the report.
    inputs : str or Path, optional
        The fitted input paths (``fitted_inputs.json`` of ``stewartsim diagnose``), fed from
        the record's columns of the same names; default the file of that name beside
        `parameters` when there is one. Needs the fmu backend.

    Raises
    ------
    InputError
        Bad input, or a parameter the model does not have (named).
    SimulationFailed
        A run failed.
    """
    from stewartsim.diagnosis.effects import library_for_system, load_effects
    from stewartsim.diagnosis.extension import load_extension
    from stewartsim.diagnosis.run import _context, _simulator, default_map, system_dir

    start = _time.perf_counter()
    sdir = system_dir(system)
    mpath = Path(map_file) if map_file else default_map(sdir)
    library = library_for_system(sdir) if effects is None else load_effects(effects)
    values = read_parameters(parameters)
    ctx, smap = _context(sdir, data, mpath, library, segment)
    sim = _simulator(ctx, backend, load_extension(ctx))
    beside = Path(parameters).with_name("fitted_inputs.json")
    inputs = Path(inputs) if inputs is not None else beside if beside.exists() else None
    if inputs is not None:
        if backend != "fmu":
            raise InputError(f"input paths ({inputs}) need the fmu backend, not {backend!r}")
        if not inputs.exists():
            raise InputError(f"input-path file {inputs} does not exist")
        sim = _with_paths(ctx, sim, inputs, values)
    unknown = [k for k in values if not sim.supports(k)]
    if unknown:
        raise InputError(f"parameter file {parameters}: the model of {ctx.name!r} has no parameter "
                         f"{', '.join(unknown)}")
    t = ctx.time
    skip_s = skip if skip is not None else float(library.settings.get("skip") or 0.0)
    a = int(round(skip_s / float((t[-1] - t[0]) / (t.size - 1))))
    if t.size - a < 50:
        raise InputError(f"{t.size} samples with {a} skipped leave fewer than 50 to validate on")
    nominal, fitted = sim.simulate({}), sim.simulate(values)
    units = {b.variable: b.si_unit for b in smap.outputs}
    signals = [_signal(s, units.get(s, ""), np.asarray(y, float), nominal[s], fitted[s], a)
               for s, y in ctx.measured.items()]
    val = Validation(system=ctx.name, parameters=values, signals=signals, time=t, measured=dict(ctx.measured),
                     nominal_outputs={s: nominal[s] for s in ctx.measured},
                     fitted_outputs={s: fitted[s] for s in ctx.measured}, skip=a, unmapped=list(ctx.unmapped),
                     elapsed=_time.perf_counter() - start)
    note = start_transient(val.measured, val.fitted_outputs, {s.signal: s.noise_floor for s in signals},
                           float((t[-1] - t[0]) / (t.size - 1)), a)
    if note:
        val.notes.append(note)
    if output is not None:
        write_validation(val, output, command=command, data=str(data), parameters=str(parameters),
                         map_file=str(mpath), backend=backend)
    return val


def write_validation(val: Validation, outdir, *, command: str = "", data: str = "", parameters: str = "",
                     map_file: str = "", backend: str = "") -> dict[str, Path]:
    """Write ``validation.md``, ``validation.json`` and ``validation.png`` into `outdir`."""
    from stewartsim.files import write_json, write_text
    from stewartsim.report.figures import new_figure, save_figure
    from stewartsim.report.markdown import fmt, heading, image, table
    from stewartsim.report.provenance import relative
    from stewartsim.report.units import display
    from stewartsim.diagnosis.report import envelope

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    data, parameters, map_file = (relative(p) if p else "" for p in (data, parameters, map_file))
    doc = val.to_dict()
    doc.update({"command": command, "data": data, "parameters_file": parameters, "map": map_file, "backend": backend})
    write_json(outdir / "validation.json", doc)

    def disp(s: SignalValidation, v: float) -> str:
        value, du = display(v, s.unit)
        return f"{fmt(value)} {du}".strip()

    t = val.time
    L = heading(f"Validation of `{val.system}` on a record it was not fitted on", level=1)
    L.append(f"Made by `{command or 'stewartsim.diagnosis.validate.validate_record'}` in {val.elapsed:.1f} s. "
             f"Backend: {backend}.")
    L.append(f"Data: `{data}` ({t.size} samples, {t[0]:.6g} to {t[-1]:.6g} s; the first {val.skip} left out); "
             f"map: `{map_file}`; parameters: `{parameters}` (applied as they are: nothing is refitted).\n")
    L += heading("Applied parameters") + table(["parameter", "value (SI)"],
                                               [[k, fmt(v, 6)] for k, v in val.parameters.items()] or [["(none)", ""]])
    L.append("")
    L += heading("Errors, nominal -> fitted")
    rows = [[s.signal, f"{disp(s, s.rmse['nominal'])} -> {disp(s, s.rmse['fitted'])}",
             f"{fmt(s.relative_error['nominal'])} -> {fmt(s.relative_error['fitted'])}",
             f"{fmt(s.fit['nominal'])} -> {fmt(s.fit['fitted'])}",
             f"{fmt(s.ljung_box_p['nominal'], 2)} -> {fmt(s.ljung_box_p['fitted'], 2)}", disp(s, s.noise_floor),
             f"{fmt(s.rmse['fitted'] / s.noise_floor if s.noise_floor > 0 else None, 3)}",
             f"{100 * s.reduction:.1f} %"] for s in val.signals]
    L += table(["signal", "RMSE", "relative error [%]", "fit [%]", "Ljung-Box p", "noise floor",
                "fitted RMSE / floor", "RMSE reduction"], rows) + [""]
    L += [f"* {n}" for n in val.notes] + ([""] if val.notes else [])
    if val.unmapped:
        L.append("Columns of the record that no MAP entry uses: " + ", ".join(f"`{c}`" for c in val.unmapped) + ".\n")
    fig, axes = new_figure(len(val.signals), 1, width=10, height=2.4 * len(val.signals), sharex=True, squeeze=False)
    for ax, s in zip(axes[:, 0], val.signals):
        sc, du = display(1.0, s.unit)
        y = val.measured[s.signal]
        ax.plot(*envelope(t, sc * (y - val.nominal_outputs[s.signal])), lw=0.6, color="tab:red", label="nominal")
        ax.plot(*envelope(t, sc * (y - val.fitted_outputs[s.signal])), lw=0.6, color="tab:blue", label="fitted")
        ax.axvspan(t[0], t[val.skip], color="0.92", zorder=-1)
        ax.set_ylabel(f"{s.signal} residual [{du}]", fontsize=7)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    save_figure(fig, outdir / "validation.png")
    L += image("validation.png", "residual of the nominal and the fitted model")
    write_text(outdir / "validation.md", "\n".join(L) + "\n")
    return {"markdown": outdir / "validation.md", "json": outdir / "validation.json", "plot": outdir / "validation.png"}
