"""Fitting: closed-loop simulation-error minimisation of the calibrations and effects, and their 95 % intervals.

Continuous slots are fitted by ``scipy.optimize.least_squares`` (trf, bounds) on the
weighted train residual; a slot with a resolution (a delay in whole controller periods)
walks its grid with the others held (:func:`fit`). A scalar, continuous, strongly nonlinear
effect gets a better start by a scan first (:func:`scan`). A staircase effect (a quantum) is not
fitted: it is held at the value its search found (:func:`searched`,
:mod:`stewartsim.diagnosis.staircase`).

Confidence intervals (:func:`intervals`): ``cov = s^2 (J^T J)^-1 N / N_eff`` with J the
Jacobian of the weighted train residual at the optimum, ``s^2`` the residual variance and
``N_eff`` the effective sample size (the inflation for an autocorrelated residual); 95 % =
1.96 sigma. For an effect searched on a grid the interval is the set of grid values whose
``N_eff ln(RSS / RSS_min)`` stays below 3.84.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from stewartsim.data.residuals import effective_sample_size
from stewartsim.diagnosis.effects import Effect
from stewartsim.diagnosis.engine import Model, Slot
from stewartsim.diagnosis.result import Candidate

if TYPE_CHECKING:
    from stewartsim.diagnosis.engine import Engine, Evaluation

__all__ = ["Z95", "CHI2_1_95", "lsq", "fit", "intervals", "searched", "scan", "initial"]

#: two-sided 95 % quantile of the standard normal
Z95 = 1.959963984540054
#: 95 % quantile of chi-squared with one degree of freedom
CHI2_1_95 = 3.841458820694124


def lsq(eng: Engine, model0: Model, slots: list[Slot], max_nfev: int | None = None) -> tuple[Model, dict]:
    """Fit the continuous `slots` of `model0` by least squares on the weighted train residual.

    Forward-difference Jacobian (backward at an upper bound) whose columns run as one
    batch, made ahead beside each trial point (with the trial point's full record when a
    worker would be idle); a failed run scores ``eng.fail_level`` on every row.

    Returns
    -------
    model : Model
    info : dict
        ``jac`` (at the optimum, or None), ``mse``, ``nfev`` and ``status``.
    """
    from scipy.optimize import least_squares

    if not slots:
        out = eng.run(model0, stop=eng.ntr)
        cost = float(np.mean(eng.train_vec(out) ** 2)) if out is not None else float("inf")
        return model0.copy(), {"jac": None, "mse": cost, "nfev": 1}
    lo = np.array([s.lo / s.scale for s in slots])
    hi = np.array([s.hi / s.scale for s in slots])
    z0 = np.clip([model0.get(s) / s.scale for s in slots], lo, hi)
    n_rows = sum(eng.ntr - eng.skip for _ in eng.signals)

    def model_at(z) -> Model:
        m = model0.copy()
        for s, zi in zip(slots, z):
            m.set(s, float(zi) * s.scale)
        return m

    def vec(out) -> np.ndarray:
        return np.full(n_rows, eng.fail_level) if out is None else eng.train_vec(out)

    def columns(z) -> tuple[np.ndarray, list[Model]]:
        # forward differences (backward at an upper bound)
        steps = eng.cfg.diff_step * np.maximum(1.0, np.abs(z))
        steps = np.where(z + steps > hi, -steps, steps)
        models = []
        for k, h in enumerate(steps):
            zk = np.array(z, dtype=float)
            zk[k] += h
            models.append(model_at(zk))
        return steps, models

    def fun(z):
        # the Jacobian's columns at z run beside it (jac(z) follows when the step is taken), and
        # the full record at z when a worker would be idle (the fit ends with it at the optimum)
        ahead = columns(z)[1]
        if (len(ahead) + 1) % eng.workers:
            ahead.append((model_at(z), None))
        return vec(eng.run_many([model_at(z)], stop=eng.ntr, ahead=ahead)[0])

    def jac(z):
        f0 = fun(z)
        steps, models = columns(z)
        outs = eng.run_many(models, stop=eng.ntr)
        return np.column_stack([(vec(o) - f0) / h for o, h in zip(outs, steps)])

    res = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf", ftol=eng.cfg.tol,
                        xtol=eng.cfg.tol, gtol=eng.cfg.tol, max_nfev=max_nfev or eng.cfg.max_nfev, x_scale=1.0)
    model = model0.copy()
    for s, zi in zip(slots, res.x):
        model.set(s, float(zi) * s.scale)
    return model, {"jac": res.jac, "mse": float(2.0 * res.cost / n_rows), "nfev": int(res.nfev),
                   "status": int(res.status)}


def fit(eng: Engine, model0: Model, slots: list[Slot]) -> Evaluation | None:
    """Fit `slots`: continuous ones by least squares, discrete ones on their grid.

    A discrete slot walks its grid (whole multiples of its resolution) from the
    start value with the others held, downhill until the cost rises; the continuous
    slots are then fitted at the grid value found, and the grid neighbours are
    checked again with them (until neither is better); several discrete slots walk in
    turn until none moves.
    """
    cont = [s for s in slots if s.resolution == 0]
    disc = [s for s in slots if s.resolution > 0]
    profile: dict = {}
    model = searched(eng, model0)

    def cost(m: Model) -> float:
        out = eng.run(m, stop=eng.ntr)
        return _cost(eng, out)

    def walk(m: Model, s: Slot) -> Model:
        costs: dict[float, float] = {}

        def at(*gs: int) -> list[float]:
            # the grid values of gs, their costs run as one batch (in order, as one by one)
            vs = [float(np.clip(g * s.resolution, s.lo, s.hi)) for g in gs]
            new = list(dict.fromkeys(v for v in vs if v not in costs))
            models = []
            for v in new:
                mm = m.copy()
                mm.set(s, v)
                models.append(mm)
            for v, out in zip(new, eng.run_many(models, stop=eng.ntr)):
                costs[v] = _cost(eng, out)
            return vs

        best = at(int(round(m.get(s) / s.resolution)))[0]
        for _ in range(50):
            g = int(round(best / s.resolution))
            nxt = min(at(g - 1, g + 1), key=lambda v: costs[v])
            if costs[nxt] < costs[best]:
                best = nxt
            else:
                break
        out = m.copy()
        out.set(s, best)
        profile[s.key] = costs
        return out

    for s in disc:
        model = walk(model, s)
    if disc and all(model.get(s) == model0.get(s) for s in disc) and eng.lib[disc[0].name].off == model0.get(disc[0]) \
            and all(model.get(s) == model0.get(s) for s in cont) and _is_optimum(eng, model0, disc):
        info = {"jac": None, "mse": cost(model), "nfev": 0}
    else:
        model, info = lsq(eng, model, cont)
    for _ in range(3 if disc and (cont or len(disc) > 1) else 0):  # until neither moves (two lags: together)
        before = [model.get(s) for s in disc]
        for s in disc:
            model = walk(model, s)
        if [model.get(s) for s in disc] == before:
            break
        if cont:
            model, info = lsq(eng, model, cont)
    if not cont and len(disc) > 1:
        info = {"jac": None, "mse": cost(model), "nfev": 0}
    ev = eng.evaluate(model)
    if ev is not None:
        ev.fit_info = {"info": info, "cont": cont, "disc": disc, "profile": profile}
    return ev


def _cost(eng: Engine, out: dict | None) -> float:
    """The weighted train mean squared error of a run's outputs; inf for a failed run."""
    return float(np.mean(eng.train_vec(out) ** 2)) if out is not None else math.inf


