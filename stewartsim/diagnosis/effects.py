"""Candidate effects for the diagnosis: named FMU parameter changes, off by default, with their signatures.

An *effect* is something a real machine has and the nominal model may lack (Coulomb friction,
an offset, backlash, a screw coupling, a joint position error). It is a small set of FMU
parameters (``instance.parameter``, as the master names them) moved together by one
magnitude per *component*::

    value(p) = nominal(p) + sum_j coefficient(j, p) * m_j        (coefficient a number)
    value(p) = nominal(p) * (1 + sum_j m_j)                      (coefficient "relative")

``m = off`` (0 for every effect here) leaves the model exactly nominal. Each effect carries a
perturbation ``step`` for the sensitivity screening, ``bounds`` for the fit, an optional
``resolution`` (the fit then searches whole multiples of it, e.g. delays in controller
periods), the effects it ``requires`` (Coulomb asymmetry needs Coulomb friction), and the
``signature`` a person would look for in the residual.

The library is data: a system lists its effects in ``effects.toml`` beside its
``SystemStructure.ssd``. Each ``[[effect]]`` either names a ``template`` of the package's
``templates.toml`` (:func:`load_templates`: title, unit, signature, parameter pattern,
step and bounds come from it, any key given overrides it) or spells everything out, so an
effect whose FMU parameter is added later needs only a TOML entry. A template names the
instances it moves by *role* (``{actuator}``, ``{mechanism}``); the file's ``[instances]``
table binds each role to an instance of the system::

    # systems/<name>/effects.toml
    [diagnosis]
    train_fraction = 0.7                 # optional; the MAP's [split] wins
    max_effects = 4                      # optional: alpha, min_improvement, test_fraction too (DiagnosisConfig)
    skip = 0.5                           # optional: s at the start kept out of every residual
    position = "servo.actuator[1].position"   # for the binned residual (SI)
    velocity = "servo.actuator[1].velocity"
    # parameters set from the first measured sample of a compared output (the start state)
    initial = { "servo.axis[1].start_position" = "servo.actuator[1].position" }
    study = "stewartsim.studies.<bench>.diagnosis"   # optional: a study extension

    [instances]                          # role in the templates -> instance of this system
    actuator = "servo"

    [candidates]                         # optional: the effects the system's FMUs mark
    marked = true                        # take them all (stewartsim.diagnosis.marks), after the [[effect]]s
    instances = ["servo", "fk"]          # optional: only these instances' marks
    legs = [1, 2, 3]                     # optional: only these elements of array parameters
    exclude = ["*deadzone*"]             # optional: glob patterns of candidate names left out

    [terms]                              # optional: the data-driven step (diagnosis.terms.TermsConfig)
    max_terms = 2                        # 0 turns it off
    pitch_range = [0.01, 0.3]            # shortest, longest pitch as fractions of the travel

    [[calibrate]]                        # nominal parameters re-fitted with every candidate
    parameter = "servo.axis.mass"
    relative_bounds = [-0.5, 0.5]

    [[effect]]
    template = "coulomb"                 # Fc+ = Fc- = m on every leg listed
    legs = [1]

    [[effect]]                           # one written out in full
    name = "cogging"
    title = "Cogging force amplitude"
    unit = "N"
    parameters = { "{actuator}.cogging[1].amplitude" = 1.0 }
    step = 1.0
    bounds = [0.0, 50.0]
    signature = "force residual periodic in position with the magnet pitch"

Keys of ``[[effect]]``: ``name`` (default the template's name), ``template``, ``title``,
``unit`` (SI), ``display_unit`` and ``display_scale`` (for reports only: value in display
unit = SI value * scale), ``parameters`` (table ``parameter -> coefficient`` or
``"relative"``; ``{i}`` in a name is replaced by each leg, ``{role}`` by the instance the
role is bound to), ``instances`` (roles bound for this entry only, over the file's
``[instances]``), ``legs`` (list of actuator numbers, default ``[1]``), ``per_leg`` (one
component per leg instead of one shared magnitude), ``step``, ``bounds``, ``resolution``,
``requires``, ``tier``, ``signature``, ``description``, ``evidence``, ``signals``. Unknown keys are errors.

Without ``[candidates] marked = true`` the ``[[effect]]`` entries are the whole library (a
narrowing of what the FMUs can express); with it they come first and replace a marked
candidate of the same name (a grouping), and the marked ones follow. A system without an
``effects.toml`` gets every marked candidate. ``evidence`` ("velocity_sign", "lag") says
what tells an effect from a look-alike (:mod:`stewartsim.diagnosis.selection`); "staircase"
(a quantum that rounds the outputs ``signals`` name) says how its magnitude is searched
(:mod:`stewartsim.diagnosis.staircase`).

SI inside; ``display_unit`` only reaches the reports.

Examples
--------
>>> e = effect_from_spec({"template": "coulomb"}, instances={"actuator": "servo"})
>>> e.values([20.0], {"servo.coulomb[1].positive": 0.0, "servo.coulomb[1].negative": 0.0})
{'servo.coulomb[1].positive': 20.0, 'servo.coulomb[1].negative': 20.0}
"""

