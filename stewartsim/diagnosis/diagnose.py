"""Diagnosis: hold a model against measurements, trace the residual to the effects it lacks, add them.

:func:`diagnose` works on a :class:`~stewartsim.diagnosis.simulator.Simulator` — anything
with ``simulate(overrides, stop=None)`` returning the compared outputs on the record's
time grid — and a library of candidate effects (:mod:`stewartsim.diagnosis.effects`).

Call order (each step is recorded in the :class:`~stewartsim.diagnosis.result.Diagnosis`)::

    1. nominal run -> residual r = y - yhat per compared signal and its diagnostics
       (RMSE, relative error, fit %, Ljung-Box, cross-correlation with the inputs,
       binned residual against velocity sign, speed and position);
    2. calibration: the library's nominal parameters (mass, viscous friction) re-fitted;
    3. repeat:
       a. stop when every train residual is white (Ljung-Box p > alpha) or at its noise floor;
       b. screening (:mod:`~stewartsim.diagnosis.screening`): per candidate component one
          perturbed run gives the output sensitivity S; regressed with the model's own
          sensitivities against r it explains a fraction of the residual energy;
          candidates are ranked by it (a candidate whose S lies in the span of the
          model's is indistinguishable);
       c. the best few are fitted (:mod:`~stewartsim.diagnosis.fitting`) by closed-loop
          simulation-error minimisation (scipy.optimize.least_squares with bounds;
          whole-multiple search for effects with a resolution), jointly with the
          calibration and the effects already in;
       d. an effect is accepted (:mod:`~stewartsim.diagnosis.acceptance`) only if it lowers
          the held-out error (the time split of the MAP) beyond what the noise floor could
          do (a z-test of the change of the held-out squared error against the measurement
          noise) and by at least ``min_improvement``, AND lowers a BIC counted on the
          effective sample size; among those that pass, a basic effect (tier 1) goes
          before a refinement (an asymmetry), then the lower BIC wins; an earlier effect
          that the new one makes superfluous is taken out again;
       e. when nothing passes alone and the screening was sparse, its picks are fitted
          together in one least squares (:func:`_fit_support`); each that passes the tests
          when added last to the others goes in (two look-alikes, one of which the tests
          drop, are named as not told apart); when nothing passes, the loop ends;
    4. what remains is reported; a residual that is neither white nor at its noise floor
       is declared unexplained, with its signature.
    5. for an unexplained residual, data-driven terms (:mod:`~stewartsim.diagnosis.terms`):
       sparse regression over basis functions of the loop's own signals, described in
       words; they describe, they do not change the model.

SI inside; the markdown report (:mod:`~stewartsim.diagnosis.report`) shows display units.

Example
-------
A toy model ``y = (1 + gain) u + offset`` whose record has a gain error of 20 % it does
not declare; the library offers an offset and a gain error:

>>> import numpy as np
>>> from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec
>>> class Line:
...     outputs, n = ("m.y",), 400
...     def __init__(self, u): self.u = u
...     def supports(self, p): return p in ("m.offset", "m.gain")
...     def nominal(self, p): return 0.0
...     def simulate(self, overrides, stop=None):
...         y = (1 + overrides.get("m.gain", 0.0)) * self.u + overrides.get("m.offset", 0.0)
...         return {"m.y": y[:stop]}
>>> t = 0.01 * np.arange(400)
>>> u = np.sin(t)
>>> y = 1.2 * u + np.random.default_rng(0).normal(0.0, 1e-3, t.size)
>>> lib = EffectLibrary(tuple(effect_from_spec({"name": n, "parameters": {f"m.{n}": 1.0}, "step": 0.1,
...                                             "bounds": [-1.0, 1.0]}) for n in ("offset", "gain")))
>>> d = diagnose(Line(u), {"m.y": y}, lib, time=t)
>>> d.effects, round(d.estimate("gain")[0], 3)
(['gain'], 0.2)
"""

from __future__ import annotations

import math
import time as _time
from collections import OrderedDict
from typing import Mapping

import numpy as np

from stewartsim.data.residuals import rmse
from stewartsim.diagnosis import acceptance, fitting, screening
from stewartsim.diagnosis.config import DiagnosisConfig, config_from_settings, terms_config
from stewartsim.diagnosis.effects import Effect, EffectLibrary
from stewartsim.diagnosis.engine import Engine, Evaluation, Model
from stewartsim.diagnosis.extension import StudyExtension
from stewartsim.diagnosis.result import Candidate, Diagnosis, StepResult
from stewartsim.diagnosis.simulator import SimulationFailed, Simulator
from stewartsim.diagnosis.terms import TermsConfig, fit_terms
from stewartsim.report.markdown import fmt

