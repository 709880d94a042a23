"""Tests of stewartsim.data.residuals on constructed signals with known answers."""

import json

import numpy as np
import pytest

from stewartsim.data.residuals import (
    autocorrelation,
    binned_residual,
    cross_correlation,
    diagnose_residual,
    effective_sample_size,
    fit_percent,
    information_criterion,
    ljung_box,
    relative_error,
    residual_bins,
    rmse,
)


def ar1(phi, n, seed):
    rng = np.random.default_rng(seed)
    e = rng.standard_normal(n + 500)
    x = np.empty_like(e)
    x[0] = e[0]
    for k in range(1, e.size):
        x[k] = phi * x[k - 1] + e[k]
    return x[500:]


def test_error_metrics_exact_values():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    yhat = np.array([1.0, 2.0, 3.0, 5.0])
    assert rmse(y, yhat) == pytest.approx(0.5)
    assert relative_error(y, yhat) == pytest.approx(100 / np.sqrt(30))         # ||y|| = sqrt(30)
    assert fit_percent(y, yhat) == pytest.approx(100 * (1 - 1 / np.sqrt(5)))    # ||y - 2.5|| = sqrt(5)
    assert fit_percent(y, y) == 100.0 and fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="4 samples but yhat has 3"):
        rmse(y, yhat[:3])


def test_ljung_box_white_noise_high_p_and_matches_formula():
    r = np.random.default_rng(1).standard_normal(5000)
    lb = ljung_box(r, lags=20)
    assert lb.lags == 20 and lb.n == 5000
    assert lb.pvalue > 0.05 and lb.is_white()
    rho = autocorrelation(r, 20)[1:]
    k = np.arange(1, 21)
    assert lb.statistic == pytest.approx(5000 * 5002 * np.sum(rho ** 2 / (5000 - k)), rel=1e-9)


def test_ljung_box_ar1_low_p():
    lb = ljung_box(ar1(0.3, 5000, seed=2), lags=20)
    assert lb.pvalue < 1e-10 and not lb.is_white()


def test_ljung_box_default_lags():
    assert ljung_box(np.random.default_rng(0).standard_normal(50)).lags == 10
    assert ljung_box(np.random.default_rng(0).standard_normal(5000)).lags == 20


def test_cross_correlation_finds_known_delay_and_sign():
    rng = np.random.default_rng(3)
    n, d = 4000, 7
    u = rng.standard_normal(n + d)
    r = u[:n] + 0.3 * rng.standard_normal(n)    # r[t] = u'[t] with u'[t] = u[t + d] ...
    delayed = u[d:d + n]                        # ... so r[t] = delayed[t - d]: r follows the input by d
    cc = cross_correlation(r, {"u": delayed, "lead": u[:n]}, max_lag=20, dt=1e-3)
    c = cc["u"]
    assert c.lags[0] == -20 and c.lags[-1] == 20
    assert c.peak_lag == d and c.peak > 0.9 and c.significant
    assert c.band == pytest.approx(1.96 / np.sqrt(n), rel=1e-3)
    assert np.sum(np.abs(c.rho) > c.band) <= 4   # only the true lag (and chance) leaves the band
    assert cc["lead"].peak_lag == 0
    # a residual that leads the input shows up at a negative lag
    assert cross_correlation(delayed, {"u": r}, max_lag=20)["u"].peak_lag == -d


def test_cross_correlation_of_independent_noise_stays_in_band():
    rng = np.random.default_rng(4)
    c = cross_correlation(rng.standard_normal(5000), {"u": rng.standard_normal(5000)}, max_lag=100)["u"]
    assert c.fraction_outside < 0.12 and abs(c.peak) < 4 * c.band


@pytest.mark.parametrize("phi", [0.5, 0.8, 0.95])
def test_effective_sample_size_of_ar1_close_to_analytic(phi):
    n = 100_000
    ess = effective_sample_size(ar1(phi, n, seed=5))
    analytic = n * (1 - phi) / (1 + phi)
    assert ess.n_eff == pytest.approx(analytic, rel=0.12)
    assert ess.tau == pytest.approx((1 + phi) / (1 - phi), rel=0.12)


def test_effective_sample_size_of_white_noise_is_n():
    ess = effective_sample_size(np.random.default_rng(6).standard_normal(20_000))
    assert ess.n_eff == pytest.approx(20_000, rel=0.05)
    assert ess.n_eff <= 20_000