from __future__ import annotations

import copy
import functools
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from stewartsim.errors import InputError

__all__ = [
    "RELATIVE",
    "RECIPROCAL",
    "TEMPLATES_FILE",
    "Component",
    "Effect",
    "Calibration",
    "EffectLibrary",
    "load_templates",
    "check_parameter_name",
    "check_effect",
    "effect_from_spec",
    "load_effects",
    "library_for_system",
]

#: Coefficient meaning ``value = nominal * (1 + m)`` (a scale error of a parameter).
RELATIVE = "relative"

#: Coefficient meaning ``value = 1 / m`` (``nominal``, which must be 0, at ``m = 0``): a
#: parameter that is off at 0 and strongest when small, e.g. pulses per metre of a quantum m.
RECIPROCAL = "reciprocal"

#: The effect templates shipped with the package (data, not code).
TEMPLATES_FILE = "templates.toml"

_PARAM_RE = re.compile(r"^[A-Za-z_][\w]*\.[^\s]+$")
_ROLE_RE = re.compile(r"\{(\w+)\}")

_EFFECT_KEYS = {"name", "template", "title", "unit", "display_unit", "display_scale", "parameters", "legs",
                "per_leg", "step", "bounds", "resolution", "requires", "tier", "signature", "description", "off",
                "instances", "evidence", "signals"}
_CANDIDATE_KEYS = {"marked", "instances", "legs", "exclude"}
_SETTINGS = {"train_fraction", "position", "velocity", "max_effects", "alpha", "min_improvement", "initial",
             "study", "skip", "test_fraction", "sparse_above", "sparse_atoms", "group_cosine"}


@functools.cache
def _templates_from(path: str | None) -> dict:
    try:
        if path is None:
            text = resources.files(__package__).joinpath(TEMPLATES_FILE).read_text()
            source = f"{__package__}/{TEMPLATES_FILE}"
        else:
            text, source = Path(path).read_text(), path
        doc = tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"effect templates {path or TEMPLATES_FILE}: {exc}") from None
    for name, spec in doc.items():
        if not isinstance(spec, dict):
            raise InputError(f"{source}: template {name!r} must be a table, got {spec!r}")
        extra = set(spec) - (_EFFECT_KEYS - {"name", "template", "instances"})
        if extra:
            raise InputError(f"{source}, [{name}]: unknown key(s) {', '.join(sorted(extra))}")
    return doc


def load_templates(path: str | Path | None = None) -> dict[str, dict]:
    """The effect templates: name -> defaults of an ``[[effect]]`` entry (SI units).

    Parameters
    ----------
    path : str or Path, optional
        A templates TOML; default the package's ``templates.toml``. ``{i}`` in a parameter
        name is the leg, ``{role}`` an instance role (see the module docstring).

    Returns
    -------
    dict of str -> dict
        A fresh copy (changing it changes nothing else).

    Examples
    --------
    >>> load_templates()["delay"]["parameters"]
    {'{actuator}.delay[{i}].time': 1.0}
    """
    return copy.deepcopy(_templates_from(None if path is None else str(path)))


# -- objects ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Component:
    """One magnitude of an effect and the parameters it moves.

    Attributes
    ----------
    label : str
        "" for a scalar effect, e.g. "leg 3" for one component of a per-leg effect.
    coefficients : dict of str -> float or "relative"
        Parameter -> coefficient (see the module docstring).
    """

    label: str
    coefficients: dict


