"""The final refinement (refine.py): backward elimination of a superfluous effect, and the swap of a pick for its look-alike.

A toy record y = f_a + f_c + noise over linear effects. f_b looks like f_a to a linear
screening (cosine about 0.99: f_b = f_a + 0.15 g), so a loop may have picked b; f_d is an
effect the record does not hold. The refinement starts from such a final model, fitted,
with the look-alike pairs a sparse screening would have set (``eng.lookalike_pairs``).
"""

from collections import OrderedDict

import numpy as np
import pytest

from stewartsim.diagnosis import acceptance, fitting, refine
from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.diagnose import BIC_TIE, _nominal
from stewartsim.diagnosis.engine import Engine, Model
from stewartsim.diagnosis.result import StepResult
from tests.diagnosis.test_joint_fit import linear_toy


def toy(seed: int, apart: float = 0.15):
    """Simulator, measured record, library and time; f_b = f_a + `apart` g."""
    rng = np.random.default_rng(seed)
    n = 2000
    t = np.arange(n) / n
    u1 = np.sin(2 * np.pi * rng.uniform(2.5, 3.5) * t)
    g = np.sin(2 * np.pi * rng.uniform(11.0, 13.0) * t + rng.uniform(0.0, 6.0))
    F = {"a": u1, "b": u1 + apart * g, "c": np.sin(2 * np.pi * rng.uniform(6.0, 8.0) * t + 1.0),
         "d": np.sin(2 * np.pi * rng.uniform(20.0, 30.0) * t + rng.uniform(0.0, 6.0))}

    sim, lib = linear_toy(F, n)
    amplitude = float(rng.uniform(0.5, 2.0))
    y = amplitude * (F["a"] + F["c"]) + rng.normal(0.0, 1e-3, n)
    return sim, {"m.y": y}, lib, t, amplitude


def engine_at(seed, names, pairs, apart=0.15):
    """An engine on the toy record, `pairs` as the sparse screening's look-alikes, and the model of `names` fitted."""
    sim, meas, lib, t, amplitude = toy(seed, apart)
    eng = Engine(sim, meas, lib, DiagnosisConfig(), t, {}, False)
    _nominal(eng)
    eng.lookalike_pairs = {frozenset(p) for p in pairs}
    m = Model(np.zeros(0), OrderedDict((n, [0.5]) for n in names))
    current = fitting.fit(eng, m, eng.slots_of(m))
    return eng, current, amplitude


@pytest.mark.parametrize("seed", [0, 5])
def test_backward_elimination_drops_the_effect_the_record_does_not_hold(seed):
    eng, current, amplitude = engine_at(seed, ["a", "d", "c"], [("a", "b")])
    assert abs(current.model.effects["d"][0]) < 1e-3  # fitted, but at about nothing
    steps = []
    out = refine.refine(eng, current, steps, None)
    assert list(out.model.effects) == ["a", "c"]
    for n in ("a", "c"):
        assert out.model.effects[n][0] == pytest.approx(amplitude, rel=1e-3)
    assert [(s.kind, s.effect) for s in steps] == [("removal", "d")]
    assert steps[0].delta_bic < 0 and "backward elimination" in steps[0].reason
    assert any(n.startswith("d removed by the final backward elimination") for n in eng.notes)


@pytest.mark.parametrize("seed", [1, 8])
def test_swap_replaces_a_look_alike_pick_by_the_effect_the_record_holds(seed):
    eng, current, amplitude = engine_at(seed, ["b", "c"], [("a", "b")])
    assert current.train_cost > 10.0  # b leaves 0.15 g: far above the noise floor
    steps = []
    out = refine.refine(eng, current, steps, None)
    assert sorted(out.model.effects) == ["a", "c"]
    for n in ("a", "c"):
        assert out.model.effects[n][0] == pytest.approx(amplitude, rel=1e-3)
    assert [(s.kind, s.effect) for s in steps] == [("removal", "b"), ("effect", "a")]
    assert steps[1].heldout_improvement > 0.5  # a added last to c: the held-out error falls
    assert out.train_cost < 2.0
    assert any(n.startswith("b replaced by its look-alike a") for n in eng.notes)


def test_swap_reaches_a_look_alike_of_a_look_alike():
    """Pairs (b, x) and (x, a): the pick b's look-alike a through their common look-alike x."""
    eng, current, amplitude = engine_at(2, ["b", "c"], [("b", "d"), ("d", "a")])
    out = refine.refine(eng, current, [], None)
    assert sorted(out.model.effects) == ["a", "c"]


@pytest.mark.parametrize("seed", [1, 2])
def test_look_alikes_the_record_cannot_tell_apart_are_named_not_swapped(seed):
    """f_b = f_a + 5e-5 g: a, the truth, lowers the BIC, but by less than BIC_TIE: b stays, named with a."""
    eng, current, amplitude = engine_at(seed, ["b", "c"], [("a", "b")], apart=5e-5)
    m = Model(np.zeros(0), OrderedDict(a=[amplitude], c=[amplitude]))
    truth = acceptance.compare(eng, current, fitting.fit(eng, m, eng.slots_of(m)), 0)["delta_bic"]
    assert -BIC_TIE < truth < 0  # the record's case: the swap would lower the BIC, not clearly
    steps = []
    out = refine.refine(eng, current, steps, None)
    assert sorted(out.model.effects) == ["b", "c"] and steps == []
    tie = [n for n in eng.notes if n.startswith("b and a cannot be told apart on this record")]
    assert len(tie) == 1 and f"BICs are {truth:+.3g} apart" in tie[0]


def test_an_effect_removed_before_does_not_come_back_in_a_swap():
    """The loop took `a` out once (a removal step): the final model keeps b, whose look-alike it is (no effect listed twice)."""
    eng, current, _ = engine_at(1, ["b", "c"], [("a", "b")])
    steps = [StepResult(index=0, kind="removal", effect="a", title="a removed")]
    out = refine.refine(eng, current, steps, None)
    assert sorted(out.model.effects) == ["b", "c"] and len(steps) == 1


def test_nothing_without_a_sparse_screening():
    """No look-alike pairs (EMPS, a small library): the model comes back as it is, without a run."""
    eng, current, _ = engine_at(4, ["b", "d", "c"], [])
    runs = eng.n_sims
    steps = []
    assert refine.refine(eng, current, steps, None) is current
    assert eng.n_sims == runs and steps == []
