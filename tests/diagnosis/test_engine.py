"""Tests of stewartsim.diagnosis.engine: the record split, the run cache, failed runs, weights and slots."""

from collections import OrderedDict

import numpy as np
import pytest

from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.effects import Calibration, EffectLibrary, effect_from_spec
from stewartsim.diagnosis.engine import CACHE_SIZE, Engine, Model, Slot
from stewartsim.diagnosis.simulator import SimulationFailed

T = 1e-3 * np.arange(1000)
U = np.sin(2 * np.pi * T)


class Counting:
    """y = (1 + gain) u + offset; counts its runs; fails for offset > 0.5."""

    outputs, n = ("m.y",), T.size

    def __init__(self):
        self.runs = 0

    def supports(self, p):
        return p in ("m.offset", "m.gain")

    def nominal(self, p):
        return {"m.offset": 0.0, "m.gain": 0.5}[p]

    def simulate(self, overrides, stop=None):
        self.runs += 1
        if overrides.get("m.offset", 0.0) > 0.5:
            raise SimulationFailed("offset too large")
        return {"m.y": ((1 + overrides.get("m.gain", 0.5)) * U + overrides.get("m.offset", 0.0))[:stop]}


LIB = EffectLibrary((effect_from_spec({"name": "offset", "parameters": {"m.offset": 1.0}, "step": 0.1,
                                       "bounds": [-1.0, 1.0]}),
                     effect_from_spec({"name": "delay", "parameters": {"m.delay": 1.0}, "step": 1e-3,
                                       "bounds": [0.0, 0.01], "resolution": 1e-3})),
                    (Calibration("m.gain", (-0.5, 0.5)),))


def engine(sim=None, **cfg):
    return Engine(sim or Counting(), {"m.y": 1.5 * U}, LIB, DiagnosisConfig(**cfg), T, {"u": U}, False)


def test_the_record_is_split_and_the_inputs_get_their_rates():
    eng = engine(train_fraction=0.6)
    assert eng.ntr == 600 and eng.dt == pytest.approx(1e-3)
    assert set(eng.inputs) == {"u", "d(u)/dt"}
    assert eng.inputs["d(u)/dt"][100] == pytest.approx(2 * np.pi * np.cos(2 * np.pi * 0.1), rel=1e-3)
    # a parameter the simulator does not have: the effect is named, not run
    assert eng.available == {"offset": [], "delay": ["m.delay"]}
    assert eng.nsel == 850  # the last 15 % is the test part (test_fraction)
    with pytest.raises(ValueError, match="too short to split: 1000 samples give 990 to fit, 10 to select and 0 to test"):
        engine(train_fraction=0.99, test_fraction=0.0)
    with pytest.raises(ValueError, match="test_fraction must be in"):
        engine(train_fraction=0.9, test_fraction=0.2)
    with pytest.raises(ValueError, match=r"does not return \['m.z'\]"):
        Engine(Counting(), {"m.z": U}, LIB, DiagnosisConfig(), T, {}, False)


def test_a_model_runs_once_and_the_cache_keeps_the_last_ones():
    sim = Counting()
    eng = engine(sim)
    m = Model(np.zeros(1), OrderedDict(offset=[0.1]))
    a, b = eng.run(m), eng.run(m.copy())
    assert a is b and sim.runs == 1 and eng.n_sims == 1
    eng.run(m, stop=eng.ntr)                                  # the train part is another run
    assert sim.runs == 2 and len(eng.run(m, stop=eng.ntr)["m.y"]) == eng.ntr
    for k in range(CACHE_SIZE):
        eng.run(m.with_effect("offset", [0.001 * k]))
    eng.run(m)                                                # pushed out of the cache: runs again
    assert sim.runs == 2 + CACHE_SIZE + 1
    assert eng.phase_runs == {"nominal": eng.n_sims}


def test_a_failed_run_is_none_and_noted():
    eng = engine()
    assert eng.run(Model(np.zeros(1), OrderedDict(offset=[0.9]))) is None
    assert eng.n_failed == 1 and eng.notes == ["a run failed and was scored as failed: offset too large"]


def test_overrides_and_weighted_residuals():
    eng = engine()
    m = Model(np.array([0.2]), OrderedDict(offset=[0.1]))
    assert eng.overrides(m) == {"m.gain": pytest.approx(0.6), "m.offset": 0.1}
    eng.w["m.y"] = 0.1
    ev = eng.evaluate(m)
    assert ev.r["m.y"] == pytest.approx((1.5 * U - (1.6 * U + 0.1)) / 0.1)
    assert ev.train_cost == pytest.approx(np.mean(ev.r["m.y"][:eng.ntr] ** 2))


def test_slots_of_a_model():
    eng = engine()
    m = Model(np.zeros(1), OrderedDict(offset=[0.0], delay=[0.0]))
    assert [s.key for s in eng.slots_of(m)] == [("cal", "m.gain", 0), ("eff", "offset", 0)]
    assert [s.key for s in eng.slots_of(m, free="delay")][-1] == ("eff", "delay", 0)
    s = Slot("eff", "offset", 0, 0.1, -1.0, 1.0)
    m.set(s, 0.25)
    assert m.get(s) == 0.25 and m.copy().get(s) == 0.25


def test_a_batch_larger_than_the_cache_returns_every_run():
    """A screening of ~100 candidates runs more models at once than the cache holds."""
    sim = Counting()
    eng = engine(sim)
    offsets = np.linspace(-0.4, 0.4, CACHE_SIZE + 30)
    outs = eng.run_many([Model([0.0], OrderedDict(offset=[o])) for o in offsets])
    assert len(outs) == offsets.size and sim.runs == offsets.size
    for o, out in zip(offsets, outs):
        assert np.allclose(out["m.y"], 1.5 * U + o)