__all__ = ["diagnose", "step_result"]


def diagnose(simulator: Simulator, measured: Mapping[str, np.ndarray], library: EffectLibrary, *, time,
             inputs: Mapping[str, np.ndarray] | None = None, config: DiagnosisConfig | None = None,
             progress: bool = False, system: str = "", extension: StudyExtension | None = None,
             metadata: dict | None = None, units: Mapping[str, str] | None = None, workers: int = 1,
             terms: TermsConfig | None = None) -> Diagnosis:
    """Find the effects of `library` that the measurement says the model lacks (see the module docstring).

    Parameters
    ----------
    simulator : Simulator
        The nominal model on the record's grid.
    measured : mapping of str -> ndarray, shape (n,)
        Compared output variable -> measured values, SI.
    library : EffectLibrary
        Candidates and calibrations.
    time : ndarray, shape (n,), s
    inputs : mapping of str -> ndarray, optional
        Measured inputs, for the cross-correlation of the residual (their rates are added).
    config : DiagnosisConfig, optional
    progress : bool
        Progress display (tqdm, stderr).
    system : str
        Name for the report.
    extension : StudyExtension, optional
        A study's hook: each step also gets its figures (``StepResult.figures``).
    metadata : dict, optional
        Carried into the result (system, checksums).
    units : mapping of str -> str, optional
        SI unit of each compared signal, for the words of the report.
    workers : int
        Processes that run simulations side by side (Jacobian columns, screening runs);
        1 runs everything here.
    terms : TermsConfig, optional
        The data-driven step (:mod:`~stewartsim.diagnosis.terms`) run on what is left
        unexplained; ``TermsConfig(max_terms=0)`` turns it off. Default: the library's
        ``[terms]`` table (:func:`~stewartsim.diagnosis.config.terms_config`), else the defaults.

    Returns
    -------
    Diagnosis
    """
    start = _time.perf_counter()
    if config is None:
        t = np.asarray(time, dtype=float)
        dt = float((t[-1] - t[0]) / (t.size - 1)) if t.size > 1 else None
        cfg = config_from_settings(library.settings, dt=dt)
    else:
        cfg = config
    if terms is None and library.settings.get("terms") is not None:  # the effects file's [terms] table
        terms = terms_config(library.settings["terms"], f"{library.source}, [terms]")
    eng = Engine(simulator, measured, library, cfg, time, inputs or {}, progress, workers)
    eng.units = dict(units or {})
    try:
        nominal = _nominal(eng)
        steps = [step_result(eng, 0, "nominal", nominal, extension=extension)]
        current = _calibrate(eng, nominal, steps, extension)
        rounds: list[list[Candidate]] = []
        while True:
            stop = _stop_reason(eng, current, rounds)
            if stop:
                break
            eng.current_model = current.model
            cands, perp = screening.screen(eng, current)
            rounds.append(cands)
            ranked = sorted((c for c in cands if c.status == "screened"), key=lambda c: -c.explained)
            if not ranked:
                stop = "no candidate left that the data can tell from the model"
                break
            chosen = _fit_candidates(eng, current, _to_fit(eng, ranked, perp))
            if chosen is None:
                joint = _fit_support(eng, current, ranked, perp)  # the sparse screening's picks, fitted together
                if joint:
                    for c, ev, tests in joint:
                        c.status = "accepted (fitted jointly with the sparse screening's other picks)"
                        ci = fitting.intervals(eng, ev)
                        steps.append(step_result(eng, len(steps), "effect", ev, effect=library[c.effect], ci=ci,
                                                 screening=cands, tests=tests, extension=extension))
                        current = ev
                    continue
                stop = "nothing more helps: no fitted candidate passes the held-out and BIC tests"
                break
            c, ev, tests = chosen
            c.status = "accepted"
            equivalents = [x.effect for x in ranked if x is not c and screening.equivalent(eng, x.effect, c.effect, perp)]
            current = ev
            ci = fitting.intervals(eng, ev)
            steps.append(step_result(eng, len(steps), "effect", ev, effect=library[c.effect], ci=ci,
                                     screening=cands, tests=tests, equivalents=equivalents, extension=extension))
            current = _recheck(eng, current, c.effect, ci, steps, extension)
        current = _simplify(eng, current, steps, extension)
        from stewartsim.diagnosis import refine as _refine  # imports this module: here, not at the top
        current = _refine.refine(eng, current, steps, extension)  # backward elimination, look-alike swaps
        current = _refit_grids(eng, current, steps, extension)
        left = acceptance.unexplained(eng, current)
        found = fit_terms(eng, current, [u.signal for u in left], terms)  # data-driven terms (terms.py)
        eng.set_phase("report")
        diag = Diagnosis(system=system, signals=eng.signals, steps=steps, rounds=rounds, stop_reason=stop,
                         unexplained=left, nominal_report=eng.report(nominal), terms=found,
                         final_report=eng.report(current), time=eng.time, measured=dict(eng.y),
                         nominal_outputs=nominal.outputs, final_outputs=current.outputs, n_train=eng.ntr,
                         n_select=eng.nsel,
                         noise=dict(eng.noise), weights=dict(eng.w), elapsed=_time.perf_counter() - start,
                         n_simulations=eng.n_sims, n_failed=eng.n_failed, notes=eng.notes,
                         metadata=dict(metadata or {}), config=cfg, runs_by_phase=dict(eng.phase_runs))
    finally:
        eng.close()
    return diag