def _is_optimum(eng: Engine, model: Model, disc: list[Slot]) -> bool:
    """True when `model` minus the discrete slots at off is the current model (fitted already)."""
    cur = eng.current_model
    if cur is None:
        return False
    m = model.copy()
    for s in disc:
        if s.name not in cur.effects and s.name in m.effects:
            del m.effects[s.name]
    return eng.overrides(m) == eng.overrides(cur)


def intervals(eng: Engine, ev: Evaluation) -> dict:
    """95 % intervals of every fitted slot of `ev`, slot key -> (low, high), SI (see the module docstring)."""
    fi = ev.fit_info
    cont, disc, info = fi.get("cont", []), fi.get("disc", []), fi.get("info", {})
    neff = sum(effective_sample_size(ev.r[s][eng.skip:eng.ntr]).n_eff for s in eng.signals)
    n_rows = len(eng.signals) * (eng.ntr - eng.skip)
    out = {}
    J = info.get("jac")
    if cont and J is not None:
        p = len(cont)
        s2 = info["mse"] * n_rows / max(n_rows - p, 1)
        cov = s2 * np.linalg.pinv(J.T @ J) * (n_rows / max(neff, 1.0))
        for k, s in enumerate(cont):
            sd = math.sqrt(max(cov[k, k], 0.0)) * s.scale
            v = ev.model.get(s)
            out[s.key] = (v - Z95 * sd, v + Z95 * sd)
    for s in disc:
        prof = fi["profile"].get(s.key, {})
        v = ev.model.get(s)
        if not prof:
            out[s.key] = (v, v)
            continue
        cmin = min(prof.values())
        inside = [g for g, c in prof.items() if neff * math.log(max(c, 1e-300) / max(cmin, 1e-300)) < CHI2_1_95]
        lo, hi = min(inside + [v]), max(inside + [v])
        out[s.key] = (lo - 0.5 * s.resolution, hi + 0.5 * s.resolution)
    for name in ev.model.effects:  # a staircase's quantum: the interval of its search
        if name in eng.searched:
            out[("eff", name, 0)] = eng.searched[name].interval
    return out


