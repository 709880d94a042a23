"""Tests of stewartsim.diagnosis.acceptance: the noise floor, the held-out and BIC tests, whiteness, what is left."""

from collections import OrderedDict

import numpy as np
import pytest

from stewartsim.diagnosis import acceptance
from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec
from stewartsim.diagnosis.engine import Engine, Model

T = 1e-3 * np.arange(4000)
U = np.sin(2 * np.pi * 0.5 * T)
SIGMA = 1e-3


class Line:
    """y = (1 + gain) u + offset."""

    outputs, n = ("m.y",), T.size

    def supports(self, p):
        return p in ("m.offset", "m.gain")

    def nominal(self, p):
        return 0.0

    def simulate(self, overrides, stop=None):
        return {"m.y": ((1 + overrides.get("m.gain", 0.0)) * U + overrides.get("m.offset", 0.0))[:stop]}


LIB = EffectLibrary(tuple(effect_from_spec({"name": n, "parameters": {f"m.{n}": 1.0}, "step": 0.1,
                                            "bounds": [-1.0, 1.0]}) for n in ("offset", "gain")))


def engine(y):
    eng = Engine(Line(), {"m.y": y}, LIB, DiagnosisConfig(), T, {"u": U}, False)
    eng.w["m.y"] = SIGMA
    return eng


def model(**effects):
    return Model(np.zeros(0), OrderedDict((k, [v]) for k, v in effects.items()))


def test_noise_floor_of_a_smooth_signal_is_its_white_noise():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 5000)
    assert acceptance.noise_floor(np.sin(t) + rng.normal(0, 1e-3, t.size)) == pytest.approx(1e-3, rel=0.05)
    # sparse events (each spike touches 4 third differences: 0.8 % of them here) are not noise
    y = np.sin(t) + rng.normal(0, 1e-3, t.size)
    y[::500] += 0.05
    assert acceptance.noise_floor(y) == pytest.approx(1e-3, rel=0.15)
    with pytest.raises(ValueError, match="need at least 4 samples"):
        acceptance.noise_floor([1.0, 2.0])


def test_the_true_effect_passes_and_a_wrong_one_does_not():
    y = 1.2 * U + np.random.default_rng(1).normal(0, SIGMA, T.size)
    eng = engine(y)
    nominal, right, wrong = (eng.evaluate(m) for m in (model(), model(gain=0.2), model(offset=0.05)))
    assert acceptance.compare(eng, nominal, right, 1)["reasons"] == []
    tests = acceptance.compare(eng, nominal, wrong, 1)
    assert any("held-out" in r for r in tests["reasons"]) and tests["improvement"] < 0
    assert acceptance.bic(eng, right, 1) < acceptance.bic(eng, nominal, 0)
    assert acceptance.white(eng, right) and not acceptance.white(eng, nominal)
    assert acceptance.at_noise_floor(eng, right) and acceptance.n_params(eng, right.model) == 1


def test_a_residual_left_is_described_by_its_signature():
    y = U + 0.05 * np.sin(2 * np.pi * 7.0 * T) + np.random.default_rng(2).normal(0, SIGMA, T.size)
    eng = engine(y)
    (u,) = acceptance.unexplained(eng, eng.evaluate(model()))
    assert u.signal == "m.y" and u.dominant_frequency == pytest.approx(7.0, abs=0.5)
    assert u.rmse > 10 * u.noise_floor and "not white" in u.text and "spectral peak at 7" in u.text
    # the model that has the ripple leaves only white noise: nothing is unexplained
    white = engine(U + np.random.default_rng(3).normal(0, SIGMA, T.size))
    assert acceptance.unexplained(white, white.evaluate(model())) == []


def test_signal_errors_of_a_perfect_fit():
    e = acceptance.signal_errors("y", U, U, None)
    assert e.rmse == 0.0 and e.relative_error == 0.0 and e.fit == pytest.approx(100.0)


def test_unbiased_rejects_a_constant_bias_that_ljung_box_passes():
    rng = np.random.default_rng(3)
    noise = rng.standard_normal(3000)
    bias = 0.2 + noise   # 11 standard errors of the mean: Ljung-Box demeans and sees white noise
    assert acceptance.ljung_box(bias, 20).pvalue > 0.05
    assert not acceptance.unbiased(bias, 0.05)
    assert acceptance.unbiased(noise - noise.mean() + 0.5 * 1.96 / np.sqrt(noise.size), 0.05)
    # the band is z(1 - alpha/2) std / sqrt(n): just inside and just outside it
    z = 1.959963984540054 * np.std(noise) / np.sqrt(noise.size)
    centred = noise - noise.mean()
    assert acceptance.unbiased(centred + 0.99 * z, 0.05) and not acceptance.unbiased(centred + 1.01 * z, 0.05)
    assert acceptance.unbiased(np.zeros(10), 0.05) and not acceptance.unbiased(np.full(10, 1e-9), 0.05)


def test_a_biased_residual_is_not_white_and_above_its_floor_is_unexplained():
    rng = np.random.default_rng(4)
    noise = SIGMA * rng.standard_normal(T.size)
    for bias, left in ((0.3 * SIGMA, []), (3.0 * SIGMA, ["m.y"])):   # an offset the model lacks
        eng = engine(U + bias + noise)
        ev = eng.evaluate(model())
        assert acceptance.ljung_box(ev.r["m.y"][eng.skip:eng.ntr], eng.cfg.lags).pvalue > eng.cfg.alpha
        assert not acceptance.white(eng, ev)
        # at 0.3 sigma the RMSE is within the noise factor of the floor: white or not, nothing is left
        assert [u.signal for u in acceptance.unexplained(eng, ev)] == left
        assert acceptance.white(eng, eng.evaluate(model(offset=bias)))