@dataclass(frozen=True)
class Effect:
    """A candidate effect: FMU parameters moved by one magnitude per component.

    Attributes
    ----------
    name : str
        Identifier, e.g. "coulomb".
    title : str
    unit : str
        SI unit of the magnitude.
    components : tuple of Component
    step : float
        Perturbation of a magnitude for the sensitivity, SI.
    bounds : tuple of float
        (lower, upper) of every magnitude, SI.
    off : float
        The magnitude that leaves the model nominal.
    resolution : float
        0 for a continuous magnitude; else the fit searches whole multiples of it.
    requires : tuple of str
        Effects that must be in the model (accepted, or non-zero in the nominal) first.
    tier : int
        1 for a basic effect, 2 for a refinement of one (an asymmetry, a scale error of a
        present effect). Among candidates that pass the acceptance tests the diagnosis
        takes the lowest tier first, as an identification goes from a symmetric friction
        model to an asymmetric one.
    signature : str
        What the effect leaves in the residual.
    description : str
        The equation.
    display_unit : str
    display_scale : float
        Value in `display_unit` = SI value * `display_scale` (reports only).
    template : str or None
    evidence : str
        What tells the effect from a look-alike in the residual: "velocity_sign" (a step at
        each velocity reversal: Coulomb friction, backlash), "lag" (a delay), "staircase"
        (a quantum that rounds `signals`: its magnitude is searched, not fitted), or "".
    signals : tuple of str
        With "staircase": the outputs (``instance.variable``) it rounds, one per leg,
        recorded as they are before the rounding while the effect is off.
    """

    name: str
    title: str
    unit: str
    components: tuple[Component, ...]
    step: float
    bounds: tuple[float, float]
    off: float = 0.0
    resolution: float = 0.0
    requires: tuple[str, ...] = ()
    tier: int = 1
    signature: str = ""
    description: str = ""
    display_unit: str = ""
    display_scale: float = 1.0
    template: str | None = None
    evidence: str = ""
    signals: tuple[str, ...] = ()

    @property
    def size(self) -> int:
        """Number of magnitudes (components)."""
        return len(self.components)

    @property
    def parameters(self) -> list[str]:
        """Every parameter the effect moves, in order, without repeats."""
        seen: dict[str, None] = {}
        for c in self.components:
            for p in c.coefficients:
                seen.setdefault(p, None)
        return list(seen)

    @property
    def labels(self) -> list[str]:
        """Component names for reports: the effect's name, or ``name[leg 3]``."""
        return [self.name if not c.label else f"{self.name}[{c.label}]" for c in self.components]

    def values(self, magnitudes: Sequence[float], nominal: Mapping[str, float]) -> dict[str, float]:
        """Parameter values for `magnitudes` on top of `nominal`.

        Parameters
        ----------
        magnitudes : sequence of float, length ``size``, SI
        nominal : mapping of parameter -> float
            Nominal values of (at least) :attr:`parameters`.
        """
        out = {p: float(nominal[p]) for p in self.parameters}
        return self.apply(magnitudes, out, nominal)

    def apply(self, magnitudes: Sequence[float], values: dict[str, float],
              nominal: Mapping[str, float]) -> dict[str, float]:
        """Add this effect's change to `values` in place (and return it); relative terms use `nominal`."""
        if len(magnitudes) != self.size:
            raise ValueError(f"effect {self.name!r} has {self.size} component(s), got {len(magnitudes)} "
                             f"magnitude(s): {list(magnitudes)!r}")
        for comp, m in zip(self.components, magnitudes):
            dm = float(m) - self.off
            for p, coef in comp.coefficients.items():
                base = float(nominal[p])
                values.setdefault(p, base)
                if coef == RECIPROCAL:
                    if dm != 0.0:
                        values[p] = 1.0 / dm
                    continue
                values[p] += base * dm if coef == RELATIVE else float(coef) * dm
        return values

    def display(self, value: float) -> str:
        """`value` (SI) in the display unit, e.g. ``'12.3 um'``."""
        unit = self.display_unit or self.unit
        return f"{value * self.display_scale:.4g} {unit}".rstrip()


@dataclass(frozen=True)
class Calibration:
    """A nominal parameter the fits re-estimate with every candidate (mass, viscous friction).

    ``value = nominal * (1 + m)``, ``m`` within `relative_bounds`.

    Attributes
    ----------
    parameter : str
    relative_bounds : tuple of float
    step : float
        Relative perturbation for the sensitivity.
    """

    parameter: str
    relative_bounds: tuple[float, float] = (-0.5, 0.5)
    step: float = 0.02


