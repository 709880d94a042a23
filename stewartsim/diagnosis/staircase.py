"""Staircase search: the quantum of an effect that rounds signals (a controller's pulses), from the residual it leaves.

A quantum q rounds each signal x_i it acts on (one per leg) to whole multiples,
``Q(x) = q round(x / q)``. Its error ``e_i = Q(x_i) - x_i`` is a sawtooth in x_i of period q,
and the loop answers it linearly: the compared signals move by ``r_s = sum_i h_si * e_i``
(h_si: the loop's impulse response from the rounded signal i to the compared signal s).
When the command moves through many quanta in the loop's response time the record keeps
only a noise-like trace of it, and the fit cost of q has no slope towards the true quantum
(a wrong q leaves a staircase uncorrelated with the true one): the basin is a relative width
of about ``q / span(x)`` wide (1e-4 on the tank). So q is searched, not fitted
(:func:`search`):

1. **The loop's answer.** One run with the quantum at a probe value; the change of the
   compared signals is regressed on the probe's own sawtooth at lags 0 to ``lags - 1`` (a
   broadband input, so the FIR filters h_si are well posed). A poor regression (R^2 below
   :data:`MIN_R2`: the loop is not linear in the rounding here) ends the search.
2. **Every quantum at once.** The residual energy a quantum q removes is
   ``2 N(q) - D(q)`` with ``N(q) = <r, H e_q> = sum_i <z_i, e_i(q)>`` (z_i = H_i^T r, the
   residual filtered back through the loop) and ``D(q) = ||H e_q||^2``. With the sawtooth's
   Fourier series, ``N(1/f) = -(1/(pi f)) sum_m (-1)^(m+1) / m Im Z(m f)`` where
   ``Z(f) = sum_k z_k exp(2 pi i f x_k)``, a Fourier transform of the weights z at the
   positions x: it is evaluated for every f at once by an FFT of z binned on a fine grid of x
   (a type-1 nonuniform FFT by nearest-bin gridding). D varies slowly with q and is
   interpolated between exact values.
3. **The peaks, exactly.** The best local maxima are ranked again by the exact N on a grid
   about each; about the best two, the whole pulse counts ``round(x / q)`` of a fine grid of
   q each make q linear and give a least-squares quantum, the grid is zoomed in, and counts and
   least squares alternate until the counts stay (:func:`_refine`).
4. **The closed loop's word.** The loop is linear in the rounding only nearly (the FIR filters
   leave a little, the servo and the kinematics are not quite linear), so a short pattern
   search on the closed loop's own train cost (:data:`POLISH` runs) moves the quantum last;
   the 95 % interval (that of the least squares, given the counts) is widened to cover the move.
   Returned: the quantum, the share of the train residual energy the linear answer says it
   removes, and the interval.

Only the train part of the record is used. The quanta searched run from the effect's step to
its upper bound. SI inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stewartsim.diagnosis.effects import Effect
from stewartsim.diagnosis.fitting import Z95

if TYPE_CHECKING:
    from stewartsim.diagnosis.engine import Engine, Evaluation

__all__ = ["MIN_R2", "Staircase", "sawtooth", "search"]

#: the probe's FIR regression must explain this share of the loop's answer (else: not linear)
MIN_R2 = 0.9
#: harmonics of the sawtooth in the Fourier sum
HARMONICS = 4
#: local maxima of the Fourier score refined exactly
PEAKS = 8
#: quanta on the grid about each peak, of which the best EXACT are refined (:func:`_refine`)
REFINE = 101
EXACT = 2
#: points of each zoom of the refinement
ZOOM = 41
#: closed-loop runs of the final pattern search (:func:`_polish`)
POLISH = 13
#: changed samples up to which ||H dn||^2 is summed over their pairs (else one FFT convolution)
PAIRS = 300


@dataclass(frozen=True)
class Staircase:
    """What :func:`search` found: the quantum, the residual energy it removes, and why not when nothing.

    Attributes
    ----------
    quantum : float
        The best quantum (SI), or nan.
    explained : float
        Share of the train residual energy that rounding at `quantum` removes (linear response).
    r2 : float
        How well FIR filters explain the loop's answer to the probe's rounding.
    interval : tuple of float
        95 % interval of `quantum` (SI), (nan, nan) when nothing was found.
    why : str
        "" when found; else why not.
    """

    quantum: float
    explained: float
    r2: float
    why: str = ""
    interval: tuple[float, float] = (math.nan, math.nan)


def sawtooth(x: np.ndarray, q) -> np.ndarray:
    """The rounding error ``q round(x / q) - x`` (q a scalar or a column of quanta)."""
    return np.round(x / q) * q - x


def _lagged(e: np.ndarray, lags: int) -> np.ndarray:
    """Columns e(k - l), l = 0 .. lags - 1 (zeros before the start)."""
    out = np.zeros((e.size, lags))
    for j in range(lags):
        out[j:, j] = e[:e.size - j]
    return out


def _responses(E: list[np.ndarray], dY: np.ndarray, lags: int, a: int) -> tuple[np.ndarray, float]:
    """FIR filters h[s, i, l] that map the sawtooths `E` (per leg, from sample 0) to the changes `dY` (rows from `a`)."""
    from scipy.linalg import solve

    A = np.hstack([_lagged(e, lags)[a:] for e in E])
    G = A.T @ A   # normal equations: the sawtooths are broadband, G is well conditioned
    coef = solve(G + 1e-12 * np.trace(G) / G.shape[0] * np.eye(G.shape[0]), A.T @ dY, assume_a="pos")
    fit = A @ coef
    r2 = 1.0 - float(np.sum((dY - fit) ** 2)) / max(float(np.sum(dY ** 2)), 1e-300)
    return coef.T.reshape(dY.shape[1], len(E), lags), r2


class _Loop:
    """The loop's answer H as FFT convolutions: FIR filters ``h[s, i, l]`` from leg i to signal s.

    :meth:`apply` maps per-leg inputs e_i on samples 0 .. n - 1 to each signal's answer on
    samples a .. n - 1; :meth:`back` is its adjoint (``<Y, H e> = sum_i <back(Y)_i, e_i>``).
    """

    def __init__(self, h: np.ndarray, n: int, a: int):
        self.h, self.n, self.a = h, n, a
        self.size = 1 << int(math.ceil(math.log2(n + h.shape[2])))
        self.H = np.fft.rfft(h, self.size, axis=2)          # (signals, legs, bins)
        self.Hb = np.ascontiguousarray(self.H.transpose(2, 0, 1))   # (bins, signals, legs)

    def apply(self, E: list[np.ndarray]) -> np.ndarray:
        F = np.fft.rfft(np.asarray(E), self.size, axis=1)    # (legs, bins)
        Y = np.fft.irfft((self.Hb @ F.T[:, :, None])[:, :, 0], self.size, axis=0)
        return Y[self.a:self.n]

    def gram(self) -> np.ndarray:
        """``G[i, j, tau + lags - 1] = sum_s sum_l h_si(l) h_sj(l + tau)``, |tau| < lags: the blocks of H^T H."""
        lags = self.h.shape[2]
        C = np.fft.irfft(np.einsum("sib,sjb->ijb", self.H.conj(), self.H), self.size, axis=2)
        return np.concatenate([C[:, :, self.size - lags + 1:], C[:, :, :lags]], axis=2)

    def back(self, Y: np.ndarray) -> np.ndarray:
        full = np.zeros((Y.shape[1], self.size))
        full[:, self.a:self.n] = Y.T
        F = np.fft.rfft(full, axis=1)                        # (signals, bins)
        Z = np.fft.irfft((self.Hb.conj().transpose(0, 2, 1) @ F.T[:, :, None])[:, :, 0], self.size, axis=0)
        return Z[:self.n].T                                   # (legs, samples)


def _fourier_score(x: np.ndarray, z: np.ndarray, q_lo: float, q_hi: float) -> tuple[np.ndarray, np.ndarray]:
    """``(f, N(1/f))`` on an FFT grid of f in [1/q_hi, 1/q_lo] (module docstring, step 2)."""
    delta = q_lo / (8.0 * HARMONICS)
    x0 = math.floor(float(x.min()) / delta) * delta
    bins = np.rint((x - x0) / delta).astype(np.int64)
    span = int(bins.max()) + 1
    nfft = 1 << int(math.ceil(math.log2(4 * span)))     # f sampled 4 times finer than 1 / span
    W = np.bincount(bins, weights=z, minlength=nfft)
    # Z(f_j) = exp(2 pi i f_j x0) sum_b W_b exp(2 pi i j b / nfft), f_j = j / (nfft delta)
    Zb = np.fft.ifft(W) * nfft
    df = 1.0 / (nfft * delta)
    j = np.arange(int(math.ceil(1.0 / (q_hi * df))), int(1.0 / (q_lo * df)) + 1)
    f = j * df
    N = np.zeros(f.size)
    for m in range(1, HARMONICS + 1):
        Z = Zb[m * j] * np.exp(2j * np.pi * m * f * x0)
        N += (-1) ** (m + 1) / m * Z.imag
    return f, -N / (np.pi * f)


class _Profile:
    """The least-squares residual energy of the counts of a quantum, about the counts n0 of q0 (see :func:`_refine`)."""

    def __init__(self, loop: _Loop, X: np.ndarray, R: np.ndarray, q0: float):
        self.loop, self.X, self.q0 = loop, X, q0
        self.n0 = np.round(X / q0)
        T0 = R - loop.apply(list(q0 * self.n0 - X))        # the residual with the staircase of q0
        V = loop.apply(list(self.n0))
        self.a_t, self.a_v = loop.back(T0), loop.back(V)
        self.tt, self.tv, self.vv = float(np.sum(T0 * T0)), float(np.sum(T0 * V)), float(np.sum(V * V))
        self.G = loop.gram()

    def __call__(self, q: float) -> float:
        loop, lags, q0 = self.loop, self.loop.h.shape[2], self.q0
        counts = np.round(self.X / q)
        leg, at = np.nonzero(counts != self.n0)
        dn = counts[leg, at] - self.n0[leg, at]
        tw, vw = float(self.a_t[leg, at] @ dn), float(self.a_v[leg, at] @ dn)
        if dn.size <= PAIRS:   # ||H dn||^2 from the pairs of changed samples closer than the filters
            p, r = np.nonzero(np.abs(at[None, :] - at[:, None]) < lags)
            ww = float(np.sum(dn[p] * dn[r] * self.G[leg[p], leg[r], at[p] - at[r] + lags - 1]))
        else:
            ww = float(np.sum(loop.apply(list(counts - self.n0)) ** 2))
        aa = self.tt - 2.0 * q0 * tw + q0 * q0 * ww
        ab = self.tv + tw - q0 * (vw + ww)
        bb = self.vv + 2.0 * vw + ww
        return aa - ab * ab / bb if bb > 0 else aa


def _refine(loop: _Loop, X: np.ndarray, R: np.ndarray, qs: np.ndarray, iterations: int = 20
            ) -> tuple[float, float, float]:
    """The quantum near the grid `qs` that leaves the least residual: ``(q, its standard deviation, RSS left)``.

    With the whole pulse counts n = round(x / q) held, the rounded signal is ``q n`` and the
    residual ``R - H (q n - x)`` is linear in q. Its least-squares minimum is computed for the
    counts of each grid quantum exactly and without cancellation (:class:`_Profile`): about
    the counts n0 of the grid's middle q0, ``n = n0 + dn`` with dn sparse (the samples whose
    rounding differs), ``R - H (q n - x) = A - dq B`` with ``A = R - H e_q0 - q0 H dn``,
    ``B = H n`` and ``dq = q - q0``; the products of ``H dn`` are sparse dot products with
    ``H^T`` of fixed signals and, for ``||H dn||^2``, the autocorrelation of the filters. The
    grid is zoomed in twice (to 4 of its steps about its best, :data:`ZOOM` points), then
    counts and least squares alternate (exactly) from the best until the counts stay. The
    deviation is that of the least squares given the counts.
    """
    profile = _Profile(loop, X, R, float(qs[qs.size // 2]))
    grid, tried = qs, {}
    for _ in range(3):
        for q in grid:
            tried[float(q)] = profile(float(q))
        best = min(grid, key=lambda q: tried[float(q)])
        step = float(grid[1] - grid[0])
        grid = best + step * np.linspace(-2.0, 2.0, ZOOM)
    target = R + loop.apply(list(X))   # R + H x: the residual is target - q H n
    best = (math.nan, math.inf, math.inf)
    for start in sorted(tried, key=tried.get)[:2]:
        q, counts = start, None
        for _ in range(iterations):
            now = np.round(X / q)
            if counts is not None and np.array_equal(now, counts):
                break
            counts = now
            Hn = loop.apply(list(counts))
            den = float(np.sum(Hn * Hn))
            q = float(np.sum(Hn * target)) / den
        left = float(np.sum((R - loop.apply(list(q * counts - X))) ** 2))
        if left < best[2]:
            best = (q, math.sqrt(left / max(R.size - 1, 1) / den), left)
    return best


def _polish(eng: Engine, ev: Evaluation, effect: Effect, q: float, step: float, q_lo: float, q_hi: float,
            runs: int = POLISH) -> float:
    """`q` moved by a pattern search on the closed loop's own train cost: ``q +- step``, halving the step on no gain."""
    def costs(qs):
        outs = eng.run_many([ev.model.with_effect(effect.name, [x]) for x in qs], stop=eng.ntr)
        return [math.inf if o is None else float(np.mean(eng.train_vec(o) ** 2)) for o in outs]

    (c0,) = costs([q])
    runs -= 1
    while runs >= 2 and step > 1e-12 * q:
        pair = [min(max(q - step, q_lo), q_hi), min(max(q + step, q_lo), q_hi)]
        c = costs(pair)
        runs -= 2
        k = int(np.argmin(c))
        if c[k] < c0:
            q, c0 = pair[k], c[k]
        else:
            step *= 0.5
    return q


