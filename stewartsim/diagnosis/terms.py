"""Data-driven terms: what no named parameter explains, fitted by sparse regression and said in words.

When the named effects are in and a residual is still neither white nor at its noise floor
(:func:`~stewartsim.diagnosis.acceptance.unexplained`), :func:`fit_terms` looks for an
additive term built from basis functions of the loop's own signals. A term acts at one
place, and the report says which:

* **at the measurement** of one compared signal: an additive error of its reading; the
  target is that signal's residual itself. Basis: ``sin/cos(2 pi x / p)`` of the signal's
  own (simulated) value ``x`` over a geometric grid of pitches ``p`` (a screw pitch or
  encoder error), ``x`` and ``x^2`` (a scale or a position-dependent error), ``sign(v)``,
  ``v`` and ``v|v|`` of its rate (a direction- or speed-dependent reading), and the
  hysteresis of a play operator over a few widths;
* **along a path** of the loop: an additive, slowly varying error of a quantity that a
  per-leg effect of the library moves (an effect in metres with one component per leg,
  e.g. a leg's length). The closed loop's sensitivity to each component is measured by one
  perturbed run; a signal that reads the quantity itself (sensitivity about 1, e.g. the
  leg's encoder) is left out, so the term is an error the reading does *not* see (a
  geometric error of the mechanism). Basis: a constant, the leg's position and its square,
  and the measured inputs (the commanded pose): a pose-dependent error, to first order.

Call order (inside :func:`stewartsim.diagnosis.diagnose.diagnose`, after the last named
effect): :func:`fit_terms` builds every candidate (one per unexplained signal, one per path
component), fits each by orthogonal matching pursuit (``sklearn.linear_model.orthogonal_mp``
with its path) on the fit part, chooses the number of basis functions on the select part,
and takes the candidate that lowers the weighted select error most, greedily, while it
lowers it by at least ``min_gain`` and a BIC on the select part; the scores before and after
are on the test part only. A periodic term's pitch is refined by a bounded scalar search
(``scipy.optimize.minimize_scalar``) around the grid's best.

A term is a data-driven description, not a named physical parameter: it does not change the
model's parameters or its fitted.ssv, and the report says so beside it.

SI inside (coefficients in the signal's unit); :func:`report_lines` shows display units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from stewartsim.report.units import display

__all__ = ["TermsConfig", "Term", "TermsResult", "play", "measurement_basis", "sparse_fit", "fit_terms",
           "report_lines"]


@dataclass(frozen=True)
class TermsConfig:
    """Settings of the data-driven step.

    Attributes
    ----------
    max_terms : int
        Terms added at most (0: the step is off).
    max_basis : int
        Basis functions per term at most (the OMP path's length).
    min_gain : float
        Fraction of the select-part weighted squared error of the signals a term touches
        that it must remove.
    pitch_ratio : float
        Ratio of neighbouring pitches of the periodic grid.
    pitch_range : (float, float)
        Shortest and longest pitch as fractions of the signal's travel.
    min_pitch_samples : float
        A pitch must span at least this many samples at the signal's median speed.
    play_widths : tuple of float
        Widths of the play operators, fractions of the travel.
    bic_block : int
        Samples per independent residual sample in the select-part BIC (residuals are
        correlated).
    max_response_runs : int
        Closed-loop runs the actuator terms may cost at most (one per basis function and
        additive input); more needed: not tried, and a note says so.
    """

    max_terms: int = 3
    max_basis: int = 6
    min_gain: float = 0.10
    pitch_ratio: float = 1.02
    pitch_range: tuple = (0.005, 0.5)
    min_pitch_samples: float = 8.0
    play_widths: tuple = (0.002, 0.01, 0.04)
    bic_block: int = 10
    max_response_runs: int = 24


@dataclass
class Term:
    """One data-driven term.

    Attributes
    ----------
    location : {"measurement", "path"}
    target : str
        The signal whose reading it corrects, or the path (effect component) it acts along.
    signals : tuple of str
        The compared signals it changes.
    basis : list of str
        Names of the selected basis functions.
    coefficients : list of float
        Their coefficients, SI (the signal's unit per basis unit).
    period, amplitude : float or None
        Of a periodic term: the pitch (in the unit of the signal it is periodic in) and the
        amplitude (SI).
    select_gain : float
        Fraction of the select-part weighted squared error it removed.
    before, after : dict of str -> float
        Test-part RMSE of each signal it changes, without and with it, SI.
    text : str
        The term in words.
    """

    location: str
    target: str
    signals: tuple
    basis: list
    coefficients: list
    period: float | None = None
    amplitude: float | None = None
    select_gain: float = 0.0
    before: dict = field(default_factory=dict)
    after: dict = field(default_factory=dict)
    text: str = ""

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["signals"] = list(self.signals)
        d["kind"] = "data-driven term (not a named physical parameter)"
        return d


@dataclass
class TermsResult:
    """What the data-driven step did.

    Attributes
    ----------
    ran : bool
        False when nothing was left to explain (then `reason` says why).
    reason : str
    terms : list of Term
    candidates : dict of str -> float
        Select-part gain of every candidate of the first round.
    notes : list of str
    """

    ran: bool = False
    reason: str = ""
    terms: list = field(default_factory=list)
    candidates: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"ran": self.ran, "reason": self.reason, "terms": [t.to_dict() for t in self.terms],
                "candidates": dict(self.candidates), "notes": list(self.notes)}


# -- basis functions ---------------------------------------------------------------------------------
def play(x: np.ndarray, width: float) -> np.ndarray:
    """The play (backlash) operator of `width`: the output follows `x` only after `x` has turned by `width`.

    >>> play(np.array([0.0, 1.0, 0.5, 0.0, 1.0]), 1.0).tolist()
    [0.0, 0.5, 0.5, 0.5, 0.5]
    """
    x = np.asarray(x, dtype=float)
    h = 0.5 * width
    prev = float(x[0])
    out = []
    for xk in x.tolist():   # min(max(prev, xk - h), xk + h) on Python floats: the same numbers, faster
        lo = xk - h
        if lo > prev:
            prev = lo
        hi = xk + h
        if hi < prev:
            prev = hi
        out.append(prev)
    return np.array(out, dtype=float).reshape(x.shape)


def _pitches(x: np.ndarray, dt: float, cfg: TermsConfig) -> np.ndarray:
    travel = float(np.ptp(x))
    v = np.abs(np.gradient(x, dt))
    speed = float(np.median(v[v > 0])) if np.any(v > 0) else 0.0
    lo = max(cfg.pitch_range[0] * travel, cfg.min_pitch_samples * speed * dt)
    hi = cfg.pitch_range[1] * travel
    if not (travel > 0 and hi > lo):
        return np.zeros(0)
    return lo * cfg.pitch_ratio ** np.arange(int(math.log(hi / lo) / math.log(cfg.pitch_ratio)) + 1)


def measurement_basis(x: np.ndarray, dt: float, cfg: TermsConfig) -> tuple[list[str], np.ndarray, list]:
    """Basis functions of a signal's own value `x` (see the module docstring); names, columns (n, m), meta.

    Meta per column: ``("periodic", pitch, "sin"|"cos")`` or ``(kind, None, None)``.
    """
    x = np.asarray(x, dtype=float)
    v = np.gradient(x, dt)
    travel = float(np.ptp(x)) or 1.0
    xc = (x - x.mean()) / travel
    vs = float(np.sqrt(np.mean(v ** 2))) or 1.0
    names = ["x", "x^2", "sign(v)", "v", "v|v|"]
    cols = [xc, xc ** 2 - np.mean(xc ** 2), np.sign(v) * (np.abs(v) > 1e-3 * vs), v / vs, v * np.abs(v) / vs ** 2]
    meta = [("x", None, None), ("x^2", None, None), ("sign(v)", None, None), ("v", None, None), ("v|v|", None, None)]
    for w in cfg.play_widths:
        names.append(f"play({w * travel:.3g})")
        cols.append((play(x, w * travel) - x) / (w * travel))
        meta.append(("play", w * travel, None))
    for p in _pitches(x, dt, cfg):
        ph = 2.0 * np.pi * x / p
        names += [f"sin(2 pi x / {p:.4g})", f"cos(2 pi x / {p:.4g})"]
        cols += [np.sin(ph), np.cos(ph)]
        meta += [("periodic", float(p), "sin"), ("periodic", float(p), "cos")]
    return names, np.column_stack(cols), meta


def sparse_fit(X: np.ndarray, y: np.ndarray, fit, select, max_basis: int, block: int = 10, cache: dict | None = None):
    """Orthogonal matching pursuit on the `fit` rows; the support size chosen on the `select` rows.

    The columns are scaled to unit norm on the fit rows. Along the OMP path, the support
    with the lowest BIC of the select-part error is taken, counting one independent sample
    per `block` rows (residuals are correlated).

    Returns
    -------
    (support, coef, sse_select) : (ndarray of int, ndarray, float)
        Column indices, their least-squares coefficients on the fit rows (in the columns'
        own scale) and the select-part squared error; an empty support when none helps.

    `cache`: a dict kept with `X`, `fit` and `select` (the same ones on every call with it):
    the fit and select rows and the scaled columns are taken from it (the same numbers).
    """
    from sklearn.linear_model import orthogonal_mp

    if cache is None or "Xf" not in cache:
        Xf = X[fit]
        norms = np.linalg.norm(Xf, axis=0)
        idx = np.flatnonzero(norms > 1e-12 * max(float(norms.max(initial=0.0)), 1e-300))
        prep = {"Xf": Xf, "idx": idx, "Xn": Xf[:, idx] / norms[idx] if idx.size else None, "Xs": X[select]}
        if cache is not None:
            cache.update(prep)
    else:
        prep = cache
    Xf, idx, Xs = prep["Xf"], prep["idx"], prep["Xs"]
    yf = y[fit]
    base = float(np.sum(y[select] ** 2))
    if idx.size == 0:
        return np.zeros(0, int), np.zeros(0), base
    k = int(min(max_basis, idx.size, Xf.shape[0] - 1))
    path = orthogonal_mp(prep["Xn"], yf, n_nonzero_coefs=k, return_path=True)
    path = path.reshape(idx.size, -1)
    errs, supports = [base], [np.zeros(0, int)]
    ys = y[select]
    for j in range(path.shape[1]):
        nz = np.flatnonzero(path[:, j])
        sup = idx[nz]
        coef = np.linalg.lstsq(Xf[:, sup], yf, rcond=None)[0]
        errs.append(float(np.sum((ys - Xs[:, sup] @ coef) ** 2)))
        supports.append(sup)
    nb = max(np.size(y[select]) / block, 2.0)
    bic = [nb * math.log(max(e, 1e-300)) + i * math.log(nb) for i, e in enumerate(errs)]
    j = int(np.argmin(bic))
    sup = supports[j]
    coef = np.linalg.lstsq(Xf[:, sup], yf, rcond=None)[0] if sup.size else np.zeros(0)
    return sup, coef, errs[j]


# -- candidates ----------------------------------------------------------------------------------
@dataclass
class _Candidate:
    """One place a term may act: stacked weighted columns and residuals over the signals it touches."""

    name: str
    location: str
    target: str
    signals: tuple
    names: list
    columns: dict          # signal -> (n, m) columns, SI, unweighted
    meta: list
    words: dict = field(default_factory=dict)
    stacked: dict = field(default_factory=dict)   # its columns stacked and cut, kept between rounds (_fit_candidate)


def _rows(eng, k: int, a: int, b: int) -> np.ndarray:
    return k * eng.n + np.arange(a, b)


def _stack(eng, cand: _Candidate, R: Mapping[str, np.ndarray], cols=None):
    """(X, y, fit rows, select rows): each signal's rows divided by its weight, end to end."""
    cols = cand.columns if cols is None else cols
    X = np.vstack([cols[s] / eng.w[s] for s in cand.signals])
    y = np.concatenate([R[s] for s in cand.signals])
    fit = np.concatenate([_rows(eng, k, eng.skip, eng.ntr) for k in range(len(cand.signals))])
    sel = np.concatenate([_rows(eng, k, eng.ntr, eng.nsel) for k in range(len(cand.signals))])
    return X, y, fit, sel


def _measurement_candidate(eng, ev, s: str, cfg: TermsConfig, bases: dict | None = None) -> _Candidate:
    """Basis of the signal's own value when it is a position (m or rad), else of the library's position.

    `bases`: the bases already made, by the variable they are of (two signals of one position
    share its basis; the columns are only read).
    """
    of = s
    if eng.units.get(s, "") not in ("m", "rad") and eng.position_var:
        of = eng.position_var
    x = ev.outputs[of]
    bases = {} if bases is None else bases
    if of not in bases:
        bases[of] = measurement_basis(x, eng.dt, cfg)
    names, X, meta = bases[of]
    names, meta = list(names), list(meta)
    return _Candidate(f"measurement {s}", "measurement", s, (s,), names, {s: X}, meta,
                      {"x": x, "of": of, "unit_of": eng.units.get(of, "m" if of != s else "")})


def _loop_inputs(eng) -> dict:
    """The measured inputs (not their rates), centred and scaled to their travel, duplicates dropped."""
    out, seen = {}, []
    for k, v in eng.inputs.items():
        if k.startswith("d(") or not np.ptp(v) > 0:
            continue
        if any(np.array_equal(v, u) for u in seen):
            continue
        seen.append(v)
        out[k] = (v - v.mean()) / np.ptp(v)
    return out


def _path_candidates(eng, ev, cfg: TermsConfig, only=None) -> tuple[list[_Candidate], list[str]]:
    """One candidate per component of each per-leg effect in metres: its sensitivity times a pose basis.

    `only` = ``(effect name, component, step)``: that one path, its sensitivity a secant over
    `step` (the size of a term found with the small step: a large error's nonlinearity).
    """
    notes, specs = [], []
    for e in eng.lib:
        if e.size > 1 and e.unit == "m" and e.resolution == 0 and not eng.available.get(e.name):
            for j in range(e.size):
                if only is not None and (e.name, j) != only[:2]:
                    continue
                step = e.step if only is None else only[2]
                m = ev.model.copy()
                mags = np.array(m.effects.get(e.name, np.full(e.size, e.off)), dtype=float)
                mags[j] += step
                m.effects[e.name] = mags
                specs.append((e, j, m, step))
    if not specs:
        return [], notes
    eng.set_phase("terms: path sensitivities")
    outs = eng.run_many([m for _, _, m, _ in specs])
    inputs = _loop_inputs(eng)
    cands = []
    for (e, j, _, step), out in zip(specs, outs):
        if out is None:
            notes.append(f"the sensitivity run of {e.labels[j]} failed; no term along it")
            continue
        S = {s: (out[s] - ev.outputs[s]) / step for s in eng.signals}
        reading = [s for s in eng.signals if abs(np.median(S[s][eng.skip:]) - 1.0) < 0.1
                   and np.std(S[s][eng.skip:]) < 0.1]
        touched = tuple(s for s in eng.signals if s not in reading and np.max(np.abs(S[s])) > 0)
        if not touched:
            continue
        phi = {"1": np.ones(eng.n)}
        if reading:
            x = ev.outputs[reading[0]]
            xc = (x - x.mean()) / (np.ptp(x) or 1.0)
            phi["x"], phi["x^2"] = xc, xc ** 2 - np.mean(xc ** 2)
        phi.update(inputs)
        names = list(phi)
        cols = {s: np.column_stack([S[s] * phi[k] for k in names]) for s in touched}
        label = e.components[j].label or e.name
        c = _Candidate(f"path {e.labels[j]}", "path", e.labels[j], touched, names, cols,
                       [(k, None, None) for k in names])
        c.words = {"label": label, "title": e.title, "reading": reading[0] if reading else "", "phi": phi,
                   "path": (e.name, j), "step": step}
        cands.append(c)
    return cands, notes


def _additive_inputs(sim) -> list[str]:
    """The system's additive disturbance inputs (``disturbance[i].*``) the record does not drive (co-simulation only)."""
    models = getattr(sim, "_models", None)
    if not isinstance(models, dict) or not hasattr(sim, "system_path"):
        return []
    out = []
    for comp, m in models.items():
        for name, var in m.variables.items():
            full = f"{comp}.{name}"
            if name.startswith("disturbance[") and var.causality == "input" and full not in sim.inputs:
                out.append(full)
    return out


def _leg_of(name: str) -> str:
    return name.split("[", 1)[1].split("]", 1)[0] if "[" in name else ""


def _actuator_basis(eng, ev, target: str, pitches) -> dict:
    """Basis signals of the leg of `target` (``...[i]...``): sign(v), v, v|v|, two plays, the pitches found."""
    leg = _leg_of(target)
    pos = next((s for s in eng.signals if f"[{leg}].position" in s), eng.position_var)
    x = ev.outputs[pos] if pos else eng.motion(ev.outputs)[1]
    names, X, meta = measurement_basis(x, eng.dt, TermsConfig(play_widths=(0.002, 0.01), pitch_range=(1.0, 0.0)))
    phi = {n: X[:, k] for k, n in enumerate(names) if n not in ("x", "x^2")}
    for p in pitches:
        phi[f"sin(2 pi x / {p:.6g})"] = np.sin(2 * np.pi * x / p)
        phi[f"cos(2 pi x / {p:.6g})"] = np.cos(2 * np.pi * x / p)
    return phi


def _probe(sim, target: str, values: np.ndarray):
    """A copy of simulator `sim` driven at the additive input `target` by `values` as well."""
    return type(sim)(sim.system_path, {**sim.inputs, target: values}, sim.outputs, time=sim.time,
                     parameters=sim.fixed, algorithm=sim.algorithm, fmi_version=sim.fmi_version)


def _response(probe, target: str, values: np.ndarray, over: dict) -> tuple[dict | None, str | None]:
    """(outputs, None) of `probe` run with `values` at `target`, or (None, why) when the run failed."""
    from stewartsim.diagnosis.simulator import SimulationFailed

    probe.inputs[target] = values
    try:
        return probe.simulate(over), None
    except SimulationFailed as exc:
        return None, str(exc)


_WORKER_PROBES: dict = {}


def _pool_response(args) -> tuple[dict | None, str | None]:
    """:func:`_response` in a worker of the engine's pool, on probes of its simulator kept per target."""
    from stewartsim.diagnosis import engine

    target, values, over = args
    if target not in _WORKER_PROBES:
        _WORKER_PROBES[target] = _probe(engine._WORKER_SIMULATOR, target, np.zeros_like(values))
    return _response(_WORKER_PROBES[target], target, values, over)


def _actuator_candidates(eng, ev, cfg: TermsConfig, pitches) -> tuple[list[_Candidate], list[str]]:
    """Additive force/drive terms: the closed loop's response to each basis signal through an additive input.

    One run per basis function and input (the loop linearised about the final model: a
    small multiple of the basis signal, the difference of the outputs divided by it).
    """
    from stewartsim.errors import InputError

    sim = eng.sim
    legs = {_leg_of(s) for s in eng.signals}
    targets = [t for t in _additive_inputs(sim) if _leg_of(t) in legs]  # the legs the record measures
    if not targets:
        return [], []
    bases = {t: _actuator_basis(eng, ev, t, pitches) for t in targets}
    runs = sum(len(b) for b in bases.values())
    if runs > cfg.max_response_runs:
        return [], [f"actuator terms (additive inputs {', '.join(targets)}) not tried: {runs} closed-loop runs "
                    f"needed, max_response_runs = {cfg.max_response_runs}"]
    eng.set_phase("terms: actuator responses")
    over, cands, notes, runs = eng.overrides(ev.model), [], [], [0]
    eps = 1e-3
    probes, failed = {}, {}
    for t in bases:
        try:
            probes[t] = _probe(sim, t, np.zeros(eng.n))
        except (InputError, TypeError, AttributeError) as exc:
            failed[t] = f"no actuator term at {t}: {exc}"
    jobs = [(t, name, eps * f) for t, phi in bases.items() if t in probes for name, f in phi.items()]
    if eng.pool is not None and len(jobs) > 1:     # side by side, each worker with probes of its own
        results = list(eng.pool.map(_pool_response, [(t, u, over) for t, _, u in jobs]))
    else:
        results = [_response(probes[t], t, u, over) for t, _, u in jobs]
    done = dict(zip([(t, name) for t, name, _ in jobs], results))
    for t, phi in bases.items():
        if t in failed:
            notes.append(failed[t])
            continue
        resp = {}
        for name in phi:
            out, err = done[(t, name)]
            if err is not None:
                notes.append(f"the response of {t} to {name} failed: {err}")
                continue
            runs[0] += 1
            resp[name] = {s: (out[s] - ev.outputs[s]) / eps for s in eng.signals}
        if not resp:
            continue
        names = list(resp)
        cols = {s: np.column_stack([resp[n][s] for n in names]) for s in eng.signals}
        meta = [("periodic", float(n.split("/ ")[1].rstrip(")")), n[:3]) if n.startswith(("sin", "cos"))
                else (n, None, None) for n in names]
        c = _Candidate(f"actuator {t}", "actuator", t, tuple(eng.signals), names, cols, meta,
                       {"phi": {n: phi[n] for n in names}})
        cands.append(c)
    notes.append(f"actuator terms: {runs[0]} closed-loop response runs at {', '.join(bases)}")
    return cands, notes


# -- fitting one candidate ---------------------------------------------------------------------------
def _refine(eng, cand: _Candidate, R, sup, cfg: TermsConfig):
    """Periodic columns of the support merged per pitch cluster and their pitch refined; (columns, names, meta, coef)."""
    from scipy.optimize import minimize_scalar

    s = cand.signals[0]
    X0, x = cand.columns[s], cand.words["x"]
    fixed = [i for i in sup if cand.meta[i][0] != "periodic"]
    pitches = sorted({cand.meta[i][1] for i in sup if cand.meta[i][0] == "periodic"})
    clusters: list[list[float]] = []
    for p in pitches:
        if clusters and p <= clusters[-1][-1] * cfg.pitch_ratio ** 3:
            clusters[-1].append(p)
        else:
            clusters.append([p])
    y = R[s] * eng.w[s]
    fit = slice(eng.skip, eng.ntr)
    refined = [float(np.median(c)) for c in clusters]

    def design(ps):
        cols = [X0[:, i] for i in fixed]
        for p in ps:
            cols += [np.sin(2 * np.pi * x / p), np.cos(2 * np.pi * x / p)]
        return np.column_stack(cols) if cols else np.zeros((eng.n, 0))

    for _ in range(2):
        for k in range(len(refined)):
            def sse(p, k=k):
                ps = list(refined)
                ps[k] = p
                D = design(ps)
                c = np.linalg.lstsq(D[fit], y[fit], rcond=None)[0]
                return float(np.sum((y[fit] - D[fit] @ c) ** 2))
            p0 = refined[k]
            refined[k] = float(minimize_scalar(sse, bounds=(p0 / cfg.pitch_ratio ** 3, p0 * cfg.pitch_ratio ** 3),
                                               method="bounded", options={"xatol": 1e-5 * p0}).x)
    D = design(refined)
    names = [cand.names[i] for i in fixed] + [f"{f}(2 pi x / {p:.6g})" for p in refined for f in ("sin", "cos")]
    meta = [cand.meta[i] for i in fixed] + [("periodic", p, f) for p in refined for f in ("sin", "cos")]
    return {s: D}, names, meta


def _fit_candidate(eng, cand: _Candidate, R, cfg: TermsConfig) -> dict | None:
    """The sparse fit of one candidate on the fit part, scored on the select part; None when it helps nothing."""
    if "X" not in cand.stacked:
        X, _, fit, sel = _stack(eng, cand, R)
        cand.stacked.update(X=X, fit=fit, sel=sel)
    X, fit, sel = cand.stacked["X"], cand.stacked["fit"], cand.stacked["sel"]
    y = np.concatenate([R[s] for s in cand.signals])
    sup, coef, sse1 = sparse_fit(X, y, fit, sel, cfg.max_basis, cfg.bic_block, cache=cand.stacked)
    sse0 = float(np.sum(y[sel] ** 2))
    if sup.size == 0 or not sse1 < sse0:
        return None
    cols, names, meta = {s: cand.columns[s][:, sup] for s in cand.signals}, [cand.names[i] for i in sup], \
        [cand.meta[i] for i in sup]
    if cand.location == "measurement" and any(m[0] == "periodic" for m in meta):
        cols, names, meta = _refine(eng, cand, R, sup, cfg)
    X, y, fit, sel = _stack(eng, cand, R, cols)
    coef = np.linalg.lstsq(X[fit], y[fit], rcond=None)[0]
    sse1 = float(np.sum((y[sel] - X[sel] @ coef) ** 2))
    nb = max(sel.size / cfg.bic_block, 2.0)
    return {"cand": cand, "cols": cols, "names": names, "meta": meta, "coef": coef, "sse0": sse0, "sse1": sse1,
            "gain": 1.0 - sse1 / sse0, "dbic": nb * math.log(max(sse1, 1e-300) / sse0) + coef.size * math.log(nb)}


# -- the step ------------------------------------------------------------------------------------
def fit_terms(eng, ev, unexplained_signals, cfg: TermsConfig | None = None) -> TermsResult:
    """Data-driven terms for the residual of model `ev` that the named effects leave (module docstring).

    Parameters
    ----------
    eng : Engine
        The diagnosis' engine (signals, weights, split, library, runs).
    ev : Evaluation
        The final model of the named effects.
    unexplained_signals : sequence of str
        The signals whose residual is neither white nor at its floor; none: the step does nothing.
    cfg : TermsConfig, optional

    Returns
    -------
    TermsResult
    """
    cfg = cfg or TermsConfig()
    res = TermsResult()
    if cfg.max_terms <= 0:
        res.reason = "the data-driven step is off (max_terms = 0)"
        return res
    if not unexplained_signals:
        res.reason = "no residual is left above its noise floor: no data-driven term is needed"
        return res
    if eng.nsel >= eng.n:
        res.reason = "no test part to score a data-driven term on"
        return res
    res.ran = True
    bases: dict = {}
    cands = [_measurement_candidate(eng, ev, s, cfg, bases) for s in unexplained_signals]
    paths, notes = _path_candidates(eng, ev, cfg)
    res.notes += notes
    cands += paths
    R = {s: np.array(ev.r[s], dtype=float) for s in eng.signals}
    first = [f for f in (_fit_candidate(eng, c, R, cfg) for c in cands[:len(unexplained_signals)]) if f is not None]
    pitches = sorted({m[1] for f in first for m in f["meta"] if m[0] == "periodic"})
    acts, notes = _actuator_candidates(eng, ev, cfg, pitches)
    res.notes += notes
    cands += acts
    total = {s: np.zeros(eng.n) for s in eng.signals}
    for rnd in range(cfg.max_terms):
        fits = [f for f in (_fit_candidate(eng, c, R, cfg) for c in cands) if f is not None]
        if rnd == 0:
            res.candidates = {f["cand"].name: f["gain"] for f in fits}
        passing = [f for f in fits if f["gain"] >= cfg.min_gain and f["dbic"] < 0]
        if not passing:
            break
        best = max(passing, key=lambda f: f["sse0"] - f["sse1"])
        cands.remove(best["cand"])
        if best["cand"].location == "path":
            best = _secant(eng, ev, best, R, cfg)
        term = _make_term(eng, ev, best, total)
        for s, contrib in term.pop("contributions").items():
            R[s] = R[s] - contrib / eng.w[s]
            total[s] = total[s] + contrib
        res.terms.append(Term(**term))
    if not res.terms:
        res.reason = (f"no candidate term removes {100 * cfg.min_gain:g} % of the select-part error "
                      f"and lowers its BIC")
    return res


def _secant(eng, ev, best: dict, R, cfg: TermsConfig) -> dict:
    """A path term refitted with its sensitivity measured over the term's own size (when that is 3 steps or more)."""
    c = best["cand"]
    delta = np.column_stack([c.words["phi"][k] for k in best["names"]]) @ best["coef"]
    size = float(np.mean(delta))
    if not abs(size) > 3 * abs(c.words["step"]):
        return best
    again, _ = _path_candidates(eng, ev, cfg, only=(*c.words["path"], size))
    if not again:
        return best
    refit = _fit_candidate(eng, again[0], R, cfg)
    return refit if refit is not None and refit["sse1"] < best["sse1"] else best


def _make_term(eng, ev, best: dict, total: Mapping[str, np.ndarray]) -> dict:
    """The fields of a :class:`Term` from a fit, its contributions (SI, full length) and its words."""
    cand, coef = best["cand"], best["coef"]
    contributions = {s: best["cols"][s] @ coef for s in cand.signals}
    c = eng.nsel
    before, after = {}, {}
    for s in cand.signals:
        r = eng.y[s][c:] - ev.outputs[s][c:] - total[s][c:]
        before[s] = float(np.sqrt(np.mean(r ** 2)))
        after[s] = float(np.sqrt(np.mean((r - contributions[s][c:]) ** 2)))
    period = amplitude = None
    per = [(m[1], m[2], k) for k, m in enumerate(best["meta"]) if m[0] == "periodic"]
    if per:
        # the largest periodic pair describes the term
        pairs: dict = {}
        for p, f, k in per:
            pairs.setdefault(p, {})[f] = coef[k]
        period, pc = max(pairs.items(), key=lambda kv: math.hypot(*kv[1].values()))
        amplitude = float(math.hypot(pc.get("sin", 0.0), pc.get("cos", 0.0)))
    term = {"location": cand.location, "target": cand.target, "signals": cand.signals, "basis": list(best["names"]),
            "coefficients": [float(v) for v in coef], "period": period, "amplitude": amplitude,
            "select_gain": float(best["gain"]), "before": before, "after": after}
    if cand.location == "path":
        delta = np.column_stack([cand.words["phi"][k] for k in best["names"]]) @ coef
        term["text"] = _path_words(eng, cand, best, delta, before, after)
    elif cand.location == "actuator":
        term["text"] = _actuator_words(eng, cand, best, period, amplitude, before, after)
    else:
        term["text"] = _measurement_words(eng, cand, best, period, amplitude, before, after)
    term["contributions"] = contributions
    return term


# -- words ---------------------------------------------------------------------------------------
def _q(value: float, unit: str) -> str:
    """A quantity in words: lengths below a millimetre in um, else the report's display unit."""
    if unit == "m" and abs(value) < 1e-3:
        return f"{value * 1e6:.3g} um"
    v, du = display(value, unit)
    return f"{v:.4g} {du}".strip()


def _ratio_words(before: Mapping[str, float], after: Mapping[str, float], units: Mapping[str, str]) -> str:
    return "; ".join(f"`{s}` test RMSE {_q(before[s], units.get(s, ''))} -> {_q(after[s], units.get(s, ''))}"
                     for s in before)


def _measurement_words(eng, cand, best, period, amplitude, before, after) -> str:
    s, of = cand.target, cand.words["of"]
    u, uo = eng.units.get(s, ""), cand.words["unit_of"]
    parts = []
    travel = float(np.ptp(cand.words["x"]))
    if period is not None and period > 0.25 * travel:
        parts.append(f"`{s}` reads an error that varies smoothly with `{of}` (best fitted by a period of "
                     f"{_q(period, uo or u)}, amplitude {_q(amplitude, u)}: comparable to the travel "
                     f"{_q(travel, uo or u)}, so a position-dependent error, not resolved as periodic)")
    elif period is not None and of == s:
        parts.append(f"`{s}` reads a periodic error of period {_q(period, u)} (of its own value), amplitude "
                     f"{_q(amplitude, u)}: a screw pitch or encoder error")
    elif period is not None:
        parts.append(f"`{s}` carries an error periodic in `{of}` of period {_q(period, uo)}, amplitude "
                     f"{_q(amplitude, u)}: a ripple periodic in the position (a screw pitch, cogging) that the "
                     f"loop counters, or an error of the reading")
    other = [(n, c) for n, c, m in zip(best["names"], best["coef"], best["meta"]) if m[0] != "periodic"]
    if other:
        what = ", ".join(f"{_q(c, u)}·{n}" for n, c in other)
        parts.append(("plus " if parts else f"`{s}` reads an additive error ") + what +
                     f" (x = `{of}` scaled to its travel, v its rate scaled to its RMS; play = the hysteresis of a "
                     "play operator of that width)")
    where = ("At the measurement (an error of the reading; the loop does not see it)" if of == s else
             f"Fitted at the measurement of `{s}` (its residual is the target): whether it acts there or at the "
             f"actuator is not decided by this fit")
    return (", ".join(parts) + f". {where}. "
            f"{_ratio_words(before, after, eng.units)}. A data-driven term, not a named physical parameter.")


def _actuator_words(eng, cand, best, period, amplitude, before, after) -> str:
    t = cand.target
    kind, unit = ("force", "N") if t.endswith(".force") else ("drive", "V") if t.endswith(".drive") else ("input", "")
    parts = []
    if period is not None:
        parts.append(f"periodic in the leg's position with period {_q(period, 'm')}, amplitude {amplitude:.3g} "
                     f"{unit} (a screw pitch, cogging or encoder error)")
    other = [(n, c) for n, c, m in zip(best["names"], best["coef"], best["meta"]) if m[0] != "periodic"]
    if other:
        parts.append(", ".join(f"{c:.3g} {unit}·{n}" for n, c in other))
    return (f"an additive {kind} at `{t}` (at the actuator; mapped to the measured signals by the closed loop's "
            f"simulated response to each basis signal): " + "; plus ".join(parts) +
            f" (v the leg's velocity scaled to its RMS; play = the hysteresis of a play operator of that width). "
            f"{_ratio_words(before, after, eng.units)}. A data-driven term, not a named physical parameter.")


def _path_words(eng, cand, best, delta, before, after) -> str:
    w = cand.words
    lab, reading = w["label"], w["reading"]
    dep = [(n, c) for n, c in zip(best["names"], best["coef"]) if n != "1"]
    dep.sort(key=lambda nc: -abs(nc[1]))
    how = ("the same at every pose of the record (no pose dependence resolved above the noise)" if not dep else
           f"from {_q(float(np.min(delta)), 'm')} to {_q(float(np.max(delta)), 'm')} over the record, changing with "
           + ", ".join(f"{'its position' if n == 'x' else 'its position squared' if n == 'x^2' else f'`{n}`'} "
                       f"({_q(c, 'm')} over its travel)" for n, c in dep[:3]))
    seen = f", not seen by `{reading}`" if reading else ""
    return (f"{lab} is longer than the model says by a mean {_q(float(np.mean(delta)), 'm')}, {how}: "
            f"an error along the path of {w['title']} ({lab}){seen}: a geometric error of the mechanism "
            f"(a joint position or length error of {lab}) that no FMU parameter expresses. "
            f"{_ratio_words(before, after, eng.units)}. A data-driven term, not a named physical parameter.")


def report_lines(res: TermsResult | None) -> list[str]:
    """The markdown section of the data-driven step (none when it did not run: nothing was left to explain)."""
    if res is None or not res.ran:
        return []
    L = ["## Data-driven terms", ""]
    L.append("For what no named effect explains: additive terms fitted by sparse regression (orthogonal matching "
             "pursuit) over basis functions of the loop's own signals, coefficients on the fit part, the number "
             "of basis functions on the select part, before/after on the test part. **Each is a data-driven "
             "description, not a named physical parameter**: it is not in the model nor in fitted.ssv.\n")
    if not res.terms:
        L.append(f"No term added: {res.reason}.")
    for k, t in enumerate(res.terms, 1):
        L.append(f"{k}. **{t.location}** ({t.target}): {t.text}")
    if res.candidates:
        best = sorted(res.candidates.items(), key=lambda kv: -kv[1])[:8]
        L += ["", "First round, select-part gain of the best candidates: " +
              ", ".join(f"{n} {100 * g:.1f} %" for n, g in best) + "."]
    L += [f"* {n}" for n in res.notes]
    return L + [""]
