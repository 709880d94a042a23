"""Tests of stewartsim.diagnosis.selection: sparse screening, look-alike groups, the Coulomb-vs-delay tie-break."""

from types import SimpleNamespace

import numpy as np
import pytest

from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec
from stewartsim.diagnosis.result import Candidate
from stewartsim.diagnosis.selection import collinear, omp_order, reversal_evidence, reversal_steps, select

DT = 1e-3
T = np.arange(0.0, 4.0, DT)
V = np.cos(2 * np.pi * 0.7 * T) + 0.4 * np.cos(2 * np.pi * 1.9 * T + 0.5)   # a velocity with reversals


def lagged(x, tau=0.02):
    """First-order lag of `x` (the servo's response to a force step)."""
    y, a = np.zeros_like(x), DT / (tau + DT)
    for k in range(1, x.size):
        y[k] = y[k - 1] + a * (x[k] - y[k - 1])
    return y


COULOMB = lagged(-np.sign(V))        # what Coulomb friction leaves in a servo's position
DELAY = -V                           # what a delay leaves: minus the velocity times T


def test_omp_picks_the_atoms_that_explain_the_residual_together():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(500, 40))
    X[:, 7] = X[:, 3] + 0.05 * rng.normal(size=500)        # a look-alike of column 3
    r = 2.0 * X[:, 3] + 1.0 * X[:, 30] + 0.05 * rng.normal(size=500)
    order = omp_order(X, r, 8, 1e-3)
    assert {k for k, _ in order[:2]} == {3, 30} and len(order) == 2
    assert sum(g for _, g in order) == pytest.approx(1.0, abs=2e-3)
    assert [j for j, _ in collinear(X, 3, 0.98)] == [7]


def test_reversal_steps_see_a_step_and_not_a_line():
    w = 100
    steps, var, _ = reversal_steps(COULOMB, V, w)
    assert steps.size >= 4 and np.all(np.abs(steps) > 0.3)
    line, _, _ = reversal_steps(DELAY, V, w)
    assert np.max(np.abs(line)) < 0.05 * np.min(np.abs(steps))
    assert 0 < var < 1


@pytest.mark.parametrize("seed", range(4))
def test_the_residual_of_coulomb_friction_has_the_step_a_delay_lacks(seed):
    rng = np.random.default_rng(seed)
    sigma = 0.05
    scale, noise = rng.uniform(0.5, 3.0), rng.normal(size=T.size)
    z_coulomb, rho_coulomb, k = reversal_evidence((scale * COULOMB) / sigma + noise, [V], 100)
    z_delay, rho_delay, _ = reversal_evidence((scale * 3.0 * DELAY) / sigma + noise, [V], 100)
    z_noise, _, _ = reversal_evidence(noise, [V], 100)
    assert k >= 4 and z_coulomb > 100 and rho_coulomb > 0.5
    assert rho_delay < 0.05 and abs(z_noise) < 3


def fake_engine(names, evidence):
    lib = EffectLibrary(tuple(effect_from_spec({"name": n, "parameters": {f"m.{n}": 1.0}, "step": 1.0,
                                                "bounds": [-10.0, 10.0], "evidence": evidence.get(n, "")})
                              for n in names))
    cfg = DiagnosisConfig(sparse_above=0)
    eng = SimpleNamespace(lib=lib, cfg=cfg, notes=[], velocity_var="v", skip=0, ntr=T.size, dt=DT, signals=("y",))
    return eng, SimpleNamespace(outputs={"v": V, "y": np.zeros_like(T)}, model=SimpleNamespace(effects={}))


@pytest.mark.parametrize("truth", ["coulomb", "delay"])
def test_tie_break_names_coulomb_when_the_residual_steps_and_a_delay_when_it_does_not(truth):
    rng = np.random.default_rng(11)
    cols = {"coulomb": COULOMB[:, None], "delay": DELAY[:, None], "offset": np.ones((T.size, 1)),
            "other": rng.normal(size=(T.size, 1))}
    eng, ev = fake_engine(list(cols), {"coulomb": "velocity_sign", "delay": "lag"})
    r = (2.0 * cols[truth][:, 0] if truth == "coulomb" else 3.0 * DELAY) / 0.05 + rng.normal(size=T.size)
    cands = [Candidate(effect=n, status="screened", explained=0.1) for n in cols]
    select(eng, ev, cands, cols, r, float(r @ r))
    status = {c.effect: c.status for c in cands}
    other = "delay" if truth == "coulomb" else "coulomb"
    assert status[truth] == "screened"
    assert status[other] != "screened" and ("velocity-sign" in status[other] or "not selected" in status[other])
    assert status["other"].startswith("not selected")


def test_look_alikes_are_named_and_fitted_beside_the_pick():
    rng = np.random.default_rng(5)
    a = rng.normal(size=T.size)
    cols = {"base_angle_3": a[:, None], "platform_angle_3": (a + 0.02 * rng.normal(size=T.size))[:, None],
            "x": rng.normal(size=(T.size, 1))}
    eng, ev = fake_engine(list(cols), {})
    r = 4.0 * a + 0.05 * rng.normal(size=T.size)
    cands = [Candidate(effect=n, status="screened") for n in cols]
    select(eng, ev, cands, cols, r, float(r @ r))
    status = {c.effect: c.status for c in cands}
    # the pick and its look-alike go to the closed-loop fit; the unrelated column does not
    assert status["base_angle_3"] == status["platform_angle_3"] == "screened" and status["x"] != "screened"
    fitted = eng.sparse_support[0][0]
    other = ({"base_angle_3", "platform_angle_3"} - {fitted}).pop()
    assert eng.alternatives == {other: fitted}
    assert eng.sparse_support[0][1] > 0.9 and len(eng.sparse_support) == 1
    assert any(fitted in n and other in n and "look alike to the linear screening" in n for n in eng.notes)
