"""Synthetic measurements with undeclared effects: run a system with effects on, add sensor noise, write DATA + MAP.

The diagnosis (:mod:`stewartsim.diagnosis.diagnose`) is tested on records made here: the
system runs with one or two effects of its library switched on that the nominal system does
not declare (or with a disturbance no library holds), the recorded signals get white sensor
noise and quantisation like a real acquisition (:class:`SensorNoise` per :class:`Channel`),
and the result is written as a CSV with units in its header plus a MAP file
(:func:`stewartsim.data.measurements.load_map`), exactly as a measurement would come. The
truth (which effects, which magnitudes) travels with the :class:`SyntheticRecord` and into
the MAP as a comment, never into the data.

:func:`generate` is the generic maker; the studies hold each bench's channels and record
makers (``stewartsim.studies.<bench>.synthetic``).

SI inside; the files carry the units a user would see (m or mm, deg), said in the header.

Example
-------
A toy model ``y = u + offset`` recorded with an offset of 0.3 it does not declare:

>>> from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec
>>> class Line:
...     outputs, n = ("m.y",), 100
...     def __init__(self, u): self.u = u
...     def supports(self, p): return p == "m.offset"
...     def nominal(self, p): return 0.0
...     def simulate(self, overrides, stop=None):
...         return {"m.y": self.u + overrides.get("m.offset", 0.0)}
>>> lib = EffectLibrary((effect_from_spec({"name": "offset", "parameters": {"m.offset": 1.0}, "step": 0.1,
...                                        "bounds": [-1.0, 1.0]}),))
>>> t = 0.01 * np.arange(100)
>>> rec = generate(lambda inp: Line(inp["m.u"]), lib, {"offset": 0.3}, time=t, inputs={"m.u": np.sin(t)},
...                input_channels=[Channel("u", "m.u", "1")], output_channels=[Channel("y", "m.y", "1")])
>>> rec.truth, round(float(rec.columns["y"][0]), 3)
({'offset': (0.3,)}, 0.3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from stewartsim.data.measurements import UNITS, to_si
from stewartsim.diagnosis.effects import EffectLibrary
from stewartsim.errors import InputError

__all__ = [
    "SensorNoise",
    "Channel",
    "SyntheticRecord",
    "Excitation",
    "random_multisine",
    "reference_ripple",
    "check_effects",
    "generate",
    "effect_kinds",
    "draw_magnitude",
    "draw_case",
    "visibility",
]


@dataclass(frozen=True)
class SensorNoise:
    """White Gaussian noise then quantisation, both SI.

    Attributes
    ----------
    sigma : float
        Standard deviation of the white noise.
    resolution : float
        Quantisation step (0: none), e.g. the encoder's count.
    """

    sigma: float = 0.0
    resolution: float = 0.0

    def __post_init__(self):
        for name in ("sigma", "resolution"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"sensor noise {name} must be finite and >= 0, got {v!r}")

    def apply(self, x, rng: np.random.Generator) -> np.ndarray:
        """`x` as the sensor reports it."""
        y = np.asarray(x, dtype=float)
        if self.sigma > 0:
            y = y + rng.normal(0.0, self.sigma, y.shape)
        if self.resolution > 0:
            y = self.resolution * np.round(y / self.resolution)
        return y


@dataclass(frozen=True)
class Channel:
    """One recorded column.

    Attributes
    ----------
    column : str
        Column name in the file.
    variable : str
        System variable it measures (outputs) or drives (inputs), ``instance.variable``.
    unit : str
        Unit written in the file (one of :data:`stewartsim.data.measurements.UNITS`).
    noise : SensorNoise
        In SI.
    drives : tuple of str
        Further variables the same column drives (inputs only).
    """

    column: str
    variable: str
    unit: str
    noise: SensorNoise = SensorNoise()
    drives: tuple[str, ...] = ()


@dataclass(frozen=True)
class Excitation:
    """A recorded column that also enters the loop at an additive input, which the MAP does not name.

    The run adds ``gain * values(t - lag)`` to `target` (an additive input such as
    ``servo.disturbance[3].force``); the record gets `values` as the column `column`, written
    in `unit` and left out of the MAP: the input path the diagnosis must find
    (:mod:`stewartsim.diagnosis.inputs`).

    Attributes
    ----------
    column : str
    unit : str
        Unit written in the file (one of :data:`stewartsim.data.measurements.UNITS`).
    values : ndarray, shape (n,)
        SI.
    target : str
        ``instance.variable`` of the additive input.
    gain : float
        Target (SI) per column (SI).
    lag : float, s
    """

    column: str
    unit: str
    values: np.ndarray
    target: str
    gain: float
    lag: float = 0.0

    def signal(self, time: np.ndarray) -> np.ndarray:
        """What the run adds at the target: ``gain * values(t - lag)``, SI."""
        from stewartsim.diagnosis.inputs import shifted

        return self.gain * shifted(np.asarray(self.values, dtype=float), np.asarray(time, dtype=float), self.lag)


@dataclass
class SyntheticRecord:
    """A generated measurement and its truth.

    Attributes
    ----------
    time : ndarray, shape (n,), s
    columns : dict of str -> ndarray, shape (n,)
        Values in the file's units (as written).
    inputs, outputs : list of Channel
    truth : dict of str -> tuple of float
        Effects switched on and their magnitudes, SI.
    overrides : dict of str -> float
        The parameter values the truth run used.
    clean : dict of str -> ndarray
        Noise-free simulated outputs (every variable the simulator returned -> SI).
    description : str
    seed : int
    excitations : list of Excitation
        Columns written to the file but not the MAP, which entered the run at an additive input.
    """

    time: np.ndarray
    columns: dict
    inputs: list
    outputs: list
    truth: dict
    overrides: dict
    clean: dict = field(default_factory=dict)
    description: str = ""
    seed: int = 0
    excitations: list = field(default_factory=list)

    def measured(self) -> dict[str, np.ndarray]:
        """Compared output variable -> measured values in SI."""
        return {c.variable: to_si(self.columns[c.column], c.unit) for c in self.outputs}

    def input_values(self) -> dict[str, np.ndarray]:
        """Input variable -> values in SI (every variable a column drives)."""
        out = {}
        for c in self.inputs:
            v = to_si(self.columns[c.column], c.unit)
            for var in (c.variable,) + tuple(c.drives):
                out[var] = v
        return out

    def write(self, directory: str | Path, name: str = "synthetic", *, train_fraction: float = 0.7) -> tuple[Path, Path]:
        """Write ``<name>.csv`` (units in the header) and ``<name>.map.toml``; return both paths."""
        from stewartsim.files import atomic_write

        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        csv_path, map_path = d / f"{name}.csv", d / f"{name}.map.toml"
        cols = [c for c in self.inputs] + [c for c in self.outputs] + [c for c in self.excitations]
        # a dimensionless column goes without a unit: "x [1]" would read as the index of x
        header = ["t [s]"] + [f"{c.column} [{c.unit}]" if c.unit != "1" else c.column for c in cols]
        data = np.column_stack([self.time] + [self.columns[c.column] for c in cols])

        def write_csv(f):
            f.write(f"# {self.description}\n")
            f.write(",".join(header) + "\n")
            np.savetxt(f, data, delimiter=",", fmt="%.12g")

        atomic_write(csv_path, write_csv)
        lines = [f"# MAP of {csv_path.name}: {self.description}",
                 "# (the truth, for the tests only, never read by the diagnosis: "
                 + ", ".join([f"{k} = {list(v)}" for k, v in self.truth.items()]
                             + [f"column {e.column} -> {e.target}: gain {e.gain!r}, lag {e.lag!r} s"
                                for e in self.excitations]) + ")",
                 "[data]", 'time = "t"', 'time_unit = "s"', "", "[inputs]"]
        for c in self.inputs:
            for var in (c.variable,) + tuple(c.drives):
                lines.append(f'"{var}" = {{ column = "{c.column}", unit = "{c.unit}" }}')
        lines += ["", "[outputs]"]
        for c in self.outputs:
            lines.append(f'"{c.variable}" = {{ column = "{c.column}", unit = "{c.unit}" }}')
        lines += ["", "[split]", f"train_fraction = {train_fraction}", ""]
        atomic_write(map_path, lambda f: f.write("\n".join(lines)))
        return csv_path, map_path



def random_multisine(time: np.ndarray, rms: float, band: tuple[float, float], *, lines: int = 20,
                     seed: int = 0) -> np.ndarray:
    """A random-phase multisine: `lines` sines of equal amplitude, log-spaced over `band`, scaled to `rms`.

    An excitation for an input path (:class:`Excitation`): broadband, bounded (crest factor
    about 2 to 3) and reproducible from `seed`.

    Parameters
    ----------
    time : ndarray, shape (n,), s
    rms : float
        RMS of the result, in the unit wanted.
    band : (float, float), Hz
    lines : int
    seed : int

    Examples
    --------
    >>> t = 1e-3 * np.arange(5000)
    >>> x = random_multisine(t, 0.5, (0.5, 20.0), seed=3)
    >>> round(float(np.sqrt(np.mean(x ** 2))), 6)
    0.5
    """
    lo, hi = band
    if not (0 < lo < hi) or lines < 1 or not rms > 0:
        raise InputError(f"multisine: need 0 < band[0] < band[1], lines >= 1 and rms > 0; got band = {band!r}, "
                         f"lines = {lines!r}, rms = {rms!r}")
    rng = np.random.default_rng(seed)
    t = np.asarray(time, dtype=float) - float(time[0])
    f = np.geomspace(lo, hi, lines)
    x = np.sin(2 * np.pi * f[:, None] * t[None, :] + rng.uniform(0, 2 * np.pi, lines)[:, None]).sum(axis=0)
    return rms * x / float(np.sqrt(np.mean(x ** 2)))


def reference_ripple(amplitude: float, frequency: float) -> Callable[[np.ndarray], np.ndarray]:
    """A disturbance no library holds: a periodic ripple added to the reference the controller sees.

    The controller then pushes ``kp kv g_tau amplitude`` newtons of ripple at `frequency`
    while the logged reference stays clean (as an electrical ripple on an analogue
    setpoint would). Use as ``generate(..., disturbance=reference_ripple(5e-6, 7.3))``.

    Parameters
    ----------
    amplitude : float, m
    frequency : float, Hz
    """
    def disturb(t: np.ndarray) -> np.ndarray:
        return amplitude * np.sin(2.0 * np.pi * frequency * np.asarray(t))
    return disturb


def check_effects(effects: Mapping[str, object], library: EffectLibrary) -> dict[str, tuple[float, ...]]:
    """``{effect: magnitude or magnitudes}`` -> ``{effect: tuple}``; InputError naming an unknown effect or a bad value."""
    out = {}
    for name, value in effects.items():
        if name not in library:
            raise InputError(f"effect {name!r} is not in the library ({', '.join(library.names)})")
        e = library[name]
        mags = (value,) if np.isscalar(value) else tuple(value)
        if len(mags) != e.size:
            raise InputError(f"effect {name!r} has {e.size} component(s), got {len(mags)} value(s): {value!r}")
        for m in mags:
            if not (isinstance(m, (int, float, np.floating)) and math.isfinite(m)) or not e.bounds[0] <= m <= e.bounds[1]:
                raise InputError(f"effect {name!r}: magnitude {m!r} must be finite and within the bounds "
                                 f"{list(e.bounds)} {e.unit}")
        out[name] = tuple(float(m) for m in mags)
    return out


def generate(make_simulator: Callable[[dict], object], library: EffectLibrary, effects: Mapping[str, object], *,
             time: np.ndarray, inputs: Mapping[str, np.ndarray], input_channels: Sequence[Channel],
             output_channels: Sequence[Channel], seed: int = 0, noise: bool = True,
             base: Mapping[str, float] | None = None,
             disturbance: Callable[[np.ndarray], np.ndarray] | None = None,
             description: str = "", excitations: Sequence[Excitation] = ()) -> SyntheticRecord:
    """Run a system with `effects` on and record it like a measurement.

    Parameters
    ----------
    make_simulator : callable
        ``make_simulator(inputs) -> Simulator`` (:class:`stewartsim.diagnosis.simulator.Simulator`)
        for input variable -> SI arrays; called once, with the disturbed inputs.
    library : EffectLibrary
        Where the effects are looked up.
    effects : mapping of str -> float or sequence of float
        Effects switched on and their magnitudes (SI); may be empty (clean data).
    time : ndarray, shape (n,), s
    inputs : mapping of str -> ndarray, shape (n,)
        Input variable -> values (SI) as logged.
    input_channels, output_channels : sequence of Channel
    seed : int
    noise : bool
        Add the channels' sensor noise.
    base : mapping, optional
        Parameter values of the truth before the effects (e.g. ``{"fk.screw.lead": 0.0}``
        to start from a model without coupling); they also count as the nominal of relative
        effects.
    disturbance : callable, optional
        ``disturbance(time)`` added to every input the simulator sees (the logged
        inputs stay clean): an effect outside every library.
    excitations : sequence of Excitation
        Columns recorded beside the channels (not in the MAP), each also added at its
        additive input in the run (:meth:`Excitation.signal`): input paths.
    """
    truth = check_effects(effects, library)
    time = np.asarray(time, dtype=float)
    sim_inputs = {k: np.asarray(v, dtype=float) for k, v in inputs.items()}
    if disturbance is not None:
        d = disturbance(time)
        sim_inputs = {k: v + d for k, v in sim_inputs.items()}
    for e in excitations:
        if np.shape(e.values) != time.shape:
            raise InputError(f"excitation {e.column!r} has {np.size(e.values)} samples, the record {time.size}")
        x = e.signal(time)
        sim_inputs[e.target] = sim_inputs[e.target] + x if e.target in sim_inputs else x
    sim = make_simulator(sim_inputs)
    nominal = {p: sim.nominal(p) for p in library.parameters if sim.supports(p)}
    nominal.update(base or {})
    missing = [p for n in truth for p in library[n].parameters if p not in nominal]
    if missing:
        raise InputError(f"the system has no parameter(s) {missing} for the effects {sorted(truth)}")
    overrides = dict(base or {})
    overrides.update(library.values(truth, nominal))
    out = sim.simulate(overrides)
    rng = np.random.default_rng(seed)
    columns = {}
    for c in input_channels:
        v = np.asarray(inputs[c.variable], dtype=float)
        columns[c.column] = v / UNITS[c.unit][1]
    clean = {k: np.asarray(v, dtype=float) for k, v in out.items()}
    for c in output_channels:
        y = clean[c.variable]
        if noise:
            y = c.noise.apply(y, rng)
        columns[c.column] = y / UNITS[c.unit][1]
    for e in excitations:
        columns[e.column] = np.asarray(e.values, dtype=float) / UNITS[e.unit][1]
    what = ", ".join(f"{k} = {list(v)}" for k, v in truth.items()) or "no effect"
    if disturbance is not None:
        what += ", plus a disturbance outside the library"
    if excitations:
        what += ", input paths " + ", ".join(f"{e.column} -> {e.target}" for e in excitations)
    return SyntheticRecord(time=time, columns=columns, inputs=list(input_channels), outputs=list(output_channels),
                           truth=truth, overrides=overrides, clean=clean,
                           description=description or f"synthetic record ({what}), seed {seed}", seed=seed,
                           excitations=list(excitations))


def effect_kinds(library: EffectLibrary) -> dict[str, list[str]]:
    """The library's candidates grouped by kind: ``{kind: [names]}``.

    A kind is what one effect mark gives: the candidate moving every leg (``backlash``) and
    the per-leg ones (``backlash_1`` ... ``backlash_6``), or a scalar alone
    (``screw_lead``). Per-leg names are those that end in ``_<leg>`` after a name that is a
    kind of its own or that several legs share.
    """
    names = list(library.names)
    stems: dict[str, list[str]] = {}
    for n in names:
        stem, _, leg = n.rpartition("_")
        if stem and leg.isdigit():
            stems.setdefault(stem, []).append(n)
    kinds: dict[str, list[str]] = {}
    for n in names:
        stem, _, leg = n.rpartition("_")
        if stem and leg.isdigit() and (stem in names or len(stems[stem]) > 1):
            kinds.setdefault(stem, []).append(n)
        else:
            kinds.setdefault(n, []).insert(0, n)
    return kinds


def draw_magnitude(effect, rng: np.random.Generator, span: tuple[float, float] = (3.0, 10.0)) -> float:
    """A random magnitude of `effect`, SI: log-uniform in `span` times its declared step.

    The sign is random where the bounds allow both; the draw is capped at 0.8 of the bound on
    its side and rounded to whole multiples of the effect's resolution. The rule is the same
    for every effect (its scale is the step its mark declares), so no case is chosen by hand.
    """
    lo, hi = effect.bounds
    signs = [s for s, b in ((1.0, hi), (-1.0, lo)) if s * b > 0]
    sign = float(rng.choice(signs))
    m = effect.step * math.exp(rng.uniform(math.log(span[0]), math.log(span[1])))
    m = min(m, 0.8 * abs(hi if sign > 0 else lo))
    if effect.resolution > 0:
        m = max(1, round(m / effect.resolution)) * effect.resolution
    return sign * m


def draw_case(library: EffectLibrary, kinds: Sequence[str], rng: np.random.Generator) -> dict[str, float]:
    """Hidden effects for a record: for each kind one candidate (every leg or one leg, drawn)
    with a magnitude from :func:`draw_magnitude`; a candidate's required effects come too."""
    groups = effect_kinds(library)
    out: dict[str, float] = {}
    for k in kinds:
        name = str(rng.choice(groups[k]))
        out[name] = draw_magnitude(library[name], rng)
        for r in library[name].requires:
            out.setdefault(r, abs(draw_magnitude(library[r], rng)))
    return out


def visibility(rec: SyntheticRecord, clean: Mapping[str, np.ndarray]) -> float:
    """How far the hidden effects move the recorded signals: the largest over the output
    channels of RMS(with effects - without) / the channel's noise floor (white noise and the
    quantisation step, sqrt(sigma^2 + q^2/12)), both noise-free runs of the same command."""
    ratios = []
    for c in rec.outputs:
        floor = math.sqrt(c.noise.sigma ** 2 + c.noise.resolution ** 2 / 12.0)
        d = np.asarray(rec.clean[c.variable]) - np.asarray(clean[c.variable])
        rms = float(np.sqrt(np.mean(d ** 2)))
        ratios.append(rms / floor if floor > 0 else math.inf if rms > 0 else 0.0)
    return max(ratios, default=0.0)