def _nominal(eng: Engine) -> Evaluation:
    """The nominal run; sets the signal weights (each signal's noise floor) and returns it weighted.

    Weighting by the noise floor makes the train cost the likelihood of white measurement
    noise: a signal with a large nominal error is not down-weighted, so a correct fit
    brings every signal to its floor. A signal without a measurable floor (noise-free)
    falls back to its nominal train RMSE. A failed run later scores ten times the worst
    nominal signal. A start transient of the residual is noted (see :func:`_start_transient`).
    """
    model = Model(np.zeros(len(eng.cals)), OrderedDict())
    eng.set_phase("nominal")
    nominal = eng.evaluate(model)
    if nominal is None:
        raise SimulationFailed("the nominal run failed: " + "; ".join(eng.notes))
    a, b = eng.skip, eng.ntr
    worst = 1.0
    for s in eng.signals:
        e = rmse(eng.y[s][a:b], nominal.outputs[s][a:b])
        w = eng.noise[s] if math.isfinite(eng.noise[s]) and eng.noise[s] > 1e-6 * e else e
        if not w > 0:
            w = max(eng.noise[s], float(np.sqrt(np.mean(eng.y[s] ** 2)))) or 1.0
        eng.w[s] = w
        worst = max(worst, e / w)
    eng.fail_level = 10.0 * worst
    note = _start_transient(eng, nominal.outputs)
    if note:
        eng.notes.append(note)
    return eng.evaluate(model)


def _start_transient(eng: Engine, outputs: Mapping[str, np.ndarray]) -> str:
    """:func:`~stewartsim.diagnosis.acceptance.start_transient` of the nominal run on the train part."""
    return acceptance.start_transient(eng.y, outputs, eng.noise, eng.dt, eng.skip, eng.ntr)


def _calibrate(eng: Engine, nominal: Evaluation, steps: list, extension) -> Evaluation:
    """Re-fit the library's calibrations; kept (as step 1) when the train cost drops."""
    if not eng.cals:
        return nominal
    eng.set_phase("calibration")
    ev = fitting.fit(eng, nominal.model, eng.cal_slots())
    if ev is not None and ev.train_cost < nominal.train_cost:
        tests = acceptance.compare(eng, nominal, ev, 0)
        steps.append(step_result(eng, 1, "calibration", ev, tests=tests, extension=extension))
        return ev
    return nominal


def _stop_reason(eng: Engine, current: Evaluation, rounds: list) -> str:
    """Why the loop ends before another round, or "" to go on."""
    cfg = eng.cfg
    if acceptance.white(eng, current):
        return f"the residual is white (Ljung-Box p > {cfg.alpha:g} on every compared signal)"
    if acceptance.at_noise_floor(eng, current):
        return f"the residual is at its noise floor (RMSE <= {cfg.noise_factor:g} x noise on every signal)"
    if len(current.model.effects) >= cfg.max_effects:
        return f"{cfg.max_effects} effects added (max_effects)"
    if len(rounds) >= cfg.max_effects + len(eng.lib):
        return f"{len(rounds)} rounds (effects kept going in and out)"
    return ""


