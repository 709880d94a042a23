"""Settings of a diagnosis: what counts as white, as an improvement, as indistinguishable; how hard to fit."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from stewartsim.errors import InputError

__all__ = ["DiagnosisConfig", "check_config", "SETTING_FIELDS", "config_from_settings", "terms_config"]


@dataclass(frozen=True)
class DiagnosisConfig:
    """Settings of :func:`diagnose`.

    Attributes
    ----------
    train_fraction : float
        First part of the record for fitting; the rest is held out: the selection part (the
        acceptance tests) up to the test part.
    test_fraction : float
        Last part of the record, used for nothing but the "after" figures of the report
        (never to fit, never to accept); 0 scores on the selection part.
    alpha : float
        The residual counts as white when every compared signal's Ljung-Box p > alpha.
    max_effects : int
        Effects added at most.
    n_fit : int
        Candidates fitted per round (the best-ranked ones).
    fit_ratio : float
        A candidate is fitted only if it screens at least ``fit_ratio`` times the best one.
    min_screen : float
        Candidates explaining less of the residual energy are not fitted.
    min_improvement : float
        Held-out mean squared error (weighted) must drop by at least this fraction.
    z : float
        One-sided significance of the held-out improvement against the noise floor (see
        :func:`stewartsim.diagnosis.acceptance.compare`).
    collinear : float
        R^2 of a candidate's sensitivity on the model's above which it is indistinguishable.
    noise_factor : float
        A residual with RMSE below ``noise_factor`` times its noise floor is at the floor.
    max_nfev : int
        Function evaluations per least-squares fit.
    diff_step : float
        Relative finite-difference step of the fit (on magnitudes scaled by their step).
    tol : float
        ``ftol``, ``xtol`` and ``gtol`` of the least-squares fit.
    skip : int
        Samples at the start of the record kept out of every residual.
    lags : int or None
        Ljung-Box lags (default ``min(20, n // 5)``).
    max_lag : int
        Cross-correlation lags, samples.
    sparse_above : int
        With more candidate columns than this, the screening selects sparsely
        (:mod:`~stewartsim.diagnosis.selection`); with fewer, every candidate is ranked by
        what it explains alone.
    sparse_atoms : int
        Columns the sparse selection picks at most per round.
    group_cosine : float
        Candidates whose sensitivities have a larger |cosine| cannot be told apart.
    """

    train_fraction: float = 0.7
    test_fraction: float = 0.15
    alpha: float = 0.05
    max_effects: int = 4
    n_fit: int = 3
    fit_ratio: float = 0.2
    min_screen: float = 1e-3
    min_improvement: float = 0.02
    z: float = 2.0
    collinear: float = 0.995
    noise_factor: float = 1.2
    max_nfev: int = 40
    diff_step: float = 1e-3
    tol: float = 1e-6
    skip: int = 0
    lags: int | None = None
    max_lag: int = 50
    sparse_above: int = 12
    sparse_atoms: int = 8
    group_cosine: float = 0.98

    @classmethod
    def quick(cls, **kw) -> "DiagnosisConfig":
        """Fewer candidates fitted per round and shorter fits (``--quick``)."""
        base = dict(n_fit=2, max_nfev=20, fit_ratio=0.5, tol=1e-5)
        base.update(kw)
        return cls(**base)


#: ``[diagnosis]`` keys of an effects file that set a :class:`DiagnosisConfig` field (name -> type)
SETTING_FIELDS = {"train_fraction": float, "test_fraction": float, "alpha": float, "max_effects": int,
                  "min_improvement": float, "sparse_above": int, "sparse_atoms": int, "group_cosine": float}


def config_from_settings(settings: dict, base: DiagnosisConfig | None = None, *, dt: float | None = None,
                         skip_s: float | None = None) -> DiagnosisConfig:
    """`base` with the ``[diagnosis]`` settings of an effects file applied (and checked).

    Parameters
    ----------
    settings : dict
        The library's ``[diagnosis]`` table: ``train_fraction``, ``alpha``, ``max_effects``,
        ``min_improvement`` (as in :class:`DiagnosisConfig`) and ``skip`` (s, the start of the
        record kept out of every residual).
    base : DiagnosisConfig, optional
        Default ``DiagnosisConfig()``.
    dt : float, optional
        Sample interval of the record, s; needed when a skip is given.
    skip_s : float, optional
        Start skipped, s; wins over the settings' ``skip`` (the command line's ``--skip``).

    Raises
    ------
    InputError
        A setting of the wrong type or out of range, naming it.

    Examples
    --------
    >>> c = config_from_settings({"max_effects": 0, "alpha": 0.01, "skip": 0.5}, dt=0.01)
    >>> c.max_effects, c.alpha, c.skip
    (0, 0.01, 50)
    """
    from dataclasses import replace

    cfg = base or DiagnosisConfig()
    changes = {}
    for key, kind in SETTING_FIELDS.items():
        if settings.get(key) is None:
            continue
        value = settings[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not float(value).is_integer()):
            raise InputError(f"[diagnosis] {key} must be a{'n integer' if kind is int else ' number'}, got {value!r}")
        changes[key] = kind(value)
    skip = skip_s if skip_s is not None else settings.get("skip")
    if skip is not None:
        if isinstance(skip, bool) or not isinstance(skip, (int, float)) or not skip >= 0:
            raise InputError(f"[diagnosis] skip (s) must be a number >= 0, got {skip!r}")
        if dt is None or not dt > 0:
            raise InputError("a skip in seconds needs the record's sample interval")
        changes["skip"] = int(round(float(skip) / dt))
    return check_config(replace(cfg, **changes))


def check_config(config: DiagnosisConfig) -> DiagnosisConfig:
    """Raise InputError quoting the first setting out of range; return `config`."""
    c = config
    checks = [("train_fraction", 0.0 < c.train_fraction < 1.0, "in (0, 1)"),
              ("test_fraction", 0.0 <= c.test_fraction < 1.0 - c.train_fraction,
               f"in [0, 1 - train_fraction) = [0, {1.0 - c.train_fraction:g})"),
              ("alpha", 0.0 < c.alpha < 1.0, "in (0, 1)"),
              ("max_effects", c.max_effects >= 0, ">= 0"), ("n_fit", c.n_fit >= 1, ">= 1"),
              ("fit_ratio", 0.0 <= c.fit_ratio <= 1.0, "in [0, 1]"),
              ("min_screen", c.min_screen >= 0.0, ">= 0"),
              ("min_improvement", 0.0 <= c.min_improvement < 1.0, "in [0, 1)"),
              ("z", c.z >= 0.0, ">= 0"), ("collinear", 0.0 < c.collinear <= 1.0, "in (0, 1]"),
              ("noise_factor", c.noise_factor >= 1.0, ">= 1"), ("max_nfev", c.max_nfev >= 1, ">= 1"),
              ("diff_step", 0.0 < c.diff_step < 1.0, "in (0, 1)"), ("tol", 0.0 < c.tol < 1.0, "in (0, 1)"), ("skip", c.skip >= 0, ">= 0"),
              ("max_lag", c.max_lag >= 1, ">= 1"), ("sparse_above", c.sparse_above >= 0, ">= 0"),
              ("sparse_atoms", c.sparse_atoms >= 1, ">= 1"), ("group_cosine", 0.0 < c.group_cosine <= 1.0, "in (0, 1]")]
    for name, ok, want in checks:
        if not ok:
            raise InputError(f"diagnosis setting {name} must be {want}, got {getattr(c, name)!r}")
    return c


def terms_config(table: Mapping, source: str = "[terms]") -> "TermsConfig":
    """A :class:`~stewartsim.diagnosis.terms.TermsConfig` from the ``[terms]`` table of an effects file (keys: its fields).

    Raises
    ------
    InputError
        An unknown key, or a value of the wrong type or out of range, naming the key and `source`.

    Examples
    --------
    >>> terms_config({"max_terms": 1, "pitch_range": [0.01, 0.2]}).pitch_range
    (0.01, 0.2)
    """
    from dataclasses import fields

    from stewartsim.diagnosis.terms import TermsConfig

    kinds = {f.name: type(f.default) for f in fields(TermsConfig)}
    extra = sorted(set(table) - set(kinds))
    if extra:
        raise InputError(f"{source}: unknown key(s) {', '.join(extra)}; allowed: {', '.join(kinds)}")
    out = {}
    for key, value in table.items():
        kind = kinds[key]
        if kind is tuple:
            ok = (isinstance(value, list) and value and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                             and math.isfinite(x) and x > 0 for x in value)
                  and (key != "pitch_range" or (len(value) == 2 and value[0] < value[1])))
            if not ok:
                raise InputError(f"{source}: {key} must be a list of positive numbers"
                                 f"{' [shortest, longest]' if key == 'pitch_range' else ''}, got {value!r}")
            out[key] = tuple(float(x) for x in value)
            continue
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not number or (kind is int and not float(value).is_integer()) or not math.isfinite(value) or value < 0 \
                or (key == "pitch_ratio" and value <= 1):
            raise InputError(f"{source}: {key} must be a{'n integer' if kind is int else ' number'} >= 0"
                             f"{' (above 1)' if key == 'pitch_ratio' else ''}, got {value!r}")
        out[key] = kind(value)
    return TermsConfig(**out)
