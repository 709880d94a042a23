"""What a diagnosis found: per-signal errors, candidates, steps, the unexplained residual, the whole result."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stewartsim.data.residuals import rmse
from stewartsim.diagnosis.config import DiagnosisConfig

__all__ = ["SignalErrors", "Candidate", "StepResult", "Unexplained", "Diagnosis"]


@dataclass(frozen=True)
class SignalErrors:
    """Errors of one compared signal on one part of the record.

    Attributes
    ----------
    signal : str
    rmse : float
        In the signal's SI unit.
    relative_error : float
        ``100 ||y - yhat|| / ||y||``, percent.
    fit : float
        ``100 (1 - ||y - yhat|| / ||y - mean y||)``, percent.
    ljung_box_p : float
    n_eff : float
        Effective sample size of the residual.
    """

    signal: str
    rmse: float
    relative_error: float
    fit: float
    ljung_box_p: float
    n_eff: float

    def to_dict(self) -> dict:
        return {"rmse": self.rmse, "relative_error_percent": self.relative_error, "fit_percent": self.fit,
                "ljung_box_p": self.ljung_box_p, "n_eff": self.n_eff}


@dataclass
class Candidate:
    """One candidate of one round: screening and, if fitted, the fit and the acceptance tests.

    Attributes
    ----------
    effect : str
    explained : float
        Fraction of the residual energy its sensitivity explains beyond the model's own.
    linear_estimate : tuple of float
        Magnitudes from the screening regression, SI.
    status : str
        "accepted", "rejected: <reasons>", "fitted, not the best", "not fitted",
        "indistinguishable from ...", "not in this simulator", "requires ...".
    estimate : tuple of float or None
    train_ratio : float or None
        Train weighted MSE after / before.
    heldout_improvement : float or None
        Fraction of the held-out weighted MSE removed.
    heldout_t : float or None
        Its significance against the noise floor.
    delta_bic : float or None
    """

    effect: str
    explained: float = 0.0
    linear_estimate: tuple = ()
    status: str = "not fitted"
    estimate: tuple | None = None
    train_ratio: float | None = None
    heldout_improvement: float | None = None
    heldout_t: float | None = None
    delta_bic: float | None = None

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass
class StepResult:
    """One step of the diagnosis: the model after it and its errors.

    Attributes
    ----------
    index : int
    kind : str
        "nominal", "calibration", "effect" (added), "removal" (an earlier effect taken out
        again because the later ones make it superfluous) or "refit" (the same effects
        refitted, a whole-period grid searched together with the rest; `reason` says what moved).
    effect : str or None
    title : str
    labels : tuple of str
        Component names of the estimate.
    estimate : tuple of float
        SI.
    ci95 : tuple of (float, float)
    unit, display_unit : str
    display_scale : float
    values : dict of str -> float
        Every parameter the model sets differently from the system (SI).
    calibration : dict of str -> float
        Calibrated parameter -> value.
    magnitudes : dict of str -> tuple of float
        Every effect in the model after this step (all are refitted with each new one), SI.
    train, heldout, test : dict of str -> SignalErrors
        On the fit, the selection (acceptance) and the test part of the record.
    bic : float
        Sum over signals of ``n_eff ln(RSS / n)`` plus ``k ln(sum n_eff)`` (train, n_eff of this model).
    heldout_improvement, heldout_t, delta_bic : float or None
        The acceptance tests against the previous step.
    screening : list of Candidate
        The round that led to this step.
    equivalents : list of str
        Candidates the data cannot tell apart from this effect.
    figures : dict of str -> dict
        Figures a study extension computed for this step (extension name -> figure name
        -> value, see :mod:`stewartsim.diagnosis.extension`); in :meth:`to_dict` each
        extension's figures sit under its name.
    reason : str
        Why an effect was removed again; what a refit moved.
    """

    index: int
    kind: str
    effect: str | None
    title: str
    labels: tuple = ()
    estimate: tuple = ()
    ci95: tuple = ()
    unit: str = ""
    display_unit: str = ""
    display_scale: float = 1.0
    values: dict = field(default_factory=dict)
    calibration: dict = field(default_factory=dict)
    magnitudes: dict = field(default_factory=dict)
    train: dict = field(default_factory=dict)
    heldout: dict = field(default_factory=dict)
    test: dict = field(default_factory=dict)
    bic: float = float("nan")
    heldout_improvement: float | None = None
    heldout_t: float | None = None
    delta_bic: float | None = None
    screening: list = field(default_factory=list)
    equivalents: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)
    reason: str = ""

    def to_dict(self) -> dict:
        out = self._fields()
        for name, figures in self.figures.items():
            if name in out:
                raise ValueError(f"a study extension named {name!r} would overwrite the step's {name!r}")
            out[name] = figures
        return out

    def _fields(self) -> dict:
        return {"index": self.index, "kind": self.kind, "effect": self.effect, "title": self.title,
                "reason": self.reason,
                "labels": list(self.labels), "estimate": list(self.estimate),
                "ci95": [list(c) for c in self.ci95], "unit": self.unit, "values": self.values,
                "calibration": self.calibration,
                "magnitudes": {k: list(v) for k, v in self.magnitudes.items()},
                "train": {k: v.to_dict() for k, v in self.train.items()},
                "heldout": {k: v.to_dict() for k, v in self.heldout.items()},
                "test": {k: v.to_dict() for k, v in self.test.items()},
                "ljung_box_p": {k: v.ljung_box_p for k, v in self.train.items()},
                "bic": self.bic, "heldout_improvement": self.heldout_improvement, "heldout_t": self.heldout_t,
                "delta_bic": self.delta_bic, "equivalents": self.equivalents,
                "screening": [c.to_dict() for c in self.screening]}


@dataclass(frozen=True)
class Unexplained:
    """A residual left that no effect of the library explains, and its signature.

    Attributes
    ----------
    signal : str
    rmse, noise_floor : float
        SI.
    ljung_box_p : float
    sign_step : float
        ``mean(r | v > 0) - mean(r | v < 0)``, SI.
    speed_spread : float
        Largest minus smallest mean over the speed bins, SI.
    position_spread : float
        Largest minus smallest mean over the position bins, SI.
    cross_input : str
    cross_lag : int
        Samples; lag of the largest cross-correlation with an input.
    cross_peak : float
    dominant_frequency : float
        Hz; peak of the residual's spectrum.
    text : str
        The signature in words.
    """

    signal: str
    rmse: float
    noise_floor: float
    ljung_box_p: float
    sign_step: float
    speed_spread: float
    position_spread: float
    cross_input: str
    cross_lag: int
    cross_peak: float
    dominant_frequency: float
    text: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class Diagnosis:
    """Everything :func:`diagnose` found.

    Attributes
    ----------
    system : str
    signals : tuple of str
        Compared outputs.
    steps : list of StepResult
        Nominal, calibration (if any), then one per accepted effect.
    rounds : list of list of Candidate
        Every screening round, the last one included (where nothing was accepted).
    stop_reason : str
    unexplained : list of Unexplained
    nominal_report, final_report : dict of str -> ResidualReport
        Full-record diagnostics of the first and the last model.
    time : ndarray, shape (n,), s
    measured, nominal_outputs, final_outputs : dict of str -> ndarray
    n_train : int
        Samples of the fit part.
    n_select : int or None
        Where the test part starts (the selection part is ``n_train:n_select``); None: no test part.
    noise : dict of str -> float
        Noise floor per signal, SI.
    weights : dict of str -> float
        Residual scale per signal (its noise floor), SI.
    elapsed : float, s
    n_simulations, n_failed : int
    notes : list of str
    metadata : dict
        System, FMU checksums and the like from the simulator.
    terms : TermsResult or None
        The data-driven step on what was left unexplained (:mod:`stewartsim.diagnosis.terms`).
    input_paths : list of dict
        The input-path candidates (unmapped columns at additive inputs,
        :mod:`stewartsim.diagnosis.inputs`); empty when the record has none.
    """

    system: str
    signals: tuple
    steps: list
    rounds: list
    stop_reason: str
    unexplained: list
    nominal_report: dict
    final_report: dict
    time: np.ndarray
    measured: dict
    nominal_outputs: dict
    final_outputs: dict
    n_train: int
    noise: dict
    weights: dict
    elapsed: float
    n_simulations: int
    n_failed: int
    notes: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    config: DiagnosisConfig | None = None
    runs_by_phase: dict = field(default_factory=dict)
    n_select: int | None = None
    terms: object = None  # TermsResult of the data-driven step (stewartsim.diagnosis.terms), or None
    input_paths: list = field(default_factory=list)

    @property
    def accepted(self) -> list[StepResult]:
        """The effect steps of the effects in the final model, in the order they were added."""
        return [s for s in self.steps if s.kind == "effect" and s.effect in self.final.magnitudes]

    @property
    def effects(self) -> list[str]:
        """Effects in the final model."""
        return [s.effect for s in self.accepted]

    @property
    def final(self) -> StepResult:
        return self.steps[-1]

    def estimate(self, effect: str) -> tuple:
        """Final estimate of `effect` (the last step refits every accepted effect)."""
        if effect in self.final.magnitudes:
            return tuple(self.final.magnitudes[effect])
        raise KeyError(f"effect {effect!r} was not accepted; accepted: {self.effects}")

    def rmse_reduction(self, signal: str, part: str = "all") -> float:
        """``1 - RMSE(final) / RMSE(nominal)`` of `signal` over the whole record, or one part.

        `part`: "all", "train", "heldout" (everything after the train part), "select" (the
        acceptance part) or "test" (the last part, used for nothing else; "heldout" when the
        diagnosis had no test part).
        """
        c = self.n_select if self.n_select is not None and self.n_select < self.time.size else None
        if part == "test" and c is None:
            part = "heldout"
        sl = {"all": slice(None), "train": slice(0, self.n_train), "heldout": slice(self.n_train, None),
              "select": slice(self.n_train, c), "test": slice(c, None)}[part]
        y = self.measured[signal][sl]
        return 1.0 - rmse(y, self.final_outputs[signal][sl]) / rmse(y, self.nominal_outputs[signal][sl])

    def to_dict(self) -> dict:
        return {"system": self.system, "signals": list(self.signals), "stop_reason": self.stop_reason,
                "effects": self.effects,
                "final_estimates": {s.effect: list(self.estimate(s.effect)) for s in self.accepted},
                "steps": [s.to_dict() for s in self.steps],
                "rounds": [[c.to_dict() for c in r] for r in self.rounds],
                "unexplained": [u.to_dict() for u in self.unexplained],
                "nominal_residual": {k: v.to_dict() for k, v in self.nominal_report.items()},
                "final_residual": {k: v.to_dict() for k, v in self.final_report.items()},
                "n_samples": int(self.time.size), "n_train": self.n_train, "n_select": self.n_select, "noise_floor": self.noise,
                "weights": self.weights, "elapsed_s": self.elapsed, "n_simulations": self.n_simulations,
                "n_failed": self.n_failed, "runs_by_phase": self.runs_by_phase, "notes": self.notes,
                "metadata": self.metadata,
                "config": None if self.config is None else dict(self.config.__dict__),
                **({} if self.terms is None else {"terms": self.terms.to_dict()}),
                **({"input_paths": self.input_paths} if self.input_paths else {})}
