"""Tests of stewartsim.diagnosis.staircase: the quantum of a rounding, searched from the residual it leaves.

A toy loop: two legs whose commands x_i are rounded to whole pulses of 1/P and then pass a
second-order servo (the loop's answer to the rounding, 40 ms long, is linear); the compared
signals are each leg's position and their sum. The quanta are random (seeded per test).
"""

import numpy as np
import pytest
from scipy.signal import lfilter

from stewartsim.diagnosis import staircase
from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.diagnose import _nominal, diagnose
from stewartsim.diagnosis.effects import EffectLibrary, check_effect, effect_from_spec
from stewartsim.diagnosis.engine import Engine
from stewartsim.errors import InputError

DT = 1e-3
T = DT * np.arange(4000)
#: two legs' commands: slow sines with reversals at several positions
X = (0.05 * np.sin(2 * np.pi * 0.35 * T) + 0.012 * np.sin(2 * np.pi * 1.1 * T + 0.4),
     0.04 * np.cos(2 * np.pi * 0.27 * T) + 0.015 * np.sin(2 * np.pi * 0.8 * T))
#: a discrete second-order servo (poles 0.93 +- 0.05j), unit static gain
A = np.array([1.0, -1.86, 0.8674])
B = np.array([A.sum()])
SIGNALS = ("leg1.y", "leg2.y", "sum.y")


class Loop:
    """Commands rounded to whole pulses of ``1 / ctl.P`` (0: none), then the servo; records the commands too."""

    outputs = SIGNALS + ("ctl.cmd1", "ctl.cmd2")
    n = T.size

    def supports(self, p):
        return p == "ctl.P"

    def nominal(self, p):
        return 0.0

    def simulate(self, overrides, stop=None):
        P = overrides.get("ctl.P", 0.0)
        cmd = [np.round(x * P) / P if P > 0 else x for x in X]
        y = [lfilter(B, A, c) for c in cmd]
        out = {"leg1.y": y[0], "leg2.y": y[1], "sum.y": y[0] + 0.5 * y[1], "ctl.cmd1": cmd[0], "ctl.cmd2": cmd[1]}
        return {k: v[:stop] for k, v in out.items()}


def quantum_effect(**over):
    spec = {"name": "quantisation", "parameters": {"ctl.P": "reciprocal"}, "unit": "m", "step": 1e-5,
            "bounds": [0.0, 1e-3], "evidence": "staircase", "signals": ["ctl.cmd1", "ctl.cmd2"]}
    return effect_from_spec({**spec, **over})


LIB = EffectLibrary((quantum_effect(),
                     effect_from_spec({"name": "offset", "parameters": {"ctl.offset": 1.0}, "unit": "m",
                                       "step": 1e-5, "bounds": [-1e-3, 1e-3]})))
NOISE = 0.3e-6


def record(q, seed):
    rng = np.random.default_rng(seed)
    out = Loop().simulate({"ctl.P": 1.0 / q} if q else {})
    return {s: out[s] + NOISE * rng.standard_normal(T.size) for s in SIGNALS}


def engine(measured):
    eng = Engine(Loop(), measured, LIB, DiagnosisConfig(), T, {}, False)
    return eng, _nominal(eng)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_search_finds_a_random_quantum_that_a_fit_cannot_reach(seed):
    q = float(np.exp(np.random.default_rng(seed).uniform(np.log(2e-5), np.log(2e-4))))
    eng, nom = engine(record(q, seed))
    found = staircase.search(eng, nom, LIB["quantisation"])
    assert found.why == ""
    # the basin of the fit cost is about q / span(x) wide (1e-3 here): the search lands in it
    assert abs(found.quantum - q) < 1e-4 * q, (found.quantum, q)
    assert found.explained > 0.9 and found.r2 > 0.999
    lo, hi = found.interval
    assert lo <= found.quantum <= hi and lo <= q <= hi and hi - lo < 1e-4 * q
    # one step beside the found quantum (the fit's own perturbation) already loses most of the gain
    out = Loop().simulate({"ctl.P": 1.0 / (found.quantum * 1.002)})
    off = sum(np.sum((record(q, seed)[s] - out[s]) ** 2) for s in SIGNALS)
    at = sum(np.sum((record(q, seed)[s] - Loop().simulate({"ctl.P": 1.0 / found.quantum})[s]) ** 2) for s in SIGNALS)
    assert off > 10 * at


def test_clean_record_finds_no_quantum():
    eng, nom = engine(record(0.0, 7))
    found = staircase.search(eng, nom, LIB["quantisation"])
    assert found.why and np.isnan(found.quantum), found


def test_search_says_when_the_rounded_signals_are_not_recorded():
    eng, nom = engine(record(5e-5, 1))
    missing = quantum_effect(signals=["ctl.cmd1", "ctl.nothing"])
    assert "not recorded (ctl.nothing)" in staircase.search(eng, nom, missing).why


def test_diagnose_names_the_quantum_and_holds_it():
    q = 7.3e-5
    d = diagnose(Loop(), record(q, 11), LIB, time=T)
    assert d.effects == ["quantisation"], (d.effects, d.stop_reason)
    assert abs(d.estimate("quantisation")[0] - q) < 1e-4 * q
    step = next(st for st in d.steps if st.kind == "effect")
    assert step.ci95[0][0] <= q <= step.ci95[0][1]
    assert any("staircase search finds a quantum" in n for n in d.notes)


def test_fourier_score_agrees_with_the_exact_rounding():
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.normal(0, 2e-5, 3000)) + 0.37   # far from 0: the phase of the grid's origin counts
    z = rng.normal(0, 1, x.size)
    f, N = staircase._fourier_score(x, z, 2e-5, 2e-4)
    k = rng.integers(0, f.size, 25)
    exact = np.array([z @ staircase.sawtooth(x, 1.0 / fk) for fk in f[k]])
    # four harmonics hold 87 % of the sawtooth's energy (sum 1/m^2 over 6/pi^2), and the
    # gridding adds a little: close, not equal; a wrong phase or sign gives about 0 or below
    assert np.corrcoef(N[k], exact)[0, 1] > 0.85


def test_sawtooth_is_the_rounding_error():
    x = np.array([0.0, 0.4e-5, 0.6e-5, -1.26e-5])
    assert np.allclose(staircase.sawtooth(x, 1e-5), [0.0, -0.4e-5, 0.4e-5, 0.26e-5], atol=1e-18)


def test_staircase_needs_its_signals_and_one_magnitude():
    with pytest.raises(InputError, match="staircase' and signals"):
        quantum_effect(signals=[])
    with pytest.raises(InputError, match="staircase' and signals"):
        effect_from_spec({"name": "o", "parameters": {"m.o": 1.0}, "step": 1.0, "bounds": [-1, 1], "signals": ["m.x"]})
    e = quantum_effect()
    assert check_effect(e) is e