@dataclass(frozen=True)
class EffectLibrary:
    """The candidate effects of one system, the parameters to calibrate, and diagnosis settings.

    Attributes
    ----------
    effects : tuple of Effect
    calibrations : tuple of Calibration
    settings : dict
        The ``[diagnosis]`` table (``train_fraction``, ``position``, ``velocity``, ...), and the
        ``[terms]`` table under ``"terms"`` (the data-driven step's settings).
    source : str
    """

    effects: tuple[Effect, ...]
    calibrations: tuple[Calibration, ...] = ()
    settings: dict = field(default_factory=dict)
    source: str = ""

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.effects]

    def __getitem__(self, name: str) -> Effect:
        for e in self.effects:
            if e.name == name:
                return e
        raise KeyError(f"no effect {name!r} in the library {self.source or ''}; effects: {', '.join(self.names)}")

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def __iter__(self):
        return iter(self.effects)

    def __len__(self) -> int:
        return len(self.effects)

    @property
    def parameters(self) -> list[str]:
        """Every parameter any effect or calibration touches."""
        seen: dict[str, None] = {}
        for e in self.effects:
            for p in e.parameters:
                seen.setdefault(p, None)
        for c in self.calibrations:
            seen.setdefault(c.parameter, None)
        return list(seen)

    def select(self, names: Iterable[str]) -> "EffectLibrary":
        """The library restricted to `names` (in the library's order); unknown names raise."""
        names = list(names)
        for n in names:
            self[n]
        return EffectLibrary(tuple(e for e in self.effects if e.name in names), self.calibrations,
                             dict(self.settings), self.source)

    def without(self, names: Iterable[str]) -> "EffectLibrary":
        """The library without `names` (e.g. to hide an effect from the diagnosis in a test)."""
        names = set(names)
        for n in names:
            self[n]
        return EffectLibrary(tuple(e for e in self.effects if e.name not in names), self.calibrations,
                             dict(self.settings), self.source)

    def values(self, magnitudes: Mapping[str, Sequence[float]], nominal: Mapping[str, float]) -> dict[str, float]:
        """Parameter values with several effects on at once (their changes add).

        Parameters
        ----------
        magnitudes : mapping of effect name -> sequence of float
        nominal : mapping of parameter -> float
        """
        out: dict[str, float] = {}
        for name, m in magnitudes.items():
            self[name].apply(m, out, nominal)
        return out


# -- validation ------------------------------------------------------------------------------

def check_parameter_name(name: str, where: str = "") -> str:
    """Raise InputError unless `name` looks like ``instance.parameter``; return it."""
    if not isinstance(name, str) or not _PARAM_RE.match(name):
        raise InputError(f"{where}parameter name {name!r} is not of the form 'instance.parameter' "
                         f"(e.g. 'servo.coulomb[1].positive')")
    return name


def _finite(value, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}{what} must be a finite number, got {value!r}")
    return float(value)


def check_effect(effect: Effect) -> Effect:
    """Raise InputError if `effect` is inconsistent (step, bounds, off, coefficients); return it."""
    where = f"effect {effect.name!r}: "
    if not effect.name or not re.match(r"^[A-Za-z_][\w]*$", effect.name):
        raise InputError(f"effect name {effect.name!r} must be an identifier (letters, digits, _)")
    if not effect.components:
        raise InputError(where + "moves no parameter (parameters is empty)")
    if not (effect.step > 0 and math.isfinite(effect.step)):
        raise InputError(where + f"step must be > 0, got {effect.step!r}")
    lo, hi = effect.bounds
    if not lo < hi:
        raise InputError(where + f"bounds must satisfy lower < upper, got {list(effect.bounds)!r}")
    if not lo <= effect.off <= hi:
        raise InputError(where + f"off value {effect.off!r} lies outside the bounds {list(effect.bounds)!r}")
    if not isinstance(effect.tier, int) or effect.tier < 1:
        raise InputError(where + f"tier must be an integer >= 1, got {effect.tier!r}")
    if effect.resolution < 0 or not math.isfinite(effect.resolution):
        raise InputError(where + f"resolution must be >= 0, got {effect.resolution!r}")
    if effect.evidence not in ("", "velocity_sign", "lag", "staircase"):
        raise InputError(where + f"evidence must be 'velocity_sign', 'lag', 'staircase' or '', got {effect.evidence!r}")
    if (effect.evidence == "staircase") != bool(effect.signals):
        raise InputError(where + "evidence = 'staircase' and signals (the outputs it rounds) go together, got "
                         f"evidence {effect.evidence!r} and signals {list(effect.signals)!r}")
    if effect.evidence == "staircase" and effect.size != 1:
        raise InputError(where + f"a staircase effect has one magnitude (the quantum), got {effect.size}")
    for comp in effect.components:
        for p, coef in comp.coefficients.items():
            check_parameter_name(p, where)
            if coef not in (RELATIVE, RECIPROCAL):
                c = _finite(coef, f"coefficient of {p!r}", where)
                if c == 0.0:
                    raise InputError(where + f"coefficient of {p!r} is 0 (the effect would do nothing)")
    return effect