def searched(eng: Engine, model: Model) -> Model:
    """`model` with each staircase effect at the quantum its search found (held in every fit)."""
    out = model.copy()
    for name in out.effects:
        if name in eng.searched:
            out.effects[name] = np.array([eng.searched[name].quantum])
    return out


def scan(eng: Engine, model: Model, e: Effect) -> Model:
    """A better start for a scalar, continuous, strongly nonlinear effect (backlash, dead zone).

    The screening's linear estimate m0 (from one step of perturbation) underestimates an
    effect whose output grows faster than linearly; the magnitude is scanned at
    ``off + f (m0 - off)`` for f = 2, 4, 8, 16 (and 0.5) with the rest held, while the
    train cost falls, and the best value is the start of the fit.
    """
    if e.evidence == "staircase":
        return searched(eng, model)
    if e.size != 1 or e.resolution > 0:
        return model
    m0 = float(model.effects[e.name][0])
    d0 = m0 - e.off
    if d0 == 0:
        return model

    def at(v):
        mm = model.copy()
        mm.effects[e.name] = np.array([v])
        return mm

    ladder = [float(np.clip(e.off + f * d0, *e.bounds)) for f in (2.0, 4.0, 8.0, 16.0)]

    def cost(v, after=None):
        # the next value of the ladder runs beside it (the scan goes on while the cost falls)
        out = eng.run_many([at(v)], stop=eng.ntr, ahead=[at(after)] if after is not None else ())[0]
        return math.inf if out is None else float(np.mean(eng.train_vec(out) ** 2))

    best, cbest = m0, cost(m0, ladder[0])
    for k, v in enumerate(ladder):
        c = cost(v, ladder[k + 1] if k + 1 < len(ladder) else None)
        if not c < cbest:
            break
        best, cbest = v, c
    if best == m0:
        v = e.off + 0.5 * d0
        c = cost(v)
        if c < cbest:
            best = v
    out = model.copy()
    out.effects[e.name] = np.array([best])
    return out


def initial(e: Effect, c: Candidate) -> np.ndarray:
    """Start magnitudes of `e`: the screening's linear estimate, at least a step from off, on its grid, in bounds."""
    lo, hi = e.bounds
    out = []
    for j in range(e.size):
        b = c.linear_estimate[j] if j < len(c.linear_estimate) else e.off
        v = float(np.clip(b, lo, hi))
        if abs(v - e.off) < 0.05 * e.step:
            v = float(np.clip(e.off + math.copysign(e.step, b - e.off if b != e.off else 1.0), lo, hi))
        if e.resolution > 0:
            v = float(np.clip(round(v / e.resolution) * e.resolution, lo, hi))
        out.append(v)
    return np.array(out)
