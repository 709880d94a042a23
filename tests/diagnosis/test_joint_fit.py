"""The sparse screening's picks fitted together when none passes alone (diagnose._fit_support), and the report's look-alike list.

A toy record y = f_a + f_b + noise over 14 candidate columns (so the screening is sparse):
f_b = c(t) f_a + 0.3 u2 with c = -0.5 on the train part and -0.5 + shift after it, so that
either effect fitted alone on the train part predicts the held-out part worse than the
nominal model: only the two together pass.
"""

import types

import numpy as np
import pytest

from stewartsim.diagnosis.diagnose import diagnose
from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec
from stewartsim.diagnosis.report import _apart_lines



def linear_toy(F: dict, n: int):
    """``y = sum_k m.k F[k]``: a simulator of `n` samples and a library of one effect per column of `F`."""

    class Toy:
        outputs = ("m.y",)

        def supports(self, p):
            return p.startswith("m.")

        def nominal(self, p):
            return 0.0

        def simulate(self, ov, stop=None):
            y = sum(ov.get(f"m.{k}", 0.0) * f for k, f in F.items())
            return {"m.y": y[:stop]}

    Toy.n = n
    lib = EffectLibrary(tuple(effect_from_spec({"name": k, "parameters": {f"m.{k}": 1.0}, "step": 0.1,
                                                "bounds": [-5.0, 5.0]}) for k in F))
    return Toy(), lib

def toy(seed: int, shift: float, amplitude: float = 1.0):
    rng = np.random.default_rng(seed)
    n = 2000
    t = np.arange(n) / n
    u1 = np.sin(2 * np.pi * rng.uniform(2.5, 3.5) * t)
    u2 = np.sin(2 * np.pi * rng.uniform(6.0, 8.0) * t + 1.0)
    c = np.where(t < 0.7, -0.5, -0.5 + shift)
    F = {"a": u1, "b": c * u1 + 0.3 * u2}
    for j in range(12):
        F[f"d{j}"] = np.sin(2 * np.pi * rng.uniform(9.0, 40.0) * t + rng.uniform(0.0, 6.0))

    sim, lib = linear_toy(F, n)
    y = amplitude * (F["a"] + F["b"]) + rng.normal(0.0, 1e-3, n)
    return sim, {"m.y": y}, lib, t


@pytest.mark.parametrize("seed", [0, 7])
def test_two_picks_that_fail_alone_are_fitted_together(seed):
    amplitude = float(np.random.default_rng(seed).uniform(0.5, 2.0))
    sim, meas, lib, t = toy(seed, shift=-1.0, amplitude=amplitude)
    d = diagnose(sim, meas, lib, time=t)
    assert sorted(d.effects) == ["a", "b"]
    for name in ("a", "b"):
        assert d.estimate(name)[0] == pytest.approx(amplitude, rel=1e-3)
    assert any("fitted together" in n for n in d.notes)
    first = [s for s in d.steps if s.kind == "effect"][0]
    assert first.heldout_improvement < 0  # the first pick alone is worse on the held-out part
    assert d.steps[-1].heldout_improvement > 0.5


def test_picks_that_pass_one_at_a_time_keep_the_one_at_a_time_path():
    sim, meas, lib, t = toy(3, shift=0.0)
    d = diagnose(sim, meas, lib, time=t)
    assert sorted(d.effects) == ["a", "b"]
    assert not any("fitted together" in n for n in d.notes)
    assert all(s.heldout_improvement > 0 for s in d.steps if s.kind == "effect")


def test_the_report_lists_the_pairs_that_cannot_be_told_apart():
    notes = ["coulomb and backlash cannot be told apart on this record (cosine +0.982 of their sensitivities)",
             "a run failed and was scored as failed: x"]
    lines = _apart_lines(types.SimpleNamespace(notes=notes))
    assert lines[0].startswith("## Cannot be told apart")
    assert [x for x in lines if x.startswith("* ")] == ["* " + notes[0]]
    assert _apart_lines(types.SimpleNamespace(notes=notes[1:])) == []