def _peaks(score: np.ndarray, count: int) -> np.ndarray:
    """Indices of the `count` largest local maxima of `score`."""
    inner = np.flatnonzero((score[1:-1] >= score[:-2]) & (score[1:-1] >= score[2:])) + 1
    return inner[np.argsort(-score[inner])][:count]


def search(eng: Engine, ev: Evaluation, effect: Effect, *, lags: int = 128) -> Staircase:
    """The quantum of `effect` that best explains the residual of `ev` (see the module docstring).

    Parameters
    ----------
    eng : Engine
    ev : Evaluation
        The current model, without the effect (its outputs hold `effect.signals` unrounded).
    effect : Effect
        A staircase effect (``evidence = "staircase"``), one magnitude: the quantum.
    lags : int
        Length of the FIR filters of the loop's answer, samples.

    Returns
    -------
    Staircase
    """
    missing = [s for s in effect.signals if s not in ev.outputs]
    if missing:
        return Staircase(math.nan, 0.0, math.nan, f"the signals it rounds are not recorded ({', '.join(missing)})")
    a, n = eng.skip, eng.ntr
    q_lo, q_hi = float(effect.step), float(effect.bounds[1])
    probe = min(3.0 * q_lo, q_hi)
    out = eng.run(ev.model.with_effect(effect.name, [probe]), stop=n)
    if out is None:
        return Staircase(math.nan, 0.0, math.nan, "the probe run failed")
    X = [np.asarray(ev.outputs[s][:n], dtype=float) for s in effect.signals]
    sig = list(eng.signals)
    dY = np.column_stack([(out[s][a:n] - ev.outputs[s][a:n]) / eng.w[s] for s in sig])
    h, r2 = _responses([sawtooth(x, probe) for x in X], dY, min(lags, (n - a) // 8), a)
    if not r2 >= MIN_R2:
        return Staircase(math.nan, 0.0, r2, f"the loop's answer to the rounding is not linear here (FIR R^2 = {r2:.3f})")
    R = np.column_stack([ev.r[s][a:n] for s in sig])
    rss = float(np.sum(R ** 2))
    loop = _Loop(h, n, a)
    Xa = np.asarray(X)
    z = loop.back(R)
    xs, zs = Xa.ravel(), z.ravel()

    f, N = _fourier_score(xs, zs, q_lo, q_hi)
    # D = ||H e_q||^2 between exact values (slowly varying in q)
    grid = np.geomspace(q_lo, q_hi, 13)
    logd = np.log(np.maximum([float(np.sum(loop.apply(list(sawtooth(Xa, q))) ** 2)) for q in grid], 1e-300))
    D = np.exp(np.interp(np.log(1.0 / f), np.log(grid), logd))
    # the peaks by the exact matched-filter numerator on a grid about each; the best refined exactly
    brackets = []
    for k in _peaks(2.0 * N - D, PEAKS):
        width = 1.5 * (f[1] - f[0]) / f[k]
        qs = (1.0 / f[k]) * (1.0 + width * np.linspace(-1.0, 1.0, REFINE))
        qs = qs[(qs >= q_lo) & (qs <= q_hi)]
        if qs.size > 1:
            Nq = sawtooth(xs[None, :], qs[:, None]) @ zs
            brackets.append((2.0 * float(Nq.max()) - float(D[k]), qs))
    best = (math.nan, -math.inf, (math.nan, math.nan))
    for _, qs in sorted(brackets, key=lambda b: -b[0])[:EXACT]:
        q, sd, left = _refine(loop, Xa, R, qs)
        if q_lo <= q <= q_hi and rss - left > best[1]:
            best = (q, rss - left, (q - Z95 * sd, q + Z95 * sd))
    q, gain, interval = best
    if not gain > 0:
        return Staircase(math.nan, 0.0, r2, "no quantum in range removes residual energy")
    # the closed loop itself has the last word (the loop is linear in the rounding only nearly)
    q_fir, q = q, _polish(eng, ev, effect, q, 4.0 * (interval[1] - q), q_lo, q_hi)
    half = max(interval[1] - q_fir, abs(q - q_fir))
    interval = (q - half, q + half)
    return Staircase(q, gain / rss if rss > 0 else 0.0, r2, interval=interval)
