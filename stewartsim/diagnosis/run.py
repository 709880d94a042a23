"""The diagnosis job: load a system, its record, MAP and effect library; diagnose; write the report.

:func:`run_diagnosis` is what ``stewartsim diagnose`` does. The system's
``effects.toml`` gives the library and may name a study extension
(:mod:`stewartsim.diagnosis.extension`) that adds a bench's own figures, report section
and simulator backends.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stewartsim.diagnosis.config import DiagnosisConfig, config_from_settings
from stewartsim.diagnosis.diagnose import diagnose
from stewartsim.diagnosis.effects import library_for_system, load_effects
from stewartsim.diagnosis.extension import DiagnosisContext, load_extension
from stewartsim.diagnosis.inputs import is_path_parameter
from stewartsim.diagnosis.report import write_report
from stewartsim.diagnosis.result import Diagnosis
from stewartsim.diagnosis.simulator import FmuSimulator
from stewartsim.errors import InputError
from stewartsim.paths import RESULTS, SYSTEMS, repo_relative

__all__ = ["BACKENDS", "system_dir", "default_map", "parse_segment", "cut", "unmapped_columns", "check_map_units",
           "write_fitted", "run_diagnosis"]

#: the backend every system has: the co-simulation master (a study may add others)
BACKENDS = ("fmu",)


def system_dir(system: str | Path) -> Path:
    """The folder of a system given as a folder, a file in it, or a name under systems/.

    Raises
    ------
    InputError
        Naming the value and the systems that exist.
    """
    p = Path(system)
    if not p.exists() and (SYSTEMS / str(system)).is_dir():
        p = SYSTEMS / str(system)
    if not p.exists():
        known = sorted(d.name for d in SYSTEMS.iterdir() if d.is_dir()) if SYSTEMS.is_dir() else []
        raise InputError(f"system {str(system)!r} not found (neither a folder nor one of systems/: "
                         f"{', '.join(known)})")
    return p if p.is_dir() else p.parent


def default_map(folder: Path) -> Path:
    """``<folder>/<name>.map.toml`` (or .json), else the only ``*.map.toml`` in the folder."""
    for cand in (folder / f"{folder.name}.map.toml", folder / f"{folder.name}.map.json"):
        if cand.exists():
            return cand
    maps = sorted(folder.glob("*.map.toml")) + sorted(folder.glob("*.map.json"))
    if len(maps) == 1:
        return maps[0]
    raise InputError(f"no MAP given and {folder} holds {len(maps)} *.map.toml files; pass --map")


def parse_segment(text: str | None) -> tuple[float | None, float | None] | None:
    """``"START:STOP"`` (s, either may be empty) as a pair, None for None.

    Examples
    --------
    >>> parse_segment("0:30"), parse_segment("30:"), parse_segment(None)
    ((0.0, 30.0), (30.0, None), None)
    """
    if text is None:
        return None
    start, sep, stop = str(text).partition(":")
    try:
        seg = (float(start) if start.strip() else None, float(stop) if stop.strip() else None)
    except ValueError:
        seg = None
    if not sep or seg is None or (None not in seg and not seg[0] < seg[1]):
        raise InputError(f"segment {text!r}: expected START:STOP in s with START < STOP (either may be empty)")
    return seg


def cut(meas, segment: tuple[float | None, float | None] | None):
    """The rows of `meas` with ``START <= time < STOP`` (s, the record's own time); all for None."""
    if segment is None:
        return meas
    start, stop = segment
    t = meas.time
    keep = np.nonzero((t >= (-np.inf if start is None else start)) & (t < (np.inf if stop is None else stop)))[0]
    if keep.size < 2:
        raise InputError(f"segment {start}:{stop} s holds {keep.size} samples of the record "
                         f"({t[0]:.6g} to {t[-1]:.6g} s)")
    return meas.rows(int(keep[0]), int(keep[-1]) + 1)


def unmapped_columns(meas, smap) -> list[str]:
    """The record's columns that no MAP entry uses (the time column aside)."""
    used = set(smap.columns) | {meas.time_column}
    return [c for c in meas.columns if c not in used]


def check_map_units(system, smap) -> None:
    """Refuse a MAP entry whose unit's dimension differs from the FMU variable's unit.

    A variable whose FMU declares no unit, or one the unit table does not know, is not
    checked; neither is an instance or variable the system lacks (the master names those).

    Raises
    ------
    InputError
        Naming the entry, the column's unit and the variable's unit (N into V).
    """
    from stewartsim.data.measurements import si_unit
    from stewartsim.fmi.model_description import model_description

    for section, bindings in (("inputs", smap.inputs), ("outputs", smap.outputs)):
        for b in bindings:
            comp, _, var = b.variable.partition(".")
            c = system.components.get(comp)
            if c is None or not Path(c.fmu).exists():
                continue
            v = model_description(c.fmu).variables.get(var)
            if v is None or not v.unit:
                continue
            try:
                want = si_unit(v.unit)
            except ValueError:
                continue
            if want != b.si_unit:
                raise InputError(f"MAP {smap.source}, [{section}] {b.variable!r}: column {b.column!r} is in "
                                 f"{b.unit!r} ({b.si_unit}), but the FMU variable {b.variable} is in {v.unit!r} "
                                 f"({want}); a {b.si_unit} signal cannot feed or be compared with a {want} one")


def _context(sdir: Path, data, mpath: Path, library, segment=None,
             unmapped_units: dict | None = None) -> tuple[DiagnosisContext, object]:
    """Load the record through the MAP and the system (cut to `segment`); the job's context and the signal map.

    `unmapped_units`, when given, is filled with the SI unit of each unmapped column (None
    where the record does not say).
    """
    from stewartsim.data.measurements import load_mapped
    from stewartsim.system.ssp import load_system

    meas, smap = load_mapped(data, mpath)
    meas = cut(meas, segment)
    measured = {b.variable: meas[b.column] for b in smap.outputs}
    initial = {}
    for par, var in dict(library.settings.get("initial", {})).items():
        col = next((b.column for b in smap.outputs if b.variable == var), None)
        if col is None:
            raise InputError(f"[diagnosis] initial: {par} = {var!r}, but the MAP compares no output {var!r}")
        initial[par] = float(meas[col][0])
    sysobj = load_system(sdir)
    check_map_units(sysobj, smap)
    values = {f"{c}.{k}": v for c, ps in sysobj.parameters().items() for k, v in ps.items()}
    ctx = DiagnosisContext(name=sysobj.name, system_dir=sdir, system=sysobj, parameters=values, time=meas.time,
                           inputs={b.variable: meas[b.column] for b in smap.inputs}, measured=measured,
                           initial=initial, library=library, data=str(data))
    ctx.unmapped = unmapped_columns(meas, smap)
    ctx.unmapped_values = {c: np.asarray(meas.columns[c], dtype=float) for c in ctx.unmapped}
    if unmapped_units is not None:
        unmapped_units.update({c: meas.units.get(c) for c in ctx.unmapped})
    return ctx, smap


def _simulator(ctx: DiagnosisContext, backend: str, extension):
    """The simulator of `backend`: the master for "fmu", else one the study extension provides."""
    if backend == "fmu":
        outs = list(ctx.measured)
        for key in ("position", "velocity"):
            v = ctx.library.settings.get(key)
            if v and v not in outs:
                outs.append(v)
        outs += [s for e in ctx.library for s in e.signals if s not in outs]  # what a staircase rounds
        return FmuSimulator(ctx.system_dir, ctx.inputs, outs, time=ctx.time, parameters=ctx.initial)
    if extension is not None and backend in extension.backends:
        return extension.simulator(backend)
    have = BACKENDS + (tuple(extension.backends) if extension is not None else ())
    raise InputError(f"backend {backend!r} is not available for system {ctx.name!r}; it has: {', '.join(have)}")


def run_diagnosis(system: str | Path, data: str | Path, map_file: str | Path | None = None, *,
                  output: str | Path | None = None, quick: bool = False, backend: str = "fmu",
                  workers: int | None = None, progress: bool = True, effects: str | Path | None = None,
                  config: DiagnosisConfig | None = None, command: str = "", skip: float | None = None,
                  segment: tuple[float | None, float | None] | None = None) -> Diagnosis:
    """Load, check, diagnose and write the report: what ``stewartsim diagnose`` does.

    Parameters
    ----------
    system : str or Path
        A folder with SystemStructure.ssd, or the name of one under systems/.
    data : str or Path
        CSV or .mat record.
    map_file : str or Path, optional
        Default ``<system>/<name>.map.toml``.
    output : str or Path, optional
        Default ``results/<system name>/`` of the checkout.
    quick : bool
        :meth:`DiagnosisConfig.quick`.
    backend : str
        "fmu" (the co-simulation master), or a backend the system's study extension
        provides.
    workers : int, optional
        Simulation processes; default the simulator's ``default_workers`` (2 for the
        master: one per core of the reference machine), else 1.
    effects : str or Path, optional
        An effects TOML; default the system's (:func:`stewartsim.diagnosis.effects.library_for_system`).
    config : DiagnosisConfig, optional
        Overrides `quick`, `skip` and the settings of the MAP and the library (else the
        library's ``[diagnosis]`` ``max_effects``, ``alpha``, ``min_improvement``, ``skip``
        and ``train_fraction`` apply, the MAP's train fraction winning).
    command : str
        The command line, written into the report.
    skip : float, optional
        Start of the record kept out of every residual, s (wins over the library's ``skip``).
    segment : (start, stop), optional
        Only the record's rows with ``start <= time < stop`` (s; None: open), :func:`cut`.

    Besides the report, ``fitted.ssv`` (SSP parameter values: the parameters the final model
    sets differently from the system, SI) is written into the output folder, for
    ``stewartsim validate``.

    Returns
    -------
    Diagnosis

    Raises
    ------
    InputError
        Bad system, record, MAP, effects file or backend.
    SimulationFailed
        The nominal run failed.
    """
    sdir = system_dir(system)
    mpath = Path(map_file) if map_file else default_map(sdir)
    library = library_for_system(sdir) if effects is None else load_effects(effects)
    column_units: dict = {}
    ctx, smap = _context(sdir, data, mpath, library, segment, column_units)
    if config is None:
        t = ctx.time
        dt = float((t[-1] - t[0]) / (t.size - 1))
        config = config_from_settings(library.settings, DiagnosisConfig.quick() if quick else DiagnosisConfig(),
                                      dt=dt, skip_s=skip)
        if smap.train_fraction:
            test = min(config.test_fraction, 0.5 * (1.0 - smap.train_fraction))
            config = config_from_settings({"train_fraction": smap.train_fraction, "test_fraction": test}, config)
    extension = load_extension(ctx)
    sim = _simulator(ctx, backend, extension)
    paths = _input_paths(ctx, sim, backend, smap, column_units, config.max_lag)
    if paths is not None and paths.simulator is not None:
        sim, library = paths.simulator, paths.library(library)
    metadata = dict(getattr(sim, "metadata", {}) or {})
    workers = workers or getattr(sim, "default_workers", 1)
    imports = _import_figures_behind()
    units = {b.variable: b.si_unit for b in smap.outputs}
    diag = diagnose(sim, ctx.measured, library, time=ctx.time,
                    inputs={**{_short(k): v for k, v in ctx.inputs.items()},
                            **{f"unmapped {c}": v for c, v in ctx.unmapped_values.items()}},
                    config=config, progress=progress,
                    system=ctx.name, extension=extension, metadata=metadata, units=units, workers=workers)
    if paths is not None:
        diag.input_paths = paths.describe()
        diag.notes.extend(paths.notes)
        found = [k for k in diag.final.values if is_path_parameter(k)] if diag.steps else []
        if found:
            diag.notes.append("the input paths found are signals, not FMU parameters: fitted.ssv leaves out "
                              + ", ".join(f"`{k}`" for k in found) + "; fitted_inputs.json holds them, and "
                              "`stewartsim validate` applies them")
    if ctx.unmapped:
        diag.notes.append("columns of the record that no MAP entry uses (not simulated, not compared; the "
                          "residual's cross-correlation with each and its rate is in the residual table as "
                          "`unmapped <column>`): " + ", ".join(f"`{c}`" for c in ctx.unmapped))
    if segment is not None:
        diag.notes.append(f"record cut to {ctx.time[0]:.6g} <= t <= {ctx.time[-1]:.6g} s (segment "
                          f"{'' if segment[0] is None else f'{segment[0]:g}'}:"
                          f"{'' if segment[1] is None else f'{segment[1]:g}'})")
    outdir = Path(output) if output else RESULTS / ctx.name
    if imports is not None:
        imports.join()      # the report needs them (and forks a figure's process: no import may be under way)
    write_fitted(diag, outdir / "fitted.ssv")
    _write_fitted_inputs(diag, outdir / "fitted_inputs.json")
    write_report(diag, outdir, command=command, units=units, data=repo_relative(data),
                 map_file=repo_relative(mpath), backend=backend, extension=extension)
    return diag


def _import_figures_behind():
    """Import the report's figure modules (matplotlib) and scikit-learn (seconds) on a thread while the diagnosis runs.

    The diagnosis mostly waits for simulations (in C or in the worker processes), so the
    imports cost no wall time there; the report finds them done (an import in progress is
    waited for by the import system's module locks). First the Ljung-Box statistic runs
    once on a few numbers: what it imports (statsmodels) is imported on this thread too,
    before scikit-learn. The diagnosis needs it at its first step, and the two imported at
    once on two threads can end in the import system's deadlock error (both import
    narwhals). Returns the thread (None when matplotlib is imported already).
    """
    import sys
    import threading

    if "matplotlib.figure" in sys.modules:
        return None

    def imports():
        try:
            from stewartsim.data.residuals import ljung_box

            ljung_box(np.arange(8.0) % 3, 2)   # its imports
            import matplotlib.backends.backend_agg  # noqa: F401
            import matplotlib.figure  # noqa: F401
            import sklearn.linear_model  # noqa: F401  (the data-driven terms)
        except Exception:       # the report's own import says what is wrong
            pass

    thread = threading.Thread(target=imports, daemon=True, name="report-imports")
    thread.start()
    return thread


def write_fitted(diag: Diagnosis, path: str | Path) -> Path:
    """``fitted.ssv``: the parameters the final model of `diag` sets differently from the system (SI)."""
    from stewartsim.system.ssp import write_ssv

    values = {k: v for k, v in (diag.steps[-1].values if diag.steps else {}).items() if not is_path_parameter(k)}
    return write_ssv({k: float(v) for k, v in sorted(values.items())}, path,
                     name=f"{diag.system} fitted: " + (" + ".join(diag.effects) or "no effect added"))


def _write_fitted_inputs(diag: Diagnosis, path: Path) -> None:
    """``fitted_inputs.json``: the final model's input paths (none: the file is removed, so an older
    one never passes for this diagnosis's)."""
    from stewartsim.diagnosis.inputs import fitted_paths, write_paths

    paths = fitted_paths(getattr(diag, "input_paths", []) or [], diag.final.values if diag.steps else {})
    if paths:
        write_paths(paths, path)
    elif path.exists():
        path.unlink()


def _input_paths(ctx: DiagnosisContext, sim, backend: str, smap, units: dict, max_lag: int):
    """The record's input-path candidates (:func:`stewartsim.diagnosis.inputs.input_paths`), or None."""
    from stewartsim.diagnosis.inputs import input_paths

    def make(inputs):
        return FmuSimulator(ctx.system_dir, inputs, list(sim.outputs), time=ctx.time, parameters=ctx.initial)

    used = [b.variable for b in list(smap.inputs) + list(smap.outputs)]
    return input_paths(sim, ctx.system, ctx.unmapped_values, units, ctx.time, make=make if backend == "fmu" else None,
                       inputs=ctx.inputs, used=used, max_lag=max_lag)


def _short(name: str) -> str:
    return name.split(".", 1)[1] if "." in name else name