def _bind_roles(name: str, roles: Mapping[str, str], where: str) -> str:
    """`name` with every ``{role}`` but ``{i}`` replaced by the instance bound to it."""
    def sub(m: re.Match) -> str:
        role = m.group(1)
        if role == "i":
            return m.group(0)
        if role not in roles:
            raise InputError(f"{where}parameter {name!r} names the instance role {{{role}}}, which "
                             f"neither [instances] nor the entry's instances binds (bound: "
                             f"{', '.join(sorted(roles)) or 'none'})")
        return str(roles[role])
    return _ROLE_RE.sub(sub, name)


def _components(params: Mapping, legs: list, per_leg: bool, where: str) -> tuple[Component, ...]:
    """The components of an effect: one shared magnitude over `legs`, or one per leg."""
    def coefs(leg_list):
        out = {}
        for p, c in params.items():
            if c not in (RELATIVE, RECIPROCAL):
                _finite(c, f"coefficient of {p!r}", where)
            for i in (leg_list if "{i}" in p else [None]):
                out[p.replace("{i}", str(i)) if i is not None else p] = c
        return out

    if per_leg:
        return tuple(Component(label=f"leg {i}", coefficients=coefs([i])) for i in legs)
    return (Component(label="", coefficients=coefs(legs)),)


def _merged_spec(spec: Mapping, where: str, templates: Mapping[str, dict] | None) -> dict:
    """`spec` over the defaults of its template (if it names one)."""
    if not isinstance(spec, Mapping):
        raise InputError(f"{where}an effect must be a table, got {spec!r}")
    extra = set(spec) - _EFFECT_KEYS
    if extra:
        raise InputError(f"{where}unknown key(s) {', '.join(sorted(extra))}; allowed: {', '.join(sorted(_EFFECT_KEYS))}")
    tname = spec.get("template")
    if tname is None:
        return dict(spec)
    known = load_templates() if templates is None else templates
    if tname not in known:
        raise InputError(f"{where}unknown template {tname!r}; templates: {', '.join(known)}")
    merged = copy.deepcopy(dict(known[tname]))
    merged["name"] = tname
    merged.update(spec)
    return merged