def _to_fit(eng: Engine, ranked: list[Candidate], perp: dict) -> list[Candidate]:
    """The best-ranked candidates to fit (``n_fit`` groups); of a group the linear screening cannot tell
    apart, the one listed first, or, after a sparse screening, each of them beside the others (the
    closed-loop fit and the BIC decide, :func:`_name_look_alikes`)."""
    cfg = eng.cfg
    alternatives = getattr(eng, "alternatives", {})  # look-alike -> the sparse screening's pick
    main = [c for c in ranked if c.effect not in alternatives]
    best = (main or ranked)[0].explained
    order = {e.name: k for k, e in enumerate(eng.lib)}
    to_fit: list[Candidate] = []
    done: set[str] = set()

    taken = []

    def take(c):
        taken.append(c)
        group = [x for x in ranked if x.effect not in done
                 and (x is c or screening.equivalent(eng, x.effect, c.effect, perp))]
        if alternatives:  # the sparse screening's look-alikes: each is fitted, the closed-loop fit decides
            for x in group:
                done.add(x.effect)
                to_fit.append(x)
            return
        rep = min(group, key=lambda x: order[x.effect])
        for x in group:
            done.add(x.effect)
            if x is not rep:
                x.status = f"not fitted: indistinguishable from {rep.effect} in this record"
                eng.notes.append(f"{rep.effect} and {x.effect} cannot be told apart on this record (R^2 of their "
                                 f"sensitivities above {cfg.collinear:g}); {rep.effect} is fitted, a result naming it "
                                 f"may be {x.effect}")
        to_fit.append(rep)

    for c in main:
        if c.effect in done:
            continue
        if len(taken) >= cfg.n_fit or c.explained < max(cfg.min_screen, cfg.fit_ratio * best):
            c.status = "not fitted (screens too low)"
            continue
        take(c)
    fitted = set(done)
    for c in ranked:  # the look-alikes of what is fitted, beside it (not counted in n_fit)
        if c.effect in done:
            continue
        if alternatives.get(c.effect) in fitted:
            take(c)
        else:
            c.status = "not fitted (screens too low)"
    return to_fit


def _fit_one(eng: Engine, current: Evaluation, e: Effect, c: Candidate) -> Evaluation | None:
    """`current` with `e` added, fitted jointly with the calibrations and the effects in."""
    eng.set_phase(f"fit {e.name}")
    m = current.model.copy()
    m.effects[e.name] = fitting.initial(e, c)
    slots = eng.slots_of(m, free=e.name)
    moves = eng.start_moves.get(e.name, {}) if e.resolution == 0 else {}
    for sl in slots:
        if sl.key in moves and sl.resolution == 0:
            m.set(sl, float(np.clip(m.get(sl) + moves[sl.key], sl.lo, sl.hi)))
    m = fitting.scan(eng, m, e)
    ev = fitting.fit(eng, m, slots)
    if moves and (ev is None or ev.train_cost > current.train_cost):
        ev = fitting.fit(eng, current.model.with_effect(e.name, fitting.initial(e, c)), slots)  # a bad start: plain one
    return ev


def _fit_candidates(eng: Engine, current: Evaluation, to_fit: list[Candidate]):
    """Fit `to_fit` tier by tier; the passing one with the lowest BIC of the lowest tier, or None.

    Returns
    -------
    (Candidate, Evaluation, dict) or None
        The chosen candidate, its fitted model and its acceptance tests.
    """
    library = eng.lib
    results = []
    for tier in sorted({library[c.effect].tier for c in to_fit}):
        for c in (x for x in to_fit if library[x.effect].tier == tier):
            e = library[c.effect]
            ev = _fit_one(eng, current, e, c)
            if ev is None:
                c.status = "fit failed (the run at the optimum failed)"
                continue
            tests = acceptance.compare(eng, current, ev, e.size)
            c.estimate = tuple(float(x) for x in ev.model.effects[e.name])
            if all(x == e.off for x in c.estimate):  # the gain is the other effects' refit, not this one
                tests["reasons"] = list(tests["reasons"]) + [f"its fit leaves it off ({e.off:g})"]
            c.train_ratio, c.heldout_improvement = tests["train_ratio"], tests["improvement"]
            c.heldout_t, c.delta_bic = tests["t"], tests["delta_bic"]
            c.status = ("rejected: " + "; ".join(tests["reasons"])) if tests["reasons"] else "passes"
            results.append((c, ev, tests))
        passing = [x for x in results if not x[2]["reasons"]]
        if passing:  # a basic effect that passes goes in before any refinement is fitted
            chosen = min(passing, key=lambda x: x[2]["delta_bic"])
            for other in passing:
                if other is not chosen:
                    other[0].status = f"passes, but {chosen[0].effect} lowers the BIC more"
            _name_look_alikes(eng, chosen, results)
            for x in to_fit:
                if library[x.effect].tier > tier:
                    x.status = f"not fitted: the basic effect {chosen[0].effect} (tier {tier}) goes first"
            return chosen
    return None


#: two look-alikes whose fitted BICs are closer than this cannot be told apart on the record
BIC_TIE = 10.0


