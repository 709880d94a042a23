"""Residual diagnostics of a measured signal against a simulated one: errors, whiteness, correlation, bins."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Mapping

import numpy as np
from scipy import signal as _signal

__all__ = [
    "rmse",
    "relative_error",
    "fit_percent",
    "autocorrelation",
    "LjungBox",
    "ljung_box",
    "CrossCorrelation",
    "cross_correlation",
    "Bins",
    "binned_residual",
    "ResidualBins",
    "residual_bins",
    "EffectiveSampleSize",
    "effective_sample_size",
    "InformationCriterion",
    "information_criterion",
    "ResidualReport",
    "diagnose_residual",
]

_Z95 = 1.959963984540054


def _pair(y, yhat) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(y, dtype=float).ravel()
    yhat = np.asarray(yhat, dtype=float).ravel()
    if y.shape != yhat.shape:
        raise ValueError(f"y has {y.size} samples but yhat has {yhat.size}")
    if y.size == 0:
        raise ValueError("empty signals")
    return y, yhat


def rmse(y, yhat) -> float:
    """Root-mean-square error ``sqrt(mean((y - yhat)**2))``, in the unit of `y`.

    Parameters
    ----------
    y, yhat : array_like, shape (n,)
        Measured and simulated signal.
    """
    y, yhat = _pair(y, yhat)
    return float(np.sqrt(np.mean((y - yhat) ** 2)))


def relative_error(y, yhat) -> float:
    """Relative error ``100 * ||y - yhat|| / ||y||``, percent (the usual identification score, e.g. the
    relative error of a benchmark record).

    Examples
    --------
    >>> relative_error([3.0, 4.0], [3.0, 3.0])
    20.0
    """
    y, yhat = _pair(y, yhat)
    return float(100.0 * np.linalg.norm(y - yhat) / np.linalg.norm(y))


def fit_percent(y, yhat) -> float:
    """Fit ``100 * (1 - ||y - yhat|| / ||y - mean(y)||)``, percent; 100 is perfect, 0 is the mean.

    Examples
    --------
    >>> fit_percent([0.0, 2.0], [1.0, 1.0])
    0.0
    """
    y, yhat = _pair(y, yhat)
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))


def autocorrelation(r, max_lag: int) -> np.ndarray:
    """Sample autocorrelation ``rho[k]``, k = 0..max_lag (biased estimator, ``rho[0] = 1``).

    Parameters
    ----------
    r : array_like, shape (n,)
    max_lag : int

    Returns
    -------
    ndarray, shape (max_lag + 1,)
    """
    x = np.asarray(r, dtype=float).ravel()
    x = x - x.mean()
    n = x.size
    max_lag = int(min(max_lag, n - 1))
    nfft = 1 << int(np.ceil(np.log2(2 * n - 1)))
    f = np.fft.rfft(x, nfft)
    acov = np.fft.irfft(f * np.conj(f), nfft)[: max_lag + 1]
    if acov[0] <= 0:
        raise ValueError("residual is constant; its autocorrelation is undefined")
    return acov / acov[0]


# -- whiteness ------------------------------------------------------------------

@dataclass(frozen=True)
class LjungBox:
    """Ljung-Box portmanteau test of whiteness.

    Attributes
    ----------
    statistic : float
        Q = n (n + 2) sum_{k=1..lags} rho_k^2 / (n - k).
    pvalue : float
        P(chi2(lags) > Q); small means the residual is not white.
    lags : int
        Number of lags the test used.
    n : int
        Samples.
    """

    statistic: float
    pvalue: float
    lags: int
    n: int

    def is_white(self, alpha: float = 0.05) -> bool:
        """True when whiteness is not rejected at level `alpha`."""
        return self.pvalue > alpha


def ljung_box(r, lags: int | None = None) -> LjungBox:
    """Ljung-Box test of the residual `r` at `lags` lags.

    ``Q = n (n + 2) sum_k rho_k^2 / (n - k)`` over k = 1..lags, p from chi^2(lags): the
    statistic of statsmodels' ``acorr_ljungbox`` (``model_df = 0``), with the
    autocorrelations from statsmodels' ``acf(fft=True)``. ``acorr_ljungbox`` itself computes
    every lag of the series directly (O(n^2): 1.8 s for a 25,000-sample record, most of a
    diagnosis's time); the FFT gives the same figures to rounding
    (``tests/data/test_residuals.py`` holds the two against each other).

    Parameters
    ----------
    r : array_like, shape (n,)
    lags : int, optional
        Default ``min(20, n // 5)`` (at least 1).

    A constant residual (a perfect fit) gives Q = 0, p = 1.
    """
    from scipy.stats import chi2
    from statsmodels.tsa.stattools import acf

    x = np.asarray(r, dtype=float).ravel()
    n = x.size
    if lags is None:
        lags = max(1, min(20, n // 5))
    lags = int(lags)
    if not 1 <= lags < n:
        raise ValueError(f"lags must be in [1, {n - 1}], got {lags}")
    if np.ptp(x) == 0:  # a constant (e.g. zero) residual has no correlation to test
        return LjungBox(statistic=0.0, pvalue=1.0, lags=lags, n=n)
    rho = acf(x, nlags=lags, fft=True)[1:]
    q = float(n * (n + 2) * np.sum(rho ** 2 / (n - np.arange(1, lags + 1))))
    return LjungBox(statistic=q, pvalue=float(chi2.sf(q, lags)), lags=lags, n=n)


# -- cross-correlation with inputs ----------------------------------------------

@dataclass(frozen=True)
class CrossCorrelation:
    """Cross-correlation of the residual with one input over lags.

    ``rho[i] = corr(r[t], u[t - lags[i]])``: a peak at a positive lag k means the residual
    follows the input k samples later (e.g. an unmodelled delay of k samples).

    Attributes
    ----------
    name : str
        Input name.
    lags : ndarray of int, shape (2 L + 1,), samples
    rho : ndarray, shape (2 L + 1,)
    band : float
        95 % band ``1.96 / sqrt(n)`` for independence (valid when one of the two series is white).
    peak_lag : int
        Lag of ``max |rho|``, samples.
    peak : float
        ``rho`` at `peak_lag`.
    fraction_outside : float
        Share of lags with ``|rho| > band``.
    dt : float or None
        Sample interval, s (``peak_lag * dt`` is the delay in seconds).
    """

    name: str
    lags: np.ndarray
    rho: np.ndarray
    band: float
    peak_lag: int
    peak: float
    fraction_outside: float
    dt: float | None = None

    @property
    def significant(self) -> bool:
        """True when the peak leaves the 95 % band."""
        return abs(self.peak) > self.band


def cross_correlation(r, inputs: Mapping[str, object], max_lag: int = 50,
                      dt: float | None = None) -> dict[str, CrossCorrelation]:
    """Cross-correlation of the residual with each input, lags ``-max_lag..max_lag`` samples.

    Parameters
    ----------
    r : array_like, shape (n,)
    inputs : mapping of str -> array_like, shape (n,)
    max_lag : int
        Samples.
    dt : float, optional
        Sample interval, s, carried into the results.

    Returns
    -------
    dict of str -> CrossCorrelation
    """
    x = np.asarray(r, dtype=float).ravel()
    n = x.size
    max_lag = int(min(max_lag, n - 1))
    x = x - x.mean()
    sx = np.sqrt(np.dot(x, x))
    band = _Z95 / np.sqrt(n)
    lags = np.arange(-max_lag, max_lag + 1)
    out = {}
    for name, u in inputs.items():
        u = np.asarray(u, dtype=float).ravel()
        if u.size != n:
            raise ValueError(f"input {name!r} has {u.size} samples, the residual {n}")
        u = u - u.mean()
        su = np.sqrt(np.dot(u, u))
        if sx == 0 or su == 0:
            rho = np.zeros(lags.size)
        else:
            full = _signal.correlate(x, u, mode="full", method="fft")  # index n-1 is lag 0
            rho = full[n - 1 - max_lag: n + max_lag] / (sx * su)       # full[n-1+k] = sum x[t+k] u[t]
        i = int(np.argmax(np.abs(rho)))
        out[name] = CrossCorrelation(name=name, lags=lags, rho=rho, band=float(band), peak_lag=int(lags[i]),
                                     peak=float(rho[i]), fraction_outside=float(np.mean(np.abs(rho) > band)),
                                     dt=dt)
    return out


# -- binned residual --------------------------------------------------------------

@dataclass(frozen=True)
class Bins:
    """Residual statistics in bins of a variable.

    Attributes
    ----------
    variable : str
    edges : ndarray, shape (m + 1,)
        Bin edges in the unit of the variable (for the velocity sign: -1.5, -0.5, 0.5, 1.5).
    labels : list of str, length m
    count : ndarray of int, shape (m,)
    mean, std, sem : ndarray, shape (m,)
        Mean, standard deviation and standard error of the residual per bin (NaN if empty).
    """

    variable: str
    edges: np.ndarray
    labels: list[str]
    count: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    sem: np.ndarray

    @property
    def spread(self) -> float:
        """Largest minus smallest bin mean (non-empty bins), in the residual's unit."""
        m = self.mean[np.isfinite(self.mean)]
        return float(m.max() - m.min()) if m.size else float("nan")


def binned_residual(r, x, edges, *, variable: str = "x", labels: list[str] | None = None) -> Bins:
    """Mean, std and standard error of residual `r` in bins ``edges[i] <= x < edges[i+1]``.

    Parameters
    ----------
    r, x : array_like, shape (n,)
    edges : array_like, shape (m + 1,), increasing
        The last bin includes its right edge.
    """
    r = np.asarray(r, dtype=float).ravel()
    x = np.asarray(x, dtype=float).ravel()
    edges = np.asarray(edges, dtype=float)
    if r.shape != x.shape:
        raise ValueError(f"residual has {r.size} samples, {variable} has {x.size}")
    m = edges.size - 1
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, m - 1)
    inside = (x >= edges[0]) & (x <= edges[-1])
    count = np.zeros(m, dtype=int)
    mean = np.full(m, np.nan)
    std = np.full(m, np.nan)
    for j in range(m):
        v = r[inside & (idx == j)]
        count[j] = v.size
        if v.size:
            mean[j] = v.mean()
            std[j] = v.std(ddof=1) if v.size > 1 else 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        sem = np.where(count > 1, std / np.sqrt(np.maximum(count, 1)), np.nan)
    if labels is None:
        labels = [f"[{edges[j]:.4g}, {edges[j + 1]:.4g})" for j in range(m)]
    return Bins(variable=variable, edges=edges, labels=list(labels), count=count, mean=mean, std=std, sem=sem)


@dataclass(frozen=True)
class ResidualBins:
    """Residual binned against velocity sign, speed and position.

    Attributes
    ----------
    velocity_sign : Bins
        Bins "v < 0", "|v| <= zero_band", "v > 0".
    speed : Bins
        Bins of ``|v|`` over the moving samples (equal-count edges).
    position : Bins
        Bins of position (equal-count edges).
    zero_band : float
        Speed below which a sample counts as standing still, in the velocity's unit.
    sign_step : float
        ``mean(r | v > 0) - mean(r | v < 0)``: the signature of unmodelled Coulomb friction.
    """

    velocity_sign: Bins
    speed: Bins
    position: Bins
    zero_band: float
    sign_step: float


def _quantile_edges(x: np.ndarray, n_bins: int) -> np.ndarray:
    e = np.unique(np.quantile(x, np.linspace(0.0, 1.0, n_bins + 1)))
    return e if e.size >= 2 else np.array([x.min(), x.max() + 1e-12])


def residual_bins(r, velocity, position, *, n_speed_bins: int = 8, n_position_bins: int = 8,
                  zero_band: float | None = None) -> ResidualBins:
    """Bin the residual against velocity sign, speed and position.

    Parameters
    ----------
    r : array_like, shape (n,)
    velocity : array_like, shape (n,), m/s (or rad/s)
    position : array_like, shape (n,), m (or rad)
    n_speed_bins, n_position_bins : int
        Equal-count bins.
    zero_band : float, optional
        Default 1 % of ``max |velocity|``.
    """
    r = np.asarray(r, dtype=float).ravel()
    v = np.asarray(velocity, dtype=float).ravel()
    q = np.asarray(position, dtype=float).ravel()
    if zero_band is None:
        zero_band = 0.01 * float(np.max(np.abs(v))) if v.size else 0.0
    sgn = np.where(v > zero_band, 1.0, np.where(v < -zero_band, -1.0, 0.0))
    vs = binned_residual(r, sgn, [-1.5, -0.5, 0.5, 1.5], variable="velocity sign",
                         labels=["v < 0", "|v| <= zero_band", "v > 0"])
    moving = sgn != 0
    if moving.sum() >= 2:
        sp = np.abs(v[moving])
        speed = binned_residual(r[moving], sp, _quantile_edges(sp, n_speed_bins), variable="speed")
    else:
        speed = binned_residual(r[:0], v[:0], [0.0, 1.0], variable="speed")
    pos = binned_residual(r, q, _quantile_edges(q, n_position_bins), variable="position")
    step = float(vs.mean[2] - vs.mean[0]) if vs.count[0] and vs.count[2] else float("nan")
    return ResidualBins(velocity_sign=vs, speed=speed, position=pos, zero_band=float(zero_band), sign_step=step)


# -- effective sample size and information criterion --------------------------------

@dataclass(frozen=True)
class EffectiveSampleSize:
    """Effective sample size of an autocorrelated residual.

    ``n_eff = n / tau`` with the integrated autocorrelation ``tau = 1 + 2 sum_{k>=1} rho_k``,
    the sum truncated by Geyer's initial monotone sequence rule: pair sums
    ``G_m = rho_{2m} + rho_{2m+1}`` are summed while positive, and forced non-increasing.
    `n_eff` is clipped to ``[1, n]`` (a negatively correlated residual is not counted as
    more than n independent samples).

    Attributes
    ----------
    n : int
    n_eff : float
    tau : float
        Integrated autocorrelation time, samples.
    truncation_lag : int
        Last lag summed.
    """

    n: int
    n_eff: float
    tau: float
    truncation_lag: int


def effective_sample_size(r, max_lag: int | None = None) -> EffectiveSampleSize:
    """Effective sample size of residual `r` from its autocorrelation.

    Parameters
    ----------
    r : array_like, shape (n,)
    max_lag : int, optional
        Longest lag considered; default ``n // 2``.

    A constant residual gives ``n_eff = n``.

    Examples
    --------
    For an AR(1) residual with coefficient phi, ``n_eff ~ n (1 - phi) / (1 + phi)``.
    """
    x = np.asarray(r, dtype=float).ravel()
    n = x.size
    if n < 4:
        raise ValueError(f"need at least 4 samples for an effective sample size, got {n}")
    max_lag = n // 2 if max_lag is None else int(min(max_lag, n - 2))
    if np.ptp(x) == 0:  # constant residual: nothing correlated, count every sample
        return EffectiveSampleSize(n=n, n_eff=float(n), tau=1.0, truncation_lag=0)
    rho = autocorrelation(x, max_lag + 1)
    n_pairs = (rho.size) // 2
    g = rho[0: 2 * n_pairs: 2] + rho[1: 2 * n_pairs: 2]
    total, prev, last = 0.0, np.inf, 1
    for m, gm in enumerate(g):
        if gm <= 0:
            break
        gm = min(gm, prev)
        total += gm
        prev = gm
        last = 2 * m + 1
    tau = -1.0 + 2.0 * total if total > 0 else 1.0
    tau = max(tau, 1.0 / n)
    n_eff = float(np.clip(n / tau, 1.0, n))
    return EffectiveSampleSize(n=n, n_eff=n_eff, tau=float(tau), truncation_lag=int(last))


@dataclass(frozen=True)
class InformationCriterion:
    """AIC and BIC computed on the effective sample size.

    ``AIC = n_eff ln(RSS / n) + 2 k``, ``BIC = n_eff ln(RSS / n) + k ln(n_eff)``; compare models
    on the same data only, lower is better.

    Attributes
    ----------
    aic, bic : float
    n, n_eff : float
    k : int
        Number of fitted parameters.
    rss : float
        Residual sum of squares, residual unit squared.
    """

    aic: float
    bic: float
    n: int
    n_eff: float
    k: int
    rss: float


def information_criterion(r, k: int, n_eff: float | None = None) -> InformationCriterion:
    """AIC/BIC of a residual `r` from a model with `k` fitted parameters, counting autocorrelation.

    Parameters
    ----------
    r : array_like, shape (n,)
    k : int
    n_eff : float, optional
        Default :func:`effective_sample_size` of `r`.
    """
    x = np.asarray(r, dtype=float).ravel()
    n = x.size
    if n_eff is None:
        n_eff = effective_sample_size(x).n_eff
    rss = float(np.dot(x, x))
    ll = n_eff * np.log(max(rss, np.finfo(float).tiny) / n)
    return InformationCriterion(aic=float(ll + 2 * k), bic=float(ll + k * np.log(n_eff)), n=n,
                                n_eff=float(n_eff), k=int(k), rss=rss)


# -- everything at once ------------------------------------------------------------

@dataclass(frozen=True)
class ResidualReport:
    """All diagnostics of one compared signal; residual ``r = y - yhat`` (measured minus simulated).

    Attributes
    ----------
    name : str
    n : int
    rmse : float
        In the signal's unit.
    relative_error : float
        Percent.
    fit : float
        Percent.
    ljung_box : LjungBox
    ess : EffectiveSampleSize
    cross : dict of str -> CrossCorrelation
    bins : ResidualBins or None
    """

    name: str
    n: int
    rmse: float
    relative_error: float
    fit: float
    ljung_box: LjungBox
    ess: EffectiveSampleSize
    cross: dict[str, CrossCorrelation] = field(default_factory=dict)
    bins: ResidualBins | None = None

    def to_dict(self) -> dict:
        """JSON-ready summary (scalars and short lists only)."""
        d = {"name": self.name, "n": self.n, "rmse": self.rmse, "relative_error_percent": self.relative_error,
             "fit_percent": self.fit, "ljung_box": asdict(self.ljung_box), "ess": asdict(self.ess),
             "cross_correlation": {k: {"peak_lag": c.peak_lag, "peak": c.peak, "band": c.band,
                                       "fraction_outside": c.fraction_outside}
                                   for k, c in self.cross.items()}}
        if self.bins is not None:
            d["bins"] = {
                "zero_band": self.bins.zero_band, "sign_step": self.bins.sign_step,
                **{b.variable: {"labels": b.labels, "count": b.count.tolist(), "mean": b.mean.tolist()}
                   for b in (self.bins.velocity_sign, self.bins.speed, self.bins.position)}}
        return d


def diagnose_residual(y, yhat, *, name: str = "y", inputs: Mapping[str, object] | None = None,
                      velocity=None, position=None, lags: int | None = None, max_lag: int = 50,
                      dt: float | None = None) -> ResidualReport:
    """Every diagnostic of measured `y` against simulated `yhat`.

    Parameters
    ----------
    y, yhat : array_like, shape (n,)
    inputs : mapping of str -> array_like, shape (n,), optional
        Signals to cross-correlate the residual with.
    velocity, position : array_like, shape (n,), optional
        Both needed for the binned residual.
    lags : int, optional
        Ljung-Box lags (see :func:`ljung_box`).
    max_lag : int
        Cross-correlation lags, samples.
    dt : float, optional
        Sample interval, s.
    """
    y, yhat = _pair(y, yhat)
    r = y - yhat
    bins = None
    if velocity is not None and position is not None:
        bins = residual_bins(r, velocity, position)
    return ResidualReport(name=name, n=y.size, rmse=rmse(y, yhat), relative_error=relative_error(y, yhat),
                          fit=fit_percent(y, yhat), ljung_box=ljung_box(r, lags), ess=effective_sample_size(r),
                          cross=cross_correlation(r, inputs or {}, max_lag, dt), bins=bins)