def effect_from_spec(spec: Mapping, where: str = "", *, instances: Mapping[str, str] | None = None,
                     templates: Mapping[str, dict] | None = None) -> Effect:
    """Build an :class:`Effect` from one ``[[effect]]`` table (template defaults filled in).

    Parameters
    ----------
    spec : mapping
        See the module docstring for the keys.
    where : str
        Prefix for error messages (file and entry).
    instances : mapping of str -> str, optional
        Instance role -> instance name (the file's ``[instances]``); the entry's own
        ``instances`` key wins.
    templates : mapping, optional
        Default :func:`load_templates`.
    """
    merged = _merged_spec(spec, where, templates)
    tname = spec.get("template")
    name = merged.get("name")
    if not isinstance(name, str):
        raise InputError(f"{where}'name' is missing (give a name or a template)")
    where = f"{where}effect {name!r}: "
    roles = dict(instances or {})
    own = merged.get("instances", {})
    if not isinstance(own, Mapping):
        raise InputError(where + f"'instances' must be a table of role -> instance, got {own!r}")
    roles.update(own)
    params = merged.get("parameters")
    if not isinstance(params, Mapping) or not params:
        raise InputError(where + f"'parameters' must be a non-empty table of parameter -> coefficient, got {params!r}")
    params = {_bind_roles(p, roles, where): c for p, c in params.items()}
    legs = merged.get("legs", [1])
    if (not isinstance(legs, list) or not legs
            or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 1 for i in legs)):
        raise InputError(where + f"'legs' must be a non-empty list of actuator numbers >= 1, got {legs!r}")
    per_leg = bool(merged.get("per_leg", False))
    if per_leg and not any("{i}" in p for p in params):
        raise InputError(where + "per_leg = true needs '{i}' in a parameter name")
    components = _components(params, legs, per_leg, where)
    bounds = merged.get("bounds", None)
    if not isinstance(bounds, (list, tuple)) or len(bounds) != 2:
        raise InputError(where + f"'bounds' must be [lower, upper], got {bounds!r}")
    bounds = (_finite(bounds[0], "lower bound", where), _finite(bounds[1], "upper bound", where))
    if "step" not in merged:
        raise InputError(where + "'step' (the sensitivity perturbation) is missing")
    requires = merged.get("requires", [])
    if isinstance(requires, str):
        requires = [requires]
    effect = Effect(
        name=name, title=str(merged.get("title", name)), unit=str(merged.get("unit", "1")),
        components=components, step=_finite(merged["step"], "step", where), bounds=bounds,
        off=_finite(merged.get("off", 0.0), "off", where),
        resolution=_finite(merged.get("resolution", 0.0), "resolution", where),
        requires=tuple(str(r) for r in requires), tier=merged.get("tier", 1), signature=str(merged.get("signature", "")),
        description=str(merged.get("description", "")),
        display_unit=str(merged.get("display_unit", merged.get("unit", ""))),
        display_scale=_finite(merged.get("display_scale", 1.0), "display_scale", where), template=tname,
        evidence=str(merged.get("evidence", "")), signals=tuple(str(x) for x in merged.get("signals", ())))
    return check_effect(effect)


def _calibration_from_spec(spec: Mapping, where: str) -> Calibration:
    if not isinstance(spec, Mapping):
        raise InputError(f"{where}a [[calibrate]] entry must be a table, got {spec!r}")
    extra = set(spec) - {"parameter", "relative_bounds", "step"}
    if extra:
        raise InputError(f"{where}unknown key(s) {', '.join(sorted(extra))}; allowed: parameter, relative_bounds, step")
    p = check_parameter_name(spec.get("parameter"), where)
    rb = spec.get("relative_bounds", [-0.5, 0.5])
    if not isinstance(rb, (list, tuple)) or len(rb) != 2 or not rb[0] < 0 < rb[1] or rb[0] <= -1:
        raise InputError(f"{where}relative_bounds of {p!r} must be [lower, upper] with -1 < lower < 0 < upper, "
                         f"got {rb!r}")
    step = _finite(spec.get("step", 0.02), "step", where)
    if step <= 0:
        raise InputError(f"{where}step of {p!r} must be > 0, got {step!r}")
    return Calibration(parameter=p, relative_bounds=(float(rb[0]), float(rb[1])), step=step)


def _instances(doc: Mapping, source: str) -> dict[str, str]:
    roles = doc.get("instances", {})
    if not isinstance(roles, Mapping) or not all(isinstance(v, str) and v for v in roles.values()):
        raise InputError(f"{source}: [instances] must be a table of role -> instance name, got {roles!r}")
    return dict(roles)


def _marked(doc: Mapping, source: str, system_dir: Path | None) -> list[Effect]:
    """The marked effects the ``[candidates]`` table asks for ([] when it does not ask)."""
    spec = doc.get("candidates", {})
    if not isinstance(spec, Mapping):
        raise InputError(f"{source}: [candidates] must be a table, got {spec!r}")
    extra = set(spec) - _CANDIDATE_KEYS
    if extra:
        raise InputError(f"{source}, [candidates]: unknown key(s) {', '.join(sorted(extra))}; allowed: "
                         f"{', '.join(sorted(_CANDIDATE_KEYS))}")
    marked = spec.get("marked", False)
    if not isinstance(marked, bool):
        raise InputError(f"{source}, [candidates]: marked must be true or false, got {marked!r}")
    for key in ("instances", "legs", "exclude"):
        v = spec.get(key)
        if v is not None and (not isinstance(v, list) or not all(isinstance(x, int if key == "legs" else str)
                                                                  and not isinstance(x, bool) for x in v)):
            raise InputError(f"{source}, [candidates]: {key} must be a list of "
                             f"{'leg numbers' if key == 'legs' else 'names'}, got {v!r}")
    if not marked:
        return []
    if system_dir is None or not (system_dir / "SystemStructure.ssd").exists():
        raise InputError(f"{source}: [candidates] marked = true needs the system beside the file "
                         f"(a SystemStructure.ssd in {system_dir})")
    from stewartsim.diagnosis.marks import marked_effects
    from stewartsim.system.ssp import load_system

    return marked_effects(load_system(system_dir), instances=spec.get("instances"), legs=spec.get("legs"),
                          exclude=spec.get("exclude", ()))