def _name_look_alikes(eng: Engine, chosen: tuple, results: list[tuple]) -> None:
    """Say what the closed-loop fit made of the look-alikes of the linear screening: told apart
    (the chosen one's BIC lower by at least :data:`BIC_TIE`) or not (a result naming it may be the other)."""
    alternatives = getattr(eng, "alternatives", {})
    a = chosen[0].effect
    for c, _, tests in results:
        b = c.effect
        linked = (alternatives.get(b) == a or alternatives.get(a) == b
                  or (alternatives.get(a) is not None and alternatives.get(a) == alternatives.get(b)))
        if c is chosen[0] or not linked:
            continue
        gap = tests["delta_bic"] - chosen[2]["delta_bic"]
        if not tests["reasons"] and gap < BIC_TIE:
            eng.notes.append(f"{a} and {b} cannot be told apart on this record: both pass, their BICs are "
                             f"{gap:.3g} apart (< {BIC_TIE:g}); {a} is taken, a result naming it may be {b}")
        else:
            eng.notes.append(f"{a} and {b} look alike to the linear screening, but the closed-loop fit tells "
                             f"them apart: {a} lowers the BIC by {gap:.3g} more")


def _support(eng: Engine, ranked: list[Candidate]) -> list[Candidate]:
    """The sparse screening's picks on the short list, in the order picked (empty without a sparse screening).

    A pick that the record cannot tell from another one fitted (:func:`_to_fit`) stays out. A
    pick whose look-alikes were fitted beside it alone is replaced by the one of them whose fit
    left the least on the fit part (the linear screening's pick is not always the closed loop's).
    """
    by = {c.effect: c for c in ranked}
    alternatives = getattr(eng, "alternatives", {})
    eng.support_groups = {}  # pick -> its look-alikes (a joint fit may swap one in)
    out = []
    for n, _ in eng.sparse_support:
        if n not in by or by[n].status.startswith("not fitted: indistinguishable"):
            continue
        group = [by[x] for x in [n, *[o for o, lead in alternatives.items() if lead == n]] if x in by]
        fitted = [c for c in group if c.train_ratio is not None]
        best = min(fitted, key=lambda c: c.train_ratio) if fitted else by[n]
        if best not in out:
            out.append(best)
            eng.support_groups[best.effect] = [c for c in group if c is not best]
    return out


def _fit_joint(eng: Engine, current: Evaluation, members: list[Candidate], starts: dict) -> Evaluation | None:
    """`current` with every effect of `members` added, fitted in one least squares (with the calibrations and the effects in)."""
    lib = eng.lib
    eng.set_phase("fit " + " + ".join(c.effect for c in members))
    m = current.model.copy()
    for c in members:
        m.effects[c.effect] = np.array(starts.get(c.effect, fitting.initial(lib[c.effect], c)), dtype=float)
    for c in members:
        m = fitting.scan(eng, m, lib[c.effect])
    names = {c.effect for c in members}
    slots = eng.cal_slots()
    for nm in m.effects:
        slots += eng.effect_slots(nm, fixed_discrete=nm not in names)
    return fitting.fit(eng, m, slots)


def _look_alikes(ev: Evaluation, names: list[str]) -> dict:
    """How alike each pair of `names` is in the joint fit: pair -> the largest canonical correlation of their Jacobian blocks.

    The two effects' columns of the fit's Jacobian, the other fitted slots projected out;
    near 1, their estimates trade against each other.
    """
    fi = ev.fit_info or {}
    J, cont = (fi.get("info") or {}).get("jac"), fi.get("cont", [])
    out: dict = {}
    if J is None:
        return out
    cols = {n: [k for k, s in enumerate(cont) if s.kind == "eff" and s.name == n] for n in names}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ka, kb = cols[a], cols[b]
            if not ka or not kb:
                continue
            rest = [k for k in range(J.shape[1]) if k not in ka and k not in kb]
            A, B = J[:, ka], J[:, kb]
            if rest:
                Q = np.linalg.qr(J[:, rest])[0]
                A, B = A - Q @ (Q.T @ A), B - Q @ (Q.T @ B)
            if np.any(A) and np.any(B):
                qa, qb = np.linalg.qr(A)[0], np.linalg.qr(B)[0]
                out[(a, b)] = float(np.linalg.svd(qa.T @ qb, compute_uv=False).max())
    return out


def _joint_start(eng: Engine, current: Evaluation, members: list[Candidate], perp: dict) -> dict:
    """Start magnitudes of `members` from one regression of the residual on all their screening columns.

    Each candidate's own linear estimate explains the residual alone; added up, two that
    share part of it would count that part twice.
    """
    names = [c.effect for c in members if c.effect in perp]
    if len(names) < 2:
        return {}
    r0 = eng.train_vec(current.outputs)
    beta = np.linalg.lstsq(np.column_stack([perp[n] for n in names]), r0, rcond=None)[0]
    out, k = {}, 0
    for c in members:
        if c.effect not in perp:
            continue
        e = eng.lib[c.effect]
        b = beta[k:k + e.size]
        k += e.size
        start = Candidate(effect=c.effect, linear_estimate=tuple(float(e.off + x) for x in b))
        out[c.effect] = fitting.initial(e, start)
    return out


