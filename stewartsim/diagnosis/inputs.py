"""Input paths: a record column that no MAP entry uses, added with a fitted gain and lag at an additive input.

A record may hold a signal that enters the loop although the MAP does not say so (an
excitation added to a drive, a force applied to one leg). The nominal model lacks it, and the
residual follows it: the residual's cross-correlation with the column and with its rate is
in the report (``unmapped <column>``). An *input-path effect* models it::

    target(t) = gain * column(t - lag)

at an *additive input* of a component: an FMU input named ``disturbance[i].<what>`` that no
connection and no MAP entry feeds and that defaults to 0, where every output is the nominal
one bit for bit (the ActuatorServo's ``disturbance[i].force``, N, and the MotionController's
``disturbance[i].drive``, V). Only the legs ``i`` the system uses are candidates (an index
that some connection, MAP entry or compared output of the same instance carries), and only
targets that move the compared outputs at all (one probe run each, :func:`input_paths`).

Every (column, target) pair gives two effects of the library: the gain (unit: the target's
per the column's, e.g. ``V/V`` or ``N/V``; a gain near 1000 or 0.001 says the column is
labelled in the wrong unit) and its lag (s, continuous: the column is interpolated linearly
between samples; a refinement, tier 2, that requires the gain). They are screened, fitted in
closed loop (the gain and the lag are parameters of the simulation), accepted and reported
like any other effect. :class:`InputPathSimulator` makes them parameters: it wraps a
simulator driven by named inputs (:class:`~stewartsim.diagnosis.simulator.FmuSimulator`),
takes the pseudo-parameters ``<target>@<column>:gain`` and ``:lag`` and feeds the column to
the target; with every gain 0 it runs the wrapped simulator unchanged.

SI inside; a column is in SI when the record names its unit, else as written.

Example
-------
>>> p = InputPath("d", "controller.disturbance[1].drive", "V", "V")
>>> p.gain_parameter, p.gain_unit, p.gain_effect
('controller.disturbance[1].drive@d:gain', 'V/V', 'input_d_to_controller_disturbance_1_drive')
>>> t = np.arange(5.0)
>>> shifted(np.array([0.0, 1.0, 2.0, 3.0, 4.0]), t, 1.5)
array([0. , 0. , 0.5, 1.5, 2.5])
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from stewartsim.diagnosis.effects import Effect, EffectLibrary, effect_from_spec
from stewartsim.diagnosis.simulator import SimulationFailed
from stewartsim.errors import InputError

__all__ = ["ADDITIVE_INPUT", "TYPICAL", "InputPath", "shifted", "is_path_parameter", "additive_inputs",
           "path_effects", "InputPathSimulator", "InputPaths", "input_paths", "report_lines", "fitted_paths",
           "write_paths", "read_paths"]

#: FMU input names that are additive disturbance inputs (default 0: the model unchanged)
ADDITIVE_INPUT = re.compile(r"^disturbance\[(\d+)\]\.\w+$")

#: A typical size of a disturbance at a target of this unit (SI): the gain's screening step
#: moves the target by this much RMS
TYPICAL = {"V": 0.01, "N": 1.0, "N.m": 1.0, "m": 1e-5, "rad": 1e-5, "m/s": 1e-4, "rad/s": 1e-4}

_INDEX = re.compile(r"\[(\d+)\]")
_SUFFIX = {"gain": ":gain", "lag": ":lag"}


def _no_space(text: str) -> str:
    return re.sub(r"\s", "_", text)


def _ident(text: str) -> str:
    return re.sub(r"_+", "_", re.sub(r"\W", "_", text)).strip("_")


@dataclass(frozen=True)
class InputPath:
    """One candidate path: a record column added at an additive input.

    Attributes
    ----------
    column : str
        The record's column.
    target : str
        The additive input, ``instance.variable``.
    column_unit : str or None
        SI unit of the column (None: the record does not say; the values are as written).
    target_unit : str
        SI unit of the target ("1" when the FMU declares none).
    """

    column: str
    target: str
    column_unit: str | None
    target_unit: str

    @property
    def gain_parameter(self) -> str:
        """The pseudo-parameter of the gain, ``<target>@<column>:gain``."""
        return f"{self.target}@{_no_space(self.column)}:gain"

    @property
    def lag_parameter(self) -> str:
        """The pseudo-parameter of the lag, ``<target>@<column>:lag`` (s)."""
        return f"{self.target}@{_no_space(self.column)}:lag"

    @property
    def gain_effect(self) -> str:
        """Name of the gain effect, e.g. ``input_d_to_controller_disturbance_1_drive``."""
        return _ident(f"input_{self.column}_to_{self.target}")

    @property
    def lag_effect(self) -> str:
        """Name of the lag effect (the gain effect's name + ``_lag``)."""
        return self.gain_effect + "_lag"

    @property
    def gain_unit(self) -> str:
        """The target's unit per the column's (``V/V``, ``N/(m/s)``; "per column unit" when unknown)."""
        cu = self.column_unit
        if cu is None:
            return f"{self.target_unit} per column unit"
        if cu == "1":
            return self.target_unit
        return f"{self.target_unit}/{cu if '/' not in cu and '.' not in cu else '(' + cu + ')'}"

    def to_dict(self) -> dict:
        return {"column": self.column, "target": self.target, "column_unit": self.column_unit,
                "target_unit": self.target_unit, "gain_unit": self.gain_unit, "gain_effect": self.gain_effect,
                "lag_effect": self.lag_effect}


def shifted(column: np.ndarray, time: np.ndarray, lag: float) -> np.ndarray:
    """`column` delayed by `lag` s on the grid `time`: ``column(t - lag)``, linear between samples, held at the ends."""
    if lag == 0:
        return np.asarray(column, dtype=float)
    return np.interp(time - lag, time, column)


def is_path_parameter(name: str) -> bool:
    """True for a pseudo-parameter of an input path (not an FMU parameter: kept out of fitted.ssv)."""
    return "@" in name and name.endswith((":gain", ":lag"))


def _used_indices(system, instance: str, extra: Sequence[str]) -> set[str]:
    """Indices ``[i]`` that connections, MAP entries or compared outputs of `instance` carry."""
    names = [c.start for c in system.connections] + [c.end for c in system.connections] + list(extra)
    out: set[str] = set()
    for full in names:
        comp, _, var = full.partition(".")
        if comp == instance:
            out.update(_INDEX.findall(var))
    return out


def additive_inputs(system, used: Sequence[str] = ()) -> dict[str, str]:
    """The additive inputs of `system` that nothing feeds, on the legs it uses: ``instance.variable`` -> SI unit.

    Parameters
    ----------
    system : System
        :func:`stewartsim.system.ssp.load_system`.
    used : sequence of str
        Variables the MAP binds (inputs and outputs), ``instance.variable``.
    """
    from stewartsim.fmi.model_description import base_type, model_description

    connected = {c.end for c in system.connections}
    out = {}
    for name, comp in system.components.items():
        legs = _used_indices(system, name, used)
        for var, v in model_description(comp.fmu).variables.items():
            full = f"{name}.{var}"
            m = ADDITIVE_INPUT.match(var)
            if (m and v.causality == "input" and base_type(v.type) == "Float64" and full not in connected
                    and full not in used and m.group(1) in legs):
                out[full] = v.unit or "1"
    return out


def path_effects(path: InputPath, column: np.ndarray, dt: float, max_lag: int) -> tuple[Effect, Effect]:
    """The gain and the lag effect of `path` (see the module docstring).

    The gain's step moves the target by :data:`TYPICAL` of its unit RMS (1e-3 of a unit
    without an entry), its bounds are 1e4 steps either way; the lag's step is one sample,
    its bounds `max_lag` samples either way.
    """
    rms = float(np.sqrt(np.mean(np.square(column)))) or 1.0
    step = TYPICAL.get(path.target_unit, 1e-3) / rms
    where = f"input path {path.column!r} -> {path.target}: "
    gain = effect_from_spec({
        "name": path.gain_effect, "title": f"Input path: column `{path.column}` added at {path.target}",
        "unit": path.gain_unit, "parameters": {path.gain_parameter: 1.0}, "step": step,
        "bounds": [-1e4 * step, 1e4 * step],
        "signature": f"the residual follows column `{path.column}` or its rate (its cross-correlation with "
                     f"`unmapped {path.column}`)",
        "description": f"{path.target} = gain * {path.column}(t - lag)"}, where)
    lag = effect_from_spec({
        "name": path.lag_effect, "title": f"Lag of the input path `{path.column}` -> {path.target}", "unit": "s",
        "display_unit": "ms", "display_scale": 1e3, "parameters": {path.lag_parameter: 1.0}, "step": dt,
        "bounds": [-max_lag * dt, max_lag * dt], "requires": [path.gain_effect], "tier": 2,
        "signature": "the residual follows the rate of the column the path adds",
        "description": f"{path.target} = gain * {path.column}(t - lag)"}, where)
    return gain, lag


class InputPathSimulator:
    """A simulator with input paths as parameters (see the module docstring).

    Call order: construct around the nominal simulator and a second one driven by the same
    inputs plus every target (all zero); then :meth:`simulate` any number of times (the
    engine's runs, on the worker processes too: it pickles with both). A run whose gains
    are all 0 is the nominal simulator's, unchanged; any other sets the targets of the
    driven one (``driven.inputs[target]``, read by its ``simulate`` as
    :class:`~stewartsim.diagnosis.simulator.FmuSimulator` does) and runs it.

    Parameters
    ----------
    base : Simulator
        The nominal model.
    driven : Simulator
        The same model with ``inputs`` (dict of input variable -> SI array on the record's
        grid) holding every target of `paths` besides the base's inputs.
    paths : sequence of InputPath
    columns : mapping of str -> ndarray, shape (n,)
        The record's columns the paths add.
    time : ndarray, shape (n,), s
    """

    def __init__(self, base, driven, paths: Sequence[InputPath], columns: Mapping[str, np.ndarray],
                 time: np.ndarray):
        self.base, self.driven, self.paths = base, driven, tuple(paths)
        self.targets = tuple(dict.fromkeys(p.target for p in self.paths))
        inputs = getattr(driven, "inputs", None)
        missing = [t for t in self.targets if not isinstance(inputs, dict) or t not in inputs]
        if missing:
            raise InputError(f"the driven simulator has no input {missing}: input paths need a simulator driven "
                             f"by named inputs (the fmu backend)")
        self.zero = {t: np.array(inputs[t], dtype=float) for t in self.targets}
        self.columns = {c: np.asarray(v, dtype=float) for c, v in columns.items()}
        self.time = np.asarray(time, dtype=float)
        self.outputs, self.n = tuple(base.outputs), int(base.n)
        self.metadata = dict(getattr(base, "metadata", {}) or {})
        self.default_workers = getattr(base, "default_workers", 1)
        self._params: dict[str, tuple[InputPath, str]] = {}
        for p in self.paths:
            self._params[p.gain_parameter] = (p, "gain")
            self._params[p.lag_parameter] = (p, "lag")

    def supports(self, parameter: str) -> bool:
        return parameter in self._params or self.base.supports(parameter)

    def nominal(self, parameter: str) -> float:
        return 0.0 if parameter in self._params else self.base.nominal(parameter)

    def signals(self, overrides: Mapping[str, float]) -> dict[str, np.ndarray]:
        """Target -> the sum of its paths' ``gain * column(t - lag)`` (SI), for the paths with a gain."""
        out: dict[str, np.ndarray] = {}
        for k, v in overrides.items():
            p, kind = self._params.get(k, (None, ""))
            if kind != "gain" or float(v) == 0.0:
                continue
            x = float(v) * shifted(self.columns[p.column], self.time, float(overrides.get(p.lag_parameter, 0.0)))
            out[p.target] = out[p.target] + x if p.target in out else x
        return out

    def simulate(self, overrides: Mapping[str, float], stop: int | None = None) -> dict[str, np.ndarray]:
        rest = {k: v for k, v in overrides.items() if k not in self._params}
        extra = self.signals(overrides)
        if not extra:
            return self.base.simulate(rest, stop)
        for t in self.targets:
            self.driven.inputs[t] = self.zero[t] + extra[t] if t in extra else self.zero[t]
        return self.driven.simulate(rest, stop)

    def close(self) -> None:
        """Close both simulators (their kept FMU instances), where they can be closed."""
        for sim in (self.base, self.driven):
            if callable(getattr(sim, "close", None)):
                sim.close()


class InputPaths:
    """The input-path candidates of one diagnosis: the simulator that runs them and their effects.

    Attributes
    ----------
    simulator : InputPathSimulator
    paths : list of InputPath
    effects : list of Effect
        Gain and lag effect of every path, in that order.
    notes : list of str
        What was left out and why (for the report's notes).
    """

    def __init__(self, simulator: InputPathSimulator, paths: list[InputPath], effects: list[Effect], notes: list[str]):
        self.simulator, self.paths, self.effects, self.notes = simulator, paths, effects, notes

    def library(self, library: EffectLibrary) -> EffectLibrary:
        """`library` with the input-path effects after its own."""
        return EffectLibrary(tuple(library.effects) + tuple(self.effects), library.calibrations,
                             dict(library.settings), library.source)

    def describe(self) -> list[dict]:
        """One dict per path (:meth:`InputPath.to_dict`), for the result."""
        return [p.to_dict() for p in self.paths]


def _driven(make, base_inputs: Mapping[str, np.ndarray], targets: Sequence[str], n: int):
    """`make` of the base inputs plus every target at zero; InputError when the simulator refuses them."""
    inputs = {k: np.asarray(v, dtype=float) for k, v in base_inputs.items()}
    inputs.update({t: np.zeros(n) for t in targets})
    return make(inputs)


def _moves(driven, ref: dict, target: str, column: np.ndarray, unit: str) -> bool:
    """True when feeding `target` a typical disturbance shaped like `column` changes an output of `ref`."""
    zero = np.array(driven.inputs[target], dtype=float)
    rms = float(np.sqrt(np.mean(np.square(column)))) or 1.0
    driven.inputs[target] = zero + TYPICAL.get(unit, 1e-3) / rms * column
    try:
        out = driven.simulate({})
    except SimulationFailed:
        return False
    finally:
        driven.inputs[target] = zero
    return any(not np.array_equal(out[s], ref[s]) for s in ref)


def input_paths(simulator, system, columns: Mapping[str, np.ndarray], units: Mapping[str, str | None],
                time: np.ndarray, *, make=None, inputs: Mapping[str, np.ndarray] | None = None,
                used: Sequence[str] = (), max_lag: int = 50) -> InputPaths | None:
    """The input-path candidates of a record: every usable unmapped column at every live additive input.

    Parameters
    ----------
    simulator : Simulator
        The diagnosis' nominal simulator.
    system : System
        The loaded system (its components' FMUs and connections).
    columns : mapping of str -> ndarray, shape (n,)
        The record's unmapped columns (SI where the record names the unit).
    units : mapping of str -> str or None
        SI unit of each column, None where the record does not say.
    time : ndarray, shape (n,), s
    make : callable, optional
        ``make(inputs) -> Simulator``: the same model driven by `inputs` (input variable
        -> SI array) with its ``inputs`` attribute read at each run (the fmu backend). None:
        the simulator cannot take input paths (noted).
    inputs : mapping of str -> ndarray, optional
        The measured inputs the nominal simulator is driven by.
    used : sequence of str
        Variables the MAP binds.
    max_lag : int
        Samples either way the lag may take.

    Returns
    -------
    InputPaths or None
        None when there is no unmapped column or no additive input (the diagnosis then runs
        exactly as without this module).
    """
    time = np.asarray(time, dtype=float)
    cols, notes = {}, []
    for c, v in columns.items():
        v = np.asarray(v, dtype=float)
        if v.size != time.size or not np.all(np.isfinite(v)) or not np.ptp(v) > 0:
            notes.append(f"unmapped column `{c}` is not an input-path candidate (constant, not finite or not on "
                         f"the record's grid)")
            continue
        cols[c] = v
    targets = additive_inputs(system, used) if cols else {}
    if not cols or not targets:
        return None
    if make is None:
        return InputPaths(None, [], [], notes + [f"input paths need a simulator driven by named inputs (the fmu "
                                                 f"backend); {type(simulator).__name__} is not"])
    base_inputs = dict(inputs or {})
    ok = {}
    for t, u in targets.items():   # the master refuses inputs of instances sampled at another offset
        try:
            _driven(make, base_inputs, [t], time.size)
        except InputError as exc:
            notes.append(f"additive input `{t}` cannot be driven beside the mapped inputs: {exc}")
        else:
            ok[t] = u
    driven = _driven(make, base_inputs, list(ok), time.size) if ok else None
    ref = simulator.simulate({}) if ok else {}
    probe = max(cols, key=lambda c: float(np.std(cols[c])))
    live = {t: u for t, u in ok.items() if _moves(driven, ref, t, cols[probe], u)}
    dead = sorted(set(ok) - set(live))
    if dead:
        notes.append("additive inputs that do not move the compared outputs here (left out of the input paths): "
                     + ", ".join(f"`{t}`" for t in dead))
    dt = float((time[-1] - time[0]) / (time.size - 1))
    paths, effects = [], []
    for c, v in cols.items():
        for t, u in live.items():
            p = InputPath(c, t, units.get(c), u)
            paths.append(p)
            effects.extend(path_effects(p, v, dt, max_lag))
    if not paths:
        return InputPaths(None, [], [], notes)
    return InputPaths(InputPathSimulator(simulator, driven, paths, cols, time), paths, effects, notes)


def _cross_cell(diag, signal: str, name: str) -> str:
    cells = []
    for rep in (diag.nominal_report.get(signal), diag.final_report.get(signal)):
        cc = None if rep is None else rep.cross.get(name)
        cells.append("n/a" if cc is None else f"{cc.peak:+.2f} at {cc.peak_lag}")
    return " -> ".join(cells)


def _status(diag, effect: str) -> str:
    if effect in diag.effects:
        return "accepted"
    last = ""
    for rnd in diag.rounds:
        for c in rnd:
            if c.effect == effect:
                last = c.status
    return last or "not screened"


def report_lines(diag) -> list[str]:
    """The report's "Input paths" section: per unmapped column the residual's cross-correlation, and each path's fate."""
    from stewartsim.report.markdown import fmt, heading, table

    paths = getattr(diag, "input_paths", None) or []
    if not paths:
        return []
    L = heading("Input paths")
    L.append("Record columns that no MAP entry uses, tried as signals added at the additive inputs of the "
             "components (`target = gain * column(t - lag)`, gain in the target's unit per the column's: a gain "
             "near 1000 or 0.001 says the column's unit is wrong). Cross-correlation of the residual with the column "
             "and with its rate: peak at lag (samples), nominal -> final.\n")
    columns = list(dict.fromkeys(p["column"] for p in paths))
    rows = [[f"`{c}`", f"`{s.split('.', 1)[-1]}`", _cross_cell(diag, s, f"unmapped {c}"),
             _cross_cell(diag, s, f"d(unmapped {c})/dt")] for c in columns for s in diag.signals]
    L += table(["column", "residual of", "with the column", "with its rate"], rows) + [""]
    rows = []
    for p in paths:
        g = diag.final.magnitudes.get(p["gain_effect"])
        lag = diag.final.magnitudes.get(p["lag_effect"])
        rows.append([f"`{p['column']}`", f"`{p['target']}`",
                     "" if g is None else f"{fmt(g[0])} {p['gain_unit']}",
                     "" if g is None else "0 (not fitted)" if lag is None else f"{fmt(1e3 * lag[0])} ms",
                     _status(diag, p["gain_effect"])])
    L += table(["column", "added at", "gain", "lag", "status"], rows) + [""]
    return L



def fitted_paths(described: Sequence[Mapping], values: Mapping[str, float]) -> list[tuple[InputPath, float, float]]:
    """The input paths of a final model: (path, gain, lag s) for each described path with a gain.

    `described` are the paths as :meth:`InputPath.to_dict` gave them (``Diagnosis.input_paths``),
    `values` the final model's parameter values (pseudo-parameters included).
    """
    out = []
    for d in described:
        p = InputPath(d["column"], d["target"], d.get("column_unit"), d.get("target_unit", "1"))
        gain = float(values.get(p.gain_parameter, 0.0))
        if gain != 0.0:
            out.append((p, gain, float(values.get(p.lag_parameter, 0.0))))
    return out


def write_paths(paths: Sequence[tuple[InputPath, float, float]], path) -> None:
    """``fitted_inputs.json`` beside ``fitted.ssv``: the input paths of the final model (SI), for
    ``stewartsim validate`` (they are signals, not FMU parameters, so the .ssv cannot hold them)."""
    from stewartsim.files import write_json

    write_json(path, {"format": 1, "what": "input paths fitted by stewartsim diagnose: target(t) = gain * "
                                            "column(t - lag), SI",
                      "paths": [{"column": p.column, "target": p.target, "column_unit": p.column_unit,
                                 "target_unit": p.target_unit, "gain": g, "gain_unit": p.gain_unit, "lag": lag}
                                for p, g, lag in paths]})


def read_paths(path) -> list[tuple[InputPath, float, float]]:
    """The paths of a ``fitted_inputs.json`` (:func:`write_paths`); InputError naming what is wrong."""
    import json
    import math
    from pathlib import Path

    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"input-path file {path}: cannot read it ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != 1 or not isinstance(doc.get("paths"), list):
        raise InputError(f"input-path file {path}: not a fitted_inputs.json of format 1")
    out = []
    for k, d in enumerate(doc["paths"]):
        try:
            p = InputPath(str(d["column"]), str(d["target"]), d.get("column_unit"), str(d.get("target_unit", "1")))
            gain, lag = float(d["gain"]), float(d.get("lag", 0.0))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"input-path file {path}, path #{k + 1}: {exc!r} (needs column, target, gain)") from None
        if not (math.isfinite(gain) and math.isfinite(lag) and lag >= 0):
            raise InputError(f"input-path file {path}, path #{k + 1}: gain {gain!r} and lag {lag!r} s must be "
                             f"finite, the lag >= 0")
        out.append((p, gain, lag))
    return out
