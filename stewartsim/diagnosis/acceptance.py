"""Acceptance: is a model better beyond the noise (held-out z-test, BIC on n_eff); is the residual white; what is left.

An effect goes into the model only if :func:`compare` finds that it lowers the held-out
error beyond what the measurement noise could do and by at least ``min_improvement``, and
lowers a BIC counted on the residual's effective sample size (:func:`bic`). The loop stops
when every train residual is white (:func:`white`) or at its noise floor
(:func:`at_noise_floor`, :func:`noise_floor`); a residual that is neither at the end is
described by :func:`unexplained`.

SI inside; residuals in the tests are weighted (see :class:`~stewartsim.diagnosis.engine.Engine`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Mapping

import numpy as np

from stewartsim.data.residuals import (cross_correlation, effective_sample_size, fit_percent, information_criterion,
                                       ljung_box, relative_error, residual_bins, rmse)
from stewartsim.diagnosis.result import SignalErrors, Unexplained

if TYPE_CHECKING:
    from stewartsim.diagnosis.engine import Engine, Evaluation, Model

__all__ = ["noise_floor", "signal_errors", "dominant_frequency", "start_transient", "compare", "bic", "n_params", "white",
           "at_noise_floor", "unexplained"]


def noise_floor(y, trim: float = 0.01) -> float:
    """Standard deviation of the white measurement noise of a smooth signal sampled fast.

    From third differences: for white noise ``var(d^3 y) = 20 sigma^2``, while a smooth
    signal's third difference is of order ``h^3 d^3y/dt^3``. The largest `trim` fraction of
    them is dropped (sparse events such as a stick-slip or a backlash impact are not
    noise) and the truncated second moment corrected back to a Gaussian's.

    Parameters
    ----------
    y : array_like, shape (n,), n >= 4
    trim : float, in [0, 0.5)

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.linspace(0.0, 1.0, 5000)
    >>> round(noise_floor(np.sin(t) + rng.normal(0.0, 1e-3, t.size)) * 1e3, 1)
    1.0
    """
    from scipy.stats import norm

    y = np.asarray(y, dtype=float).ravel()
    if y.size < 4:
        raise ValueError(f"need at least 4 samples for a noise floor, got {y.size}")
    if not 0.0 <= trim < 0.5:
        raise ValueError(f"trim must be in [0, 0.5), got {trim!r}")
    a = np.sort(np.abs(np.diff(y, 3)))
    keep = max(1, int(round(a.size * (1.0 - trim))))
    m2 = float(np.mean(a[:keep] ** 2))
    if trim > 0:
        q = norm.ppf(1.0 - trim / 2.0)
        m2 /= 1.0 - 2.0 * q * norm.pdf(q) / (1.0 - trim)
    return float(np.sqrt(m2 / 20.0))




def signal_errors(name: str, y, yhat, lags) -> SignalErrors:
    """Errors of `yhat` against `y` (one signal, one part of the record)."""
    r = np.asarray(y) - np.asarray(yhat)
    with np.errstate(all="ignore"):
        fit = fit_percent(y, yhat) if np.ptp(y) > 0 else float("nan")
        rel = relative_error(y, yhat) if np.any(np.asarray(y) != 0) else float("nan")
    return SignalErrors(signal=name, rmse=rmse(y, yhat), relative_error=rel, fit=fit,
                        ljung_box_p=ljung_box(r, lags).pvalue, n_eff=effective_sample_size(r).n_eff)




def dominant_frequency(r, dt: float) -> float:
    """Frequency of the peak of the spectrum of `r` (Welch), Hz; NaN for a short or flat `r`."""
    from scipy.signal import welch

    r = np.asarray(r, dtype=float)
    if r.size < 16 or np.ptp(r) == 0:
        return float("nan")
    f, p = welch(r - r.mean(), fs=1.0 / dt, nperseg=min(4096, r.size))
    return float(f[1:][np.argmax(p[1:])]) if f.size > 1 else float("nan")



def start_transient(measured: Mapping[str, np.ndarray], outputs: Mapping[str, np.ndarray],
                    noise: Mapping[str, float], dt: float, start: int = 0, stop: int | None = None) -> str:
    """A warning when a residual starts with a transient that dies out, else "".

    The residual's envelope (the largest ``|r|`` over 1 % windows of ``start:stop``) is
    compared with its median; a transient is a start more than five times that median (and
    three times the noise floor) that falls below twice it within the first third.

    Parameters
    ----------
    measured, outputs : mapping of str -> ndarray
        Measured and simulated signals, SI.
    noise : mapping of str -> float
        Noise floor per signal, SI.
    dt : float
        Sample interval, s.
    start, stop : int
        The part looked at (samples).
    """
    worst_end, worst_signal = 0, ""
    for s in measured:
        r = np.abs(np.asarray(measured[s])[start:stop] - np.asarray(outputs[s])[start:stop])
        win = max(5, r.size // 100)
        nwin = r.size // win
        if nwin < 10:
            continue
        env = r[:nwin * win].reshape(nwin, win).max(axis=1)
        floor = max(float(np.median(env)), 3.0 * noise.get(s, 0.0))
        if not env[0] > 5.0 * floor:
            continue
        below = np.nonzero(env < 2.0 * floor)[0]
        if below.size and below[0] <= nwin // 3 and below[0] * win > worst_end:
            worst_end, worst_signal = int(below[0]) * win, s
    if not worst_end:
        return ""
    t_end = (worst_end + start) * dt
    return (f"warning: start transient: the residual of {worst_signal} starts large and dies out within "
            f"{t_end:.3g} s of the record's start (the model does not start in the record's state); it biases "
            f"every figure on that part. Skip it: --skip {1.2 * t_end:.2g} (s) or [diagnosis] skip in the "
            f"effects file.")


def compare(eng: Engine, old: Evaluation, new: Evaluation, dk: int) -> dict:
    """Held-out and BIC tests of `new` against `old` (`dk` more parameters).

    Held out: ``D = sum_t sum_s (r_old^2 - r_new^2)`` over the selection part (between the
    train and the test part; the test part is never looked at here)
    (weighted residuals). If `old` were right up to white noise of the noise floor
    sigma_s, D would be ``-||delta||^2`` plus noise of standard deviation
    ``2 sqrt(sum_s sigma_s^2 ||delta_s||^2)``, delta the change of the prediction; so
    ``t = D / that`` beyond `z` means an improvement beyond the noise floor. A second
    statistic, the mean of the per-sample differences over its standard error counted
    on their effective sample size, is reported (it asks whether the gain would hold
    on other records) but not required.
    """
    a, b, c = eng.skip, eng.ntr, eng.nsel
    d = sum(old.r[s][b:c] ** 2 - new.r[s][b:c] ** 2 for s in eng.signals)
    mse_old = float(np.mean(sum(old.r[s][b:c] ** 2 for s in eng.signals)))
    improvement = float(np.mean(d) / mse_old) if mse_old > 0 else 0.0
    var = sum(4.0 * (eng.noise[s] / eng.w[s]) ** 2 * float(np.sum((old.r[s][b:c] - new.r[s][b:c]) ** 2))
              for s in eng.signals)
    total = float(np.sum(d))
    t = total / math.sqrt(var) if var > 0 else (math.copysign(math.inf, total) if total else 0.0)
    sd = float(np.std(d))
    t_eff = float(np.mean(d) / (sd / math.sqrt(effective_sample_size(d).n_eff))) if sd > 0 else t
    bic_old = bic_new = 0.0
    neff_sum = 0.0
    for s in eng.signals:
        ro, rn = old.r[s][a:b], new.r[s][a:b]
        ne = min(effective_sample_size(ro).n_eff, effective_sample_size(rn).n_eff)
        bic_old += information_criterion(ro, 0, ne).bic
        bic_new += information_criterion(rn, 0, ne).bic
        neff_sum += ne
    delta_bic = float(bic_new - bic_old + dk * math.log(max(neff_sum, 1.0)))
    reasons = []
    if not t > eng.cfg.z:
        reasons.append(f"held-out improvement not beyond the noise floor (t = {t:.3g} <= {eng.cfg.z:g})")
    if not improvement >= eng.cfg.min_improvement:
        reasons.append(f"held-out error down {100 * improvement:.3g} % < {100 * eng.cfg.min_improvement:g} %")
    if not delta_bic < 0:
        reasons.append(f"BIC (on n_eff) not lower (delta {delta_bic:+.4g})")
    return {"improvement": improvement, "t": t, "t_eff": t_eff, "delta_bic": delta_bic, "reasons": reasons,
            "train_ratio": new.train_cost / old.train_cost if old.train_cost > 0 else float("nan")}


def bic(eng: Engine, ev: Evaluation, k: int) -> float:
    """Sum over signals of ``n_eff ln(RSS / n)`` on the train part plus ``k ln(sum n_eff)``."""
    total, neff_sum = 0.0, 0.0
    for s in eng.signals:
        r = ev.r[s][eng.skip:eng.ntr]
        ne = effective_sample_size(r).n_eff
        total += information_criterion(r, 0, ne).bic
        neff_sum += ne
    return float(total + k * math.log(max(neff_sum, 1.0)))


def n_params(eng: Engine, model: Model) -> int:
    """Fitted numbers of `model`: the calibrations and every component of its effects."""
    return len(eng.cals) + sum(eng.lib[n].size for n in model.effects)


def unbiased(r: np.ndarray, alpha: float) -> bool:
    """True when the mean of `r` is within the two-sided `alpha` band of zero for white samples.

    Ljung-Box demeans the residual, so a constant bias plus white noise passes it; this is the
    other half of "white": |mean| <= z(1 - alpha/2) std / sqrt(n).
    """
    from scipy.stats import norm

    r = np.asarray(r, dtype=float)
    sd = float(np.std(r))
    if r.size < 2:
        return True
    if sd == 0.0:
        return float(np.mean(r)) == 0.0
    return abs(float(np.mean(r))) <= float(norm.ppf(1.0 - alpha / 2.0)) * sd / np.sqrt(r.size)


def white(eng: Engine, ev: Evaluation) -> bool:
    """True when every train residual passes Ljung-Box (p > alpha) and has no bias (:func:`unbiased`)."""
    return all(ljung_box(ev.r[s][eng.skip:eng.ntr], eng.cfg.lags).pvalue > eng.cfg.alpha
               and unbiased(ev.r[s][eng.skip:eng.ntr], eng.cfg.alpha) for s in eng.signals)


def at_noise_floor(eng: Engine, ev: Evaluation) -> bool:
    """True when every train RMSE is within ``noise_factor`` of its noise floor."""
    return all(rmse(eng.y[s][eng.skip:eng.ntr], ev.outputs[s][eng.skip:eng.ntr])
               <= eng.cfg.noise_factor * eng.noise[s] for s in eng.signals)


def unexplained(eng: Engine, ev: Evaluation) -> list[Unexplained]:
    """The signals whose residual is neither white nor at the noise floor, each with its signature in words."""
    out = []
    v, q = eng.motion(ev.outputs)
    for s in eng.signals:
        r = eng.y[s] - ev.outputs[s]
        lb = ljung_box(r, eng.cfg.lags)
        e = rmse(eng.y[s], ev.outputs[s])
        if (lb.pvalue > eng.cfg.alpha and unbiased(r[eng.skip:], eng.cfg.alpha)) \
                or e <= eng.cfg.noise_factor * eng.noise[s]:
            continue
        bins = residual_bins(r, v, q)
        cc = cross_correlation(r, eng.inputs, eng.cfg.max_lag, eng.dt) if eng.inputs else {}
        best = max(cc.values(), key=lambda c: abs(c.peak)) if cc else None
        f = dominant_frequency(r, eng.dt)
        u = eng.units.get(s, "SI")
        words = [f"{s}: residual RMS {e:.4g} {u}, {e / max(eng.noise[s], 1e-300):.3g} times its noise floor, "
                 f"not white (Ljung-Box p = {lb.pvalue:.3g})"]
        vs = bins.velocity_sign
        words.append(f"mean {vs.mean[2]:+.3g} {u} for v > 0 and {vs.mean[0]:+.3g} {u} for v < 0 "
                     f"(sign step {bins.sign_step:+.3g} {u}), {vs.mean[1]:+.3g} {u} at rest")
        words.append(f"spread of the mean over speed bins {bins.speed.spread:.3g} {u}, over position bins "
                     f"{bins.position.spread:.3g} {u}")
        if best is not None:
            words.append(f"largest cross-correlation with {best.name}: {best.peak:+.2f} at lag {best.peak_lag} "
                         f"samples ({1e3 * best.peak_lag * eng.dt:+.3g} ms)")
        words.append(f"spectral peak at {f:.3g} Hz")
        out.append(Unexplained(signal=s, rmse=e, noise_floor=eng.noise[s], ljung_box_p=lb.pvalue,
                               sign_step=bins.sign_step, speed_spread=bins.speed.spread,
                               position_spread=bins.position.spread,
                               cross_input="" if best is None else best.name,
                               cross_lag=0 if best is None else best.peak_lag,
                               cross_peak=float("nan") if best is None else best.peak,
                               dominant_frequency=f, text="; ".join(words)))
    return out
