"""The tuning job: metrics of the present gains, the gain search, and the co-simulation of both.

Call order::

    plan = load_tune_file("systems/<name>/tune.toml")      # stewartsim.tuning.spec
    setup = loop_from_system("systems/<name>", leg=plan.leg)  # stewartsim.tuning.system
    outcome = tune_system(setup, plan)                      # search, then verify
    write_report(outcome, "results/tuning/<name>")          # stewartsim.tuning.report

:func:`tune_system` searches the gains on the SPEC tightened by its margin
(:mod:`stewartsim.tuning.search`), rechecks the optimum on the exact discrete model, and
runs the present and the tuned gains in the co-simulation (:mod:`stewartsim.tuning.verify`;
the runs reuse their FMU instances, :func:`~stewartsim.tuning.runs.reuse_executions`).
A :class:`Reference` (a study's published gains, from ``stewartsim.studies.<name>.tuning``)
adds the comparison with them.

Exit statuses (:attr:`TuneOutcome.exit_status`): 0 tuned and verified; 1 the
co-simulation with the limits off contradicts the SPEC the model meets (no .ssv is
written); 3 the SPEC is infeasible (the report names the goal; no gains are written).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Protocol

from stewartsim.errors import EXIT_INFEASIBLE, InputError
from stewartsim.tuning.metrics import loop_metrics
from stewartsim.tuning.runs import heave_map, reuse_executions
from stewartsim.tuning.search import SearchResult, infeasible_message, search_gains
from stewartsim.tuning.spec import TunePlan, check_spec
from stewartsim.tuning.system import LoopSetup
from stewartsim.tuning.verify import GainSetResult, evaluate_gains, step_duration, verdict

__all__ = ["Reference", "TuneOutcome", "tune_system"]


class Reference(Protocol):
    """Published gains that a tuning is compared with (a study's, e.g. a bench's paper).

    ``figures`` computes the comparison (model figures of the published gains on the
    system's loop and their co-simulated step, with the paper's numbers beside them);
    ``report_lines`` writes it as markdown for ``report.md``.
    """

    def figures(self, setup: LoopSetup, plan: TunePlan, current: GainSetResult, duration: float,
                heave=None) -> dict:
        """The comparison's numbers (JSON types), for ``tuning.json``'s ``reference``."""

    def report_lines(self, figures: dict) -> list[str]:
        """The comparison as markdown lines."""


@dataclass
class TuneOutcome:
    """Everything :func:`stewartsim.tuning.report.write_report` needs.

    Attributes
    ----------
    setup : LoopSetup
    plan : TunePlan
    result : SearchResult
        Of the search on the tightened SPEC.
    feasible : bool
    message : str
        One line: the tuned gains, or the infeasible goals.
    unmet : tuple of str
        Goals that cannot be met (infeasible SPEC).
    current, tuned : GainSetResult (tuned None when infeasible)
    reference : dict or None
        :meth:`Reference.figures` of the published gains compared with (None: none).
    exit_status : int
    checksums : dict of str to str
        FMU SHA-256 by component.
    verification : str
        The sentence of :func:`~stewartsim.tuning.verify.verdict`.
    comparison : Reference or None
        What made ``reference`` (it writes the report's section).
    """

    setup: LoopSetup
    plan: TunePlan
    result: SearchResult
    feasible: bool
    message: str
    unmet: tuple[str, ...]
    current: GainSetResult
    tuned: GainSetResult | None
    reference: dict | None
    exit_status: int
    checksums: dict[str, str] = field(default_factory=dict)
    verification: str = ""
    comparison: Reference | None = None


def _search(setup: LoopSetup, plan: TunePlan, log):
    """The search on the tightened SPEC; ``(result, tuned design or None, message, unmet)``."""
    bounds = {}
    for name, pair in plan.bounds.items():
        if name not in setup.tunable:
            raise InputError(f"{plan.path}: cannot tune {name!r}: the tunable parameters of the "
                             f"{setup.kind} loop of {setup.name!r} are {sorted(setup.tunable)}")
        bounds[setup.tunable[name]] = pair
    spec = plan.spec
    tight = spec.tightened(plan.margin)
    log(f"{setup.name}: {setup.kind} loop of leg {setup.leg}; searching {sorted(plan.bounds)}")
    result = search_gains(setup.design, tight, bounds, model=plan.model, seed=plan.seed,
                          maxiter=plan.maxiter, popsize=plan.popsize)
    tuned_design = None
    if result.feasible:
        tuned_design = result.design
        exact = check_spec(loop_metrics(tuned_design.discrete(), spec.signals), spec)
        if not exact.passed:  # a Pade search whose optimum the exact model rejects
            result = dataclasses.replace(result, feasible=False, unmet=exact.failed)
            tuned_design = None
    if tuned_design is not None:
        message = "SPEC met: " + ", ".join(f"{k} = {v:.6g}" for k, v in setup.gains(tuned_design).items())
        unmet: tuple[str, ...] = ()
    else:
        message = infeasible_message(result, spec, tight, plan.margin)
        unmet = tuple(result.unmet)
    log(message)
    return result, tuned_design, message, unmet


def tune_system(setup: LoopSetup, plan: TunePlan, log=None,
                reference: Reference | None = None) -> TuneOutcome:
    """Metrics of the present gains, gain search, co-simulation of both; see the module docstring.

    Parameters
    ----------
    setup : LoopSetup
    plan : TunePlan
    log : callable, optional
        ``log(message)`` for progress lines.
    reference : Reference, optional
        Published gains to compare with (``plan.reference`` names the study).

    Returns
    -------
    TuneOutcome
        ``exit_status`` 0, 1 or 3 (see the module docstring).

    Raises
    ------
    InputError
        Bounds on a parameter that is not tunable.
    SlaveError
        An FMU failed during a run.
    """
    log = log or (lambda message: None)
    result, tuned_design, message, unmet = _search(setup, plan, log)
    spec = plan.spec
    designs = [setup.design] + ([tuned_design] if tuned_design is not None else [])
    duration = step_duration(setup, plan, designs)
    heave = None
    with reuse_executions():   # every co-simulation below resets kept FMU instances
        if setup.drive == "trajectory":
            sc = spec.signals
            heave = heave_map(setup, max(plan.large_step_factor * sc.step_amplitude, sc.step_amplitude,
                                         sc.sine_amplitude))
        current = evaluate_gains(setup, plan, "current", setup.design, duration, log, heave)
        tuned = (evaluate_gains(setup, plan, "tuned", tuned_design, duration, log, heave)
                 if tuned_design is not None else None)
        figures = reference.figures(setup, plan, current, duration, heave) if reference is not None else None
    if tuned is None:
        status, verification = EXIT_INFEASIBLE, "not tuned: " + message
    else:
        status, verification = verdict(tuned)
    any_run = next(iter(list(current.runs.values()) + (list(tuned.runs.values()) if tuned else [])), None)
    checksums = ({c: v["sha256"] for c, v in any_run.metadata["components"].items()}
                 if any_run is not None else {})
    return TuneOutcome(setup, plan, result, tuned is not None, message, unmet, current, tuned,
                       figures, status, checksums, verification, reference)