def _library_from_doc(doc: Mapping, source: str, system_dir: Path | None = None) -> EffectLibrary:
    extra = set(doc) - {"effect", "calibrate", "diagnosis", "instances", "candidates", "terms"}
    if extra:
        raise InputError(f"{source}: unknown table(s) {', '.join(sorted(extra))}; allowed: diagnosis, instances, "
                         f"candidates, calibrate, effect, terms")
    entries = doc.get("effect", [])
    marked = _marked(doc, source, system_dir)
    if not isinstance(entries, list) or not (entries or marked):
        raise InputError(f"{source}: no [[effect]] entries (and no [candidates] marked = true)")
    roles = _instances(doc, source)
    effects = [effect_from_spec(s, f"{source}, [[effect]] #{k + 1}: ", instances=roles)
               for k, s in enumerate(entries)]
    listed = {e.name for e in effects}
    effects += [e for e in marked if e.name not in listed]  # an [[effect]] of a marked name replaces it
    have = {e.name for e in effects}
    effects = [e for e in effects if e.name in listed or all(r in have for r in e.requires)]
    names = [e.name for e in effects]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"{source}: effect name(s) {', '.join(map(repr, dup))} appear more than once")
    for e in effects:
        for r in e.requires:
            if r not in names:
                raise InputError(f"{source}: effect {e.name!r} requires {r!r}, which is not in the library "
                                 f"({', '.join(names)})")
    cals = [_calibration_from_spec(s, f"{source}, [[calibrate]] #{k + 1}: ")
            for k, s in enumerate(doc.get("calibrate", []))]
    settings = doc.get("diagnosis", {})
    if not isinstance(settings, Mapping):
        raise InputError(f"{source}: [diagnosis] must be a table, got {settings!r}")
    extra = set(settings) - _SETTINGS
    if extra:
        raise InputError(f"{source}, [diagnosis]: unknown key(s) {', '.join(sorted(extra))}; allowed: "
                         f"{', '.join(sorted(_SETTINGS))}")
    settings = dict(settings)
    if "terms" in doc:  # the data-driven step's settings (stewartsim.diagnosis.terms.TermsConfig), checked now
        from stewartsim.diagnosis.config import terms_config

        if not isinstance(doc["terms"], Mapping):
            raise InputError(f"{source}: [terms] must be a table, got {doc['terms']!r}")
        terms_config(doc["terms"], f"{source}, [terms]")
        settings["terms"] = dict(doc["terms"])
    return EffectLibrary(tuple(effects), tuple(cals), settings, source)


def load_effects(path: str | Path) -> EffectLibrary:
    """Read a system's ``effects.toml`` (schema in the module docstring).

    Raises
    ------
    InputError
        For a missing file, invalid TOML, an unknown key or template, bad bounds or step; the
        message names the file, the entry and the bad value.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"effects file {path} does not exist")
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"effects file {path} is not valid TOML: {exc}") from None
    return _library_from_doc(doc, str(path), path.parent)


def library_for_system(system_dir: str | Path) -> EffectLibrary:
    """The library of a system: ``<system_dir>/effects.toml`` (or the TOML given).

    Raises
    ------
    InputError
        When the system has no ``effects.toml`` (every system ``stewartsim diagnose``
        accepts has one), or for any error :func:`load_effects` finds.
    """
    d = Path(system_dir)
    f = d / "effects.toml" if d.is_dir() or d.suffix != ".toml" else d
    if not f.exists():
        if (d / "SystemStructure.ssd").exists():  # the library is what the FMUs can express
            return _library_from_doc({"candidates": {"marked": True}}, f"{d / 'SystemStructure.ssd'} (marks)", d)
        raise InputError(f"system {d.name!r} has no effect library: write {f} (schema: "
                         f"stewartsim.diagnosis.effects)")
    return load_effects(f)