def _fit_support(eng: Engine, current: Evaluation, ranked: list[Candidate], perp: dict) -> list | None:
    """Fit the sparse screening's picks together when none passes alone; the ones each needed, or None.

    The support (``eng.sparse_support``, at most ``n_fit`` picks) is fitted jointly
    (:func:`_fit_joint`, started from one regression on all their columns); the joint model
    must lower the held-out error beyond the noise and by ``min_improvement`` against
    `current`. Then, weakest pick first, a member is dropped when adding it last to the others
    (refitted without it) fails :func:`~stewartsim.diagnosis.acceptance.compare` (held out and
    BIC, its own parameters counted). Each member left passes when added last.

    Returns
    -------
    list of (Candidate, Evaluation, dict) or None
        In the order picked: the model with the members up to this one (the last is the joint
        fit) and its tests against the one before.
    """
    members = _support(eng, ranked)[:eng.cfg.n_fit]
    if len(members) < 2:
        return None
    lib, cfg = eng.lib, eng.cfg
    fits: dict = {(): current}

    def fit_of(group):
        key = tuple(c.effect for c in group)
        if key not in fits:
            fits[key] = _fit_joint(eng, current, list(group), _joint_start(eng, current, list(group), perp))
        return fits[key]

    def passes(group):
        joint = fit_of(group)
        size = sum(lib[c.effect].size for c in group)
        tests = acceptance.compare(eng, current, joint, size) if joint is not None else None
        ok = tests is not None and tests["t"] > cfg.z and tests["improvement"] >= cfg.min_improvement
        return ok, joint, tests

    ok, joint, tests = passes(members)
    swaps = [(i, alt) for i, c in enumerate(members) for alt in eng.support_groups.get(c.effect, [])[:3]]
    for i, alt in swaps if not ok else ():  # a look-alike of one pick in its place (at most 3 per pick)
        trial = members[:i] + [alt] + members[i + 1:]
        t_ok, t_joint, t_tests = passes(trial)
        if t_ok:
            eng.notes.append(f"{' + '.join(c.effect for c in members)} fitted together fail the held-out tests; with "
                             f"{alt.effect} in place of its look-alike {members[i].effect} they pass")
            members, ok, joint, tests = trial, t_ok, t_joint, t_tests
            break
    if not ok:
        why = "the run failed" if tests is None else "; ".join(r for r in tests["reasons"] if not r.startswith("BIC"))
        for c in members:
            c.status += ("; fitted together with " + ", ".join(x.effect for x in members if x is not c)
                         + f": rejected too ({why})")
        return None
    together = [c.effect for c in members]
    alike = _look_alikes(joint, together)
    k = len(members) - 1
    while k >= 0 and members:
        c = members[k]
        without = fit_of([x for x in members if x is not c])
        back = acceptance.compare(eng, without, joint, lib[c.effect].size) if without is not None else None
        if back is not None and back["reasons"]:
            c.status = ("rejected when fitted together with " + ", ".join(n for n in together if n != c.effect)
                        + ": added last: " + "; ".join(back["reasons"]))
            for x in members:
                rho = alike.get((c.effect, x.effect), alike.get((x.effect, c.effect), 0.0))
                if x is not c and rho > cfg.group_cosine:
                    eng.notes.append(f"{x.effect} and {c.effect} cannot be told apart on this record (canonical "
                                     f"correlation {rho:.3f} of their columns in the joint fit; {c.effect} added "
                                     f"to {x.effect} fails the tests): a result naming {x.effect} may be {c.effect}")
            members = [x for x in members if x is not c]
            joint = without
            k = len(members) - 1
            continue
        if back is not None:
            c.train_ratio, c.heldout_improvement = back["train_ratio"], back["improvement"]
            c.heldout_t, c.delta_bic = back["t"], back["delta_bic"]
        k -= 1
    if not members:
        return None
    for (a, b), rho in alike.items():
        if rho > cfg.group_cosine and {a, b} <= {c.effect for c in members}:
            eng.notes.append(f"{a} and {b} are alike on this record (canonical correlation {rho:.3f} of their "
                             f"columns in the joint fit), yet told apart: each passes when added last to the other")
    eng.notes.append(f"{' + '.join(together)} fitted together (the sparse screening's picks; none passed alone): "
                     f"{', '.join(c.effect for c in members)} each pass the held-out and BIC tests when added last "
                     f"to the others")
    out, prev = [], current
    for i, c in enumerate(members):
        ev = joint if i == len(members) - 1 else fit_of(members[:i + 1])
        if ev is None:
            return None
        c.estimate = tuple(float(x) for x in joint.model.effects[c.effect])
        out.append((c, ev, acceptance.compare(eng, prev, ev, lib[c.effect].size)))
        prev = ev
    return out