def test_information_criterion_counts_effective_samples():
    r = np.full(1000, 0.1) * np.where(np.arange(1000) % 2, 1, -1)
    ic = information_criterion(r, k=3, n_eff=100.0)
    assert ic.rss == pytest.approx(10.0)
    assert ic.aic == pytest.approx(100 * np.log(0.01) + 6)
    assert ic.bic == pytest.approx(100 * np.log(0.01) + 3 * np.log(100))
    # a correlated residual is penalised more per parameter than a white one of the same RSS
    x = ar1(0.9, 20_000, seed=7)
    assert information_criterion(x, 1).n_eff < 0.1 * x.size


def test_binned_residual_against_velocity_sign_speed_position():
    rng = np.random.default_rng(8)
    n = 20_000
    t = np.arange(n) * 1e-3
    v = 0.2 * np.sin(2 * np.pi * 0.5 * t)
    q = np.cumsum(v) * 1e-3
    r = 3.0 * np.sign(v) + 10.0 * np.abs(v) + 100.0 * q + 0.1 * rng.standard_normal(n)
    rb = residual_bins(r, v, q, n_speed_bins=5, n_position_bins=4)
    assert rb.zero_band == pytest.approx(0.002, rel=1e-3)
    assert rb.velocity_sign.labels == ["v < 0", "|v| <= zero_band", "v > 0"]
    assert rb.velocity_sign.count.sum() == n
    assert rb.sign_step == pytest.approx(6.0, abs=0.1)      # Coulomb step: 2 * 3
    assert np.all(np.diff(rb.speed.mean) > 0)                # grows with speed
    assert np.all(np.diff(rb.position.mean) > 0)             # grows with position
    assert rb.speed.count.sum() == rb.velocity_sign.count[[0, 2]].sum()


def test_binned_residual_edges_and_stats():
    b = binned_residual([1.0, 3.0, 10.0, 20.0, 5.0], [0.0, 0.5, 1.0, 2.0, 9.0], [0.0, 1.0, 2.0], variable="x")
    assert b.count.tolist() == [2, 2]                        # 9.0 is outside, 2.0 is in the last bin
    assert b.mean.tolist() == [2.0, 15.0] and b.spread == 13.0


def test_diagnose_residual_report_is_json_ready():
    rng = np.random.default_rng(9)
    n = 3000
    u = rng.standard_normal(n)
    y = np.sin(np.arange(n) / 50.0)
    yhat = y - 0.1 * np.roll(u, 3)
    rep = diagnose_residual(y, yhat, name="pos", inputs={"u": u}, velocity=np.cos(np.arange(n) / 50.0),
                            position=y, dt=1e-3)
    assert rep.cross["u"].peak_lag == 3
    assert rep.ljung_box.is_white()
    d = json.loads(json.dumps(rep.to_dict()))
    assert d["name"] == "pos" and d["cross_correlation"]["u"]["peak_lag"] == 3
    assert len(d["bins"]["velocity sign"]["mean"]) == 3


def test_perfect_fit_does_not_break_the_diagnostics():
    y = np.sin(np.arange(500) / 10.0)
    rep = diagnose_residual(y, y, inputs={"u": y})
    assert rep.rmse == 0.0 and rep.fit == 100.0
    assert rep.ljung_box.pvalue == 1.0 and rep.ess.n_eff == 500


@pytest.mark.parametrize("n, seed", [(300, 3), (24841, 4)])
def test_ljung_box_equals_statsmodels_acorr_ljungbox(n, seed):
    # the FFT autocorrelations give statsmodels' own statistic and p-value, on a white and on
    # a coloured series (an AR(1) plus a slow drift), at two record lengths
    from statsmodels.stats.diagnostic import acorr_ljungbox
    rng = np.random.default_rng(seed)
    for x in (rng.standard_normal(n), ar1(0.05, n, seed=seed) + np.cumsum(rng.normal(size=n)) * 1e-3):
        ours = ljung_box(x, lags=17)
        ref = acorr_ljungbox(x, lags=[17], return_df=True)
        assert ours.statistic == pytest.approx(float(ref["lb_stat"].iloc[0]), rel=1e-10)
        assert ours.pvalue == pytest.approx(float(ref["lb_pvalue"].iloc[0]), rel=1e-8, abs=1e-300)
