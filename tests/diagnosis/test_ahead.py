"""Tests of runs made ahead (Engine.run_many(ahead=...)) and the fit's batched runs: same results, counts, cache and notes."""

from collections import OrderedDict

import numpy as np
import pytest

from stewartsim.diagnosis import engine as engine_module
from stewartsim.diagnosis import fitting
from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.engine import Engine, Model

from tests.diagnosis.test_engine import LIB, T, Counting


class Delayed(Counting):
    """Counting with a delay of whole milliseconds: y(t) = (1 + gain) u(t - delay) + offset."""

    def supports(self, p):
        return p in ("m.offset", "m.gain", "m.delay")

    def nominal(self, p):
        return {"m.offset": 0.0, "m.gain": 0.5, "m.delay": 0.0}[p]

    def simulate(self, overrides, stop=None):
        out = super().simulate(overrides, stop)
        k = int(round(overrides.get("m.delay", 0.0) / 1e-3))
        y = out["m.y"]
        return {"m.y": np.concatenate([np.full(k, y[0]), y[:y.size - k]])}


class InlinePool:
    """A stand-in for the worker pool: runs each batch here, and records its size."""

    def __init__(self, sim):
        engine_module._pool_init(sim)
        self.batches = []

    def map(self, fn, jobs):
        jobs = list(jobs)
        self.batches.append(len(jobs))
        return [fn(j) for j in jobs]

    def shutdown(self, **kw):
        pass


def engines():
    """(engine without a pool, its simulator), (engine with an inline pool, its simulator, the pool)."""
    a, b = Delayed(), Delayed()
    truth = Delayed().simulate({"m.offset": 0.2, "m.delay": 0.003})["m.y"]
    measured = {"m.y": truth + 0.01 * np.cos(31 * T)}
    ea = Engine(a, measured, LIB, DiagnosisConfig(), T, {}, False)
    eb = Engine(b, measured, LIB, DiagnosisConfig(), T, {}, False)
    eb.pool, eb.workers = InlinePool(b), 2
    return (ea, a), (eb, b, eb.pool)


def model(offset, gain=0.0):
    return Model(np.array([gain]), OrderedDict(offset=[offset]))


def same_state(ea, eb):
    assert (ea.n_sims, ea.n_failed, ea.phase_runs, ea.notes) == (eb.n_sims, eb.n_failed, eb.phase_runs, eb.notes)
    assert list(ea.cache) == list(eb.cache)


def test_a_run_made_ahead_is_counted_when_taken_and_not_run_again():
    (ea, a), (eb, b, pool) = engines()
    out = eb.run_many([model(0.1)], ahead=[model(0.2), model(0.9), model(0.1)])
    assert pool.batches == [3] and b.runs == 3           # 0.1 once; 0.2 and the failing 0.9 beside it
    assert eb.n_sims == 1 and eb.notes == [] and len(eb.ahead) == 2
    assert np.array_equal(out[0]["m.y"], ea.run(model(0.1))["m.y"])
    ea.set_phase("next")
    eb.set_phase("next")
    for m in (model(0.2), model(0.9), model(0.3)):
        ra, rb = ea.run(m), eb.run(m)
        assert (ra is None) == (rb is None) and (ra is None or np.array_equal(ra["m.y"], rb["m.y"]))
    assert b.runs == 4 and not eb.ahead                  # only 0.3 ran: 0.2 and 0.9 were taken
    same_state(ea, eb)
    assert eb.notes == ["a run failed and was scored as failed: offset too large"] and eb.phase_runs == {
        "nominal": 1, "next": 3}


def test_ahead_needs_a_pool_and_a_run_to_go_beside():
    (ea, a), (eb, b, pool) = engines()
    ea.run_many([model(0.1)], ahead=[model(0.2)])
    assert a.runs == 1 and not ea.ahead                  # no pool: nothing ahead
    eb.run_many([model(0.1)])
    eb.run_many([model(0.1)], ahead=[model(0.2)])        # a cache hit: nothing runs, nothing ahead
    assert b.runs == 1 and not eb.ahead and pool.batches == []


def test_fits_with_runs_ahead_and_batched_grid_steps_are_the_same_as_one_by_one():
    (ea, a), (eb, b, pool) = engines()
    for e in (ea, eb):
        m = model(0.05, 0.1).with_effect("delay", [0.0])
        ev = fitting.fit(e, m, e.slots_of(m, free="delay"))
        e.results = (ev.model.calib.tolist(), {k: v.tolist() for k, v in ev.model.effects.items()}, ev.train_cost,
                     ev.fit_info["info"]["nfev"], ev.fit_info["profile"])
        sc = fitting.scan(e, model(0.02), LIB["offset"])
        e.results += (sc.effects["offset"].tolist(),)
    assert ea.results == eb.results
    assert ea.results[1]["delay"] == [pytest.approx(0.003)] and ea.results[1]["offset"][0] == pytest.approx(0.2, abs=1e-2)
    assert 4 in pool.batches and b.runs > eb.n_sims      # a trial point, its two columns and its full record
    same_state(ea, eb)