def _recheck(eng: Engine, current: Evaluation, added: str, ci: dict, steps: list, extension) -> Evaluation:
    """Take out an earlier effect that the one just `added` makes superfluous (a "removal" step).

    Only effects within 10 standard deviations of off are rechecked (the others are plainly
    needed); one goes out when adding it back would fail the acceptance tests.
    """
    library = eng.lib
    weak = []
    for name in current.model.effects:
        e_ = library[name]
        if name == added or e_.resolution > 0:
            continue
        for j, v in enumerate(current.model.effects[name]):
            lo_, hi_ = ci.get(("eff", name, j), (math.nan, math.nan))
            sd = (hi_ - lo_) / (2 * fitting.Z95)
            if not abs(v - e_.off) > 10 * sd:
                weak.append(name)
                break
    for name in weak:
        eng.set_phase(f"recheck {name}")
        m = current.model.copy()
        del m.effects[name]
        ev_wo = fitting.fit(eng, m, eng.slots_of(m))
        if ev_wo is None:
            continue
        back = acceptance.compare(eng, ev_wo, current, library[name].size)
        if back["reasons"]:
            current = ev_wo
            step = step_result(eng, len(steps), "removal", ev_wo, screening=[], extension=extension)
            step.effect, step.title = name, f"{library[name].title} removed"
            step.reason = "adding it back: " + "; ".join(back["reasons"])
            step.heldout_improvement, step.heldout_t = -back["improvement"], -back["t"]
            step.delta_bic = -back["delta_bic"]
            steps.append(step)
    return current


def _simplify(eng: Engine, current: Evaluation, steps: list, extension) -> Evaluation:
    """Two effects of the model that one look-alike of theirs explains as well: replaced by it.

    After a sparse screening only (``eng.lookalike_pairs``). For two effects of the final model
    that are look-alikes of each other, or share one, each common look-alike not in the model
    (at most four) is fitted in their place; when the two fail the acceptance tests against the
    one (they do not pay for their extra parameters), the model takes the one: a removal step
    for each of the two and an effect step for it (a leg's joint height, not its joint radius
    plus its length offset).
    """
    pairs = getattr(eng, "lookalike_pairs", set())
    if not pairs:
        return current
    lib = eng.lib

    def near(n):
        return {x for p in pairs if n in p for x in p} - {n}

    names = [n for n in current.model.effects if lib[n].resolution == 0]
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if b not in near(a) and not near(a) & near(b):
                continue
            for c in sorted((near(a) | near(b)) - set(current.model.effects))[:4]:
                if lib[c].resolution > 0:
                    continue
                eng.set_phase(f"simplify {a} + {b} -> {c}")
                m = current.model.copy()
                del m.effects[a], m.effects[b]
                m.effects[c] = fitting.initial(lib[c], Candidate(effect=c))
                ev = fitting.fit(eng, m, eng.slots_of(m, free=c))
                if ev is None:
                    continue
                back = acceptance.compare(eng, ev, current, lib[a].size + lib[b].size - lib[c].size)
                if not back["reasons"]:
                    continue
                for gone in (a, b):
                    step = step_result(eng, len(steps), "removal", ev, screening=[], extension=extension)
                    step.effect, step.title = gone, f"{lib[gone].title} removed"
                    step.reason = f"{c} alone explains the record as well as {a} + {b}: " + "; ".join(back["reasons"])
                    steps.append(step)
                steps.append(step_result(eng, len(steps), "effect", ev, effect=lib[c], ci=fitting.intervals(eng, ev),
                                         screening=[], extension=extension))
                eng.notes.append(f"{a} + {b} replaced by {c}, their look-alike: one effect explains the record as "
                                 f"well as the two (" + "; ".join(back["reasons"]) + ")")
                return _simplify(eng, ev, steps, extension)
    return current


