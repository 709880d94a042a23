"""Sparse screening: pick the few of many candidates that explain the residual together, group look-alikes, break ties.

With a library of many candidate columns (every effect the FMUs mark, per leg:
:mod:`stewartsim.diagnosis.marks`), ranking each candidate by what it explains alone fills the
short list with variants of one explanation (the shared effect, its six one-leg parts, its
look-alikes). :func:`select` works on the sensitivity matrix of all candidates at once (one
perturbed run per column, weighted by each signal's noise floor, with the model's own
sensitivities projected out: :func:`stewartsim.diagnosis.screening.screen`):

1. **orthogonal matching pursuit** (``sklearn.linear_model.orthogonal_mp_gram`` on the
   normalised columns) picks atoms one at a time, each the one that best explains what the
   ones before left; a candidate's score is the residual energy its atoms took (a fraction
   of the residual's), and only candidates with a picked atom go on to the closed-loop fit;
2. **look-alikes**: a candidate whose column has ``|cosine| > group_cosine`` with a picked one
   cannot be told apart from it by the linear screening (base vs platform joint angle of one
   leg, Coulomb friction vs backlash); the pair is named in the notes and the look-alike is
   fitted beside the pick as its alternative (``eng.alternatives``), so the closed-loop fit
   and the BIC decide between them;
3. **velocity-sign tie-break** (:func:`reversal_evidence`): a candidate whose evidence is
   "velocity_sign" (Coulomb friction, backlash) leaves a *step* in the residual at each
   velocity reversal; one whose evidence is "lag" (a delay) a residual that passes smoothly
   through the reversal. When a lag candidate is on the short list and the library has a
   velocity-sign one (and none is in the model yet), the residual's steps decide: steps
   beyond the noise (z >= ``STEP_Z``) that are a real share of the residual there (>=
   ``STEP_SHARE``) rule the delay out and put the best velocity-sign
   candidate on the list; no step (z < ``NO_STEP_Z`` or share < ``NO_STEP_SHARE``) rules out the velocity-sign
   candidates on the list that explain less than the lag.

SI inside; the columns are weighted residual sensitivities (noise floor = 1).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Mapping

import numpy as np

if TYPE_CHECKING:
    from stewartsim.diagnosis.engine import Engine, Evaluation
    from stewartsim.diagnosis.result import Candidate

__all__ = ["STEP_Z", "NO_STEP_Z", "STEP_SHARE", "NO_STEP_SHARE", "omp_order", "collinear", "reversal_steps", "reversal_evidence", "select"]

#: the residual steps at velocity reversals as a velocity-sign candidate predicts: z at least this
STEP_Z = 3.0
#: below this z the residual shows no such step
NO_STEP_Z = 1.0
#: steps are at least this share of the residual's spread at the reversals (else a smooth leak)
STEP_SHARE = 0.2
#: below this share the residual shows no step
NO_STEP_SHARE = 0.05


def omp_order(X: np.ndarray, r: np.ndarray, max_atoms: int, min_gain: float = 0.0) -> list[tuple[int, float]]:
    """Orthogonal matching pursuit over the columns of `X`: (column, energy it took) in the order picked.

    Parameters
    ----------
    X : ndarray, shape (n, p)
        Candidate columns (any scale; normalised here; zero columns are never picked).
    r : ndarray, shape (n,)
    max_atoms : int
    min_gain : float
        Stop when an atom takes less than this fraction of ``r @ r``.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> X = rng.normal(size=(200, 6))
    >>> r = 3.0 * X[:, 4] - 2.0 * X[:, 1] + 0.01 * rng.normal(size=200)
    >>> [k for k, _ in omp_order(X, r, 3, 1e-3)]
    [4, 1]
    """
    from sklearn.linear_model import orthogonal_mp_gram

    norms = np.linalg.norm(X, axis=0)
    ok = np.nonzero(norms > 0)[0]
    rss0 = float(r @ r)
    if ok.size == 0 or rss0 <= 0 or max_atoms < 1:
        return []
    Xn = X[:, ok] / norms[ok]
    gram, xy = Xn.T @ Xn, Xn.T @ r
    k = int(min(max_atoms, ok.size))
    with warnings.catch_warnings():  # a path that ends early (a dependent column) is what we want
        warnings.simplefilter("ignore", RuntimeWarning)
        path = orthogonal_mp_gram(gram, xy, n_nonzero_coefs=k, return_path=True)
    path = np.asarray(path).reshape(ok.size, -1).T      # (steps, columns)
    order, seen, prev = [], set(), rss0
    for step in range(path.shape[0]):
        coef = path[step]
        new = [j for j in np.nonzero(coef)[0] if j not in seen]
        if not new:
            break
        rss = float(np.sum((r - Xn @ coef) ** 2))
        gain = (prev - rss) / rss0
        if gain < min_gain:
            break
        for j in new:
            order.append((int(ok[j]), gain / len(new)))
            seen.add(j)
        prev = rss
    return order


def collinear(X: np.ndarray, k: int, threshold: float) -> list[tuple[int, float]]:
    """Columns of `X` whose |cosine| with column `k` exceeds `threshold`: (column, cosine), best first."""
    norms = np.linalg.norm(X, axis=0)
    if norms[k] == 0:
        return []
    cos = (X.T @ X[:, k]) / np.maximum(norms * norms[k], 1e-300)
    out = [(j, float(cos[j])) for j in np.argsort(-np.abs(cos)) if j != k and abs(cos[j]) > threshold]
    return out


def reversal_steps(x: np.ndarray, v: np.ndarray, window: int) -> tuple[np.ndarray, float]:
    """Step of `x` at each velocity reversal of `v`, with a local line taken out.

    At each reversal k (``v`` changes sign between ``k - window`` and ``k + window``, moving
    both sides) ``x`` over ``k - window .. k + window`` is fitted by a cubic in ``t - t_k``
    plus ``c H(t - t_k)``; ``c`` is the step. A delay's residual (``-T v``) is smooth through
    the reversal (the cubic takes it); Coulomb friction's steps within the servo's response.

    Returns
    -------
    steps : ndarray, shape (reversals,)
    var : float
        Variance of one step estimate for unit white noise.
    spread : ndarray, shape (reversals,)
        Standard deviation of `x` over each window.
    """
    w = int(window)
    n = v.size
    if n < 4 * w + 2 or w < 2:
        return np.zeros(0), 1.0, np.zeros(0)
    s = np.sign(v)
    vmax = float(np.max(np.abs(v))) or 1.0
    idx = np.arange(w, n - w - 1)
    cand = idx[(s[idx] != s[idx + 1]) & (s[idx - w + 1] * s[idx + w] < 0)
               & (np.abs(v[idx - w + 1]) > 0.05 * vmax) & (np.abs(v[idx + w]) > 0.05 * vmax)]
    ks = []
    for k in cand:
        if not ks or k - ks[-1] > 2 * w:
            ks.append(int(k))
    if not ks:
        return np.zeros(0), 1.0, np.zeros(0)
    t = np.arange(-w, w + 1, dtype=float) / w
    A = np.column_stack([np.ones_like(t), t, t ** 2, t ** 3, (t > 0).astype(float)])
    p = np.linalg.pinv(A)[-1]
    segs = np.stack([x[k - w:k + w + 1] for k in ks])
    return segs @ p, float(p @ p), segs.std(axis=1)


def reversal_evidence(r: np.ndarray, velocities: list[np.ndarray], window: int) -> tuple[float, float, int]:
    """How much `r` steps at velocity reversals: (z against white noise, share of the local spread, reversals).

    With unit white noise, ``E = sum_k c_k^2 / var`` over K reversals (:func:`reversal_steps`
    of every signal; `r` stacked per signal like the train residual, `velocities` one per
    signal) is chi-squared with K degrees of freedom: ``z = (E - K) / sqrt(2 K)``. The share
    ``rho = sqrt(sum c_k^2 / sum spread_k^2)`` tells a step from the leak of a smooth residual
    that is far above the noise: about 1 for Coulomb friction or backlash, near 0 for a
    delay. The sign of a step is not used: at a reversal a friction's step is a stick, whose
    size and shape depend on the motion nonlinearly.
    """
    L = velocities[0].size if velocities else 0
    energy, count, c2, s2 = 0.0, 0, 0.0, 0.0
    for b, v in enumerate(velocities):
        c, var, spread = reversal_steps(r[b * L:(b + 1) * L], v, window)
        energy += float(c @ c) / var
        count += c.size
        c2 += float(c @ c)
        s2 += float(spread @ spread)
    if not count:
        return 0.0, 0.0, 0
    return (energy - count) / np.sqrt(2.0 * count), float(np.sqrt(c2 / s2)) if s2 > 0 else 0.0, count


def _velocities(eng: Engine, ev: Evaluation) -> list[np.ndarray]:
    """Per compared signal, the velocity its friction would follow: the library's, else the signal's own rate."""
    a, b = eng.skip, eng.ntr
    if eng.velocity_var and eng.velocity_var in ev.outputs:
        v = np.asarray(ev.outputs[eng.velocity_var])[a:b]
        return [v for _ in eng.signals]
    return [np.gradient(np.asarray(ev.outputs[s], dtype=float), eng.dt)[a:b] for s in eng.signals]


def _tie_break(eng: Engine, ev: Evaluation, cands: list, shortlist: set, r: np.ndarray) -> None:
    """The velocity-sign tie-break of the module docstring, on `shortlist` (effect names) in place."""
    lib = eng.lib
    if any(lib[n].evidence == "velocity_sign" for n in ev.model.effects if n in lib):
        return  # the steps were used when that effect went in
    by = {c.effect: c for c in cands}
    lags = [n for n in shortlist if lib[n].evidence == "lag"]
    signs = [n for n in by if lib[n].evidence == "velocity_sign"]
    if not lags or not signs:
        return
    vel = _velocities(eng, ev)
    window = max(5, min(int(round(0.1 / eng.dt)), vel[0].size // 20))
    z, rho, k = reversal_evidence(r, vel, window)
    words = (f"velocity-sign evidence: the residual steps at {k} velocity reversals with z = {z:.3g}, "
             f"{rho:.2f} of its spread there")
    if z >= STEP_Z and rho >= STEP_SHARE:
        best = max(signs, key=lambda n: by[n].explained)
        for n in lags:
            shortlist.discard(n)
            by[n].status = f"not fitted: {words} (>= {STEP_Z:g}), which a delay does not give; {best} does"
        shortlist.add(best)
        eng.notes.append(f"{words} (>= {STEP_Z:g}): a friction-like effect, not a delay; {', '.join(lags)} "
                         f"not fitted, {best} is")
    elif z < NO_STEP_Z or rho < NO_STEP_SHARE:
        lag_best = max(by[n].explained for n in lags)
        for n in [s_ for s_ in signs if s_ in shortlist and by[s_].explained < lag_best]:
            shortlist.discard(n)
            by[n].status = f"not fitted: {words} (< {NO_STEP_Z:g}): no step, and a lag explains more"


def select(eng: Engine, ev: Evaluation, cands: list[Candidate], perp: Mapping[str, np.ndarray],
           r: np.ndarray, rss0: float) -> None:
    """Sparse selection among the screened candidates (see the module docstring); statuses and scores in place.

    Parameters
    ----------
    eng : Engine
    ev : Evaluation
        The current model (its outputs give the velocities of the tie-break).
    cands : list of Candidate
        Their ``status`` is "screened" for the ones `perp` holds.
    perp : mapping of str -> ndarray, shape (rows, components)
        Each screened candidate's sensitivity columns, the model's own projected out.
    r : ndarray
        The residual with the model's own sensitivities projected out.
    rss0 : float
        Energy of the residual before the projection (scores are fractions of it).
    """
    cfg = eng.cfg
    names = [c.effect for c in cands if c.status == "screened" and c.effect in perp]
    owner, blocks = [], []
    for n in names:
        owner += [n] * perp[n].shape[1]
        blocks.append(perp[n])
    if not blocks:
        return
    X = np.column_stack(blocks)
    picked = omp_order(X, r, cfg.sparse_atoms, cfg.min_screen * rss0 / max(float(r @ r), 1e-300))
    gain: dict[str, float] = {}
    for k, g in picked:
        gain[owner[k]] = gain.get(owner[k], 0.0) + g * float(r @ r) / rss0
    eng.sparse_support = list(gain.items())  # in the order picked: a hook for a joint fit of the support
    by = {c.effect: c for c in cands}
    shortlist = set(gain)
    grouped: dict[str, str] = {}
    for k, _ in picked:
        lead = owner[k]
        for j, cos in collinear(X, k, cfg.group_cosine):
            other = owner[j]
            if other == lead or other in gain or other in grouped:
                continue
            grouped[other] = lead
            by[other].status = (f"not fitted: looks like {lead} to the linear screening "
                                f"(cosine {cos:+.3f} of their sensitivities)")
            pair = f"{lead} and {other} look alike to the linear screening"
            if not any(n.startswith(pair) for n in eng.notes):
                eng.notes.append(f"{pair} (cosine {cos:+.3f} of their sensitivities): the closed-loop fit of "
                                 f"both decides")
    for n in names:
        if n not in gain and n not in grouped:
            by[n].status = f"not selected by the sparse screening (OMP over {X.shape[1]} columns)"
    _tie_break(eng, ev, [by[n] for n in names], shortlist, r)
    # a look-alike is fitted beside its pick (the closed-loop fit, not the linear column, tells them
    # apart: a backlash beside a Coulomb friction, an offset the pick reaches only at its bound)
    eng.alternatives = {o: lead for o, lead in grouped.items() if lead in shortlist}
    pairs = getattr(eng, "lookalike_pairs", set())  # every look-alike pair of the diagnosis (its last step)
    eng.lookalike_pairs = pairs | {frozenset((o, lead)) for o, lead in grouped.items()}
    shortlist.update(eng.alternatives)
    for n in names:
        if n in shortlist:
            by[n].status = "screened"
            by[n].explained = gain.get(n, by[n].explained)