def _refit_grids(eng: Engine, current: Evaluation, steps: list, extension) -> Evaluation:
    """The final model refitted with every whole-period grid searched together with the rest (a "refit" step).

    A discrete effect (a delay in whole periods) is held while a later effect is fitted, so a
    delay fitted first can keep a value that made up for the effect still missing (3 ms for a
    4 ms delay beside Coulomb friction, which then comes out 20 % low). Kept when a grid value
    moves and the train cost falls; the step says what moved.
    """
    lib = eng.lib
    grids = [n for n in current.model.effects if lib[n].resolution > 0]
    if not grids or len(current.model.effects) < 2:
        return current
    eng.set_phase("refit with the grids free")
    ev = fitting.fit(eng, current.model, eng.slots_of(current.model, free=grids[0]))  # a grid free: all are
    if ev is None or not ev.train_cost < current.train_cost \
            or all(np.array_equal(ev.model.effects[n], current.model.effects[n]) for n in grids):
        return current
    moves = "; ".join(f"{n} {_fmt_values(current.model.effects[n], lib[n])} -> {_fmt_values(ev.model.effects[n], lib[n])}"
                      for n in ev.model.effects if not np.allclose(ev.model.effects[n], current.model.effects[n],
                                                                  rtol=1e-6, atol=0.0))
    step = step_result(eng, len(steps), "refit", ev, extension=extension)
    step.title = "every effect refitted, the whole-period grids searched together"
    step.reason = f"{moves} (train cost {current.train_cost:.4g} -> {ev.train_cost:.4g})"
    steps.append(step)
    eng.notes.append(f"final refit with the grids free: {moves}")
    return ev


def _fmt_values(values, effect: Effect) -> str:
    """Magnitudes of `effect` in its display unit, for the words of the report."""
    return ", ".join(fmt(v, scale=effect.display_scale) for v in values) + f" {effect.display_unit or effect.unit}"


def step_result(eng: Engine, index: int, kind: str, ev: Evaluation, effect: Effect | None = None,
                ci: dict | None = None, screening=(), tests: dict | None = None, equivalents=(),
                extension: StudyExtension | None = None) -> StepResult:
    """The :class:`StepResult` of model `ev`: its errors on both parts, estimate and intervals, BIC.

    Parameters
    ----------
    eng : Engine
    index : int
    kind : {"nominal", "calibration", "effect", "removal", "refit"}
    ev : Evaluation
    effect : Effect, optional
        The effect this step added.
    ci : dict, optional
        Slot key -> 95 % interval (:func:`~stewartsim.diagnosis.fitting.intervals`).
    screening : sequence of Candidate
    tests : dict, optional
        :func:`~stewartsim.diagnosis.acceptance.compare` against the previous step.
    equivalents : sequence of str
    extension : StudyExtension, optional
        Its :meth:`~StudyExtension.step_figures` go into ``figures``.
    """
    a, b = eng.skip, eng.ntr
    lags = eng.cfg.lags
    train = {s: acceptance.signal_errors(s, eng.y[s][a:b], ev.outputs[s][a:b], lags) for s in eng.signals}
    c = eng.nsel
    held = {s: acceptance.signal_errors(s, eng.y[s][b:c], ev.outputs[s][b:c], lags) for s in eng.signals}
    test = {s: acceptance.signal_errors(s, eng.y[s][c:], ev.outputs[s][c:], lags) for s in eng.signals} \
        if c < eng.n else {}
    values = eng.overrides(ev.model)
    calibration = {c.parameter: eng.nom[c.parameter] * (1.0 + float(m)) for c, m in zip(eng.cals, ev.model.calib)}
    magnitudes = {n: tuple(float(x) for x in v) for n, v in ev.model.effects.items()}
    if effect is not None:
        title, labels, estimate = effect.title, tuple(effect.labels), magnitudes[effect.name]
        ci = ci or {}
        ci95 = tuple(tuple(float(x) for x in ci.get(("eff", effect.name, j), (math.nan, math.nan)))
                     for j in range(effect.size))
        unit, dunit, dscale = effect.unit, effect.display_unit, effect.display_scale
    else:
        title = "nominal model" if kind == "nominal" else \
            "calibration of " + ", ".join(c.parameter for c in eng.cals)
        labels, estimate, ci95, unit, dunit, dscale = (), (), (), "", "", 1.0
    step = StepResult(index=index, kind=kind, effect=None if effect is None else effect.name, title=title,
                      labels=labels, estimate=estimate, ci95=ci95, unit=unit, display_unit=dunit,
                      display_scale=dscale, values=values, calibration=calibration, magnitudes=magnitudes,
                      train=train, heldout=held, test=test, bic=acceptance.bic(eng, ev, acceptance.n_params(eng, ev.model)),
                      screening=list(screening), equivalents=list(equivalents))
    if tests is not None:
        step.heldout_improvement, step.heldout_t, step.delta_bic = tests["improvement"], tests["t"], tests["delta_bic"]
    if extension is not None:
        try:
            figures = extension.step_figures(ev.outputs, values, eng.sim.nominal)
        except (KeyError, ValueError) as exc:
            eng.notes.append(f"{extension.title} figures of step {index} not computed: {exc}")
        else:
            if figures is not None:
                step.figures[extension.name] = figures
    return step
