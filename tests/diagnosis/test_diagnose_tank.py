"""stewartsim.diagnosis.diagnose on Tank Simulator records with undeclared effects (paper 000's story).

The records come from stewartsim.studies.tank.synthetic.tank_record: the paper's yaw sine replayed through
systems/tank_measured with effects on that its nominal description does not declare (the
nominal model knows no screw coupling, Da = 0), with encoder quantisation and tracker noise.
The library here is the narrowed one of tests/diagnosis/tank_templates.toml (nine templates,
per-leg vectors); the system's own library, every effect its FMUs mark, is swept in
tests/diagnosis/test_generator_sweep.py. One case runs in CI; every effect of the narrowed
library alone and five pairs are the slow sweep (`make test-slow`).
"""

from pathlib import Path

import numpy as np
import pytest

from stewartsim.diagnosis.diagnose import diagnose
from stewartsim.diagnosis.effects import load_effects
from stewartsim.diagnosis.simulator import FmuSimulator
from stewartsim.paths import SYSTEMS
from stewartsim.studies.tank.synthetic import MULTI_AXIS, TANK_CHANNELS, tank_record

RIG = SYSTEMS / "tank_measured"
TEMPLATES = load_effects(Path(__file__).with_name("tank_templates.toml"))


@pytest.fixture
def tank_fmus(require_fmus):
    """The FMUs of systems/tank_simulator and tank_measured (a failure, not a skip, when not built)."""
    return require_fmus("Trajectory", "InverseKinematics", "CouplingCompensator", "MotionController",
                        "ActuatorServo", "ForwardKinematics")


def run(effects, seed=0, duration=4.0, excitation=None):
    rec = tank_record(effects, duration=duration, seed=seed, excitation=excitation, library=TEMPLATES)
    outputs = [c.variable for c in TANK_CHANNELS["outputs"]]
    sim = FmuSimulator(RIG, rec.input_values(), outputs, time=rec.time)
    d = diagnose(sim, rec.measured(), TEMPLATES, time=rec.time,
                 inputs={"yaw": rec.input_values()["ik.pose.yaw"]})
    return rec, d


def assert_found(d, expected):
    """Exactly `expected`, each within 15 %, every signal the effects move well above its
    noise floor (nominal RMSE > 5 x floor) cut by >= 80 %, and no unexplained residual."""
    assert sorted(d.effects) == sorted(expected), (d.effects, d.stop_reason)
    for name, value in expected.items():
        est, value = np.atleast_1d(d.estimate(name)), np.atleast_1d(value)
        # per-leg effects: each component within 15 % of the largest one
        assert np.all(np.abs(est - value) <= 0.15 * np.max(np.abs(value))), (name, est, value)
    moved = [s for s in d.signals
             if np.sqrt(np.mean((d.measured[s] - d.nominal_outputs[s]) ** 2)) > 5 * d.noise[s]]
    assert moved, "the effect should show above the noise in some signal"
    for s in moved:
        assert d.rmse_reduction(s) >= 0.80, (s, d.rmse_reduction(s))
    assert not d.unexplained, [u.text for u in d.unexplained]


def test_undeclared_screw_coupling_is_found_and_measured(tank_fmus):
    """The paper's story: the mechanism has Da = 20 mm, the nominal model none."""
    rec, d = run({"screw_lead": 0.02}, seed=1)
    assert_found(d, {"screw_lead": 0.02})
    # the heave error it explains is the paper's ~1.6 mm
    z = d.measured["fk.pose.z"] - d.nominal_outputs["fk.pose.z"]
    assert 1.2e-3 < np.max(np.abs(z)) < 2.0e-3


def test_clean_tank_record_adds_nothing(tank_fmus):
    _, d = run({}, seed=2, duration=3.0)
    assert d.effects == []
    assert not d.unexplained


def one_leg(value, leg=1):
    """A per-leg effect on one leg only (the others exact)."""
    v = [0.0] * 6
    v[leg - 1] = value
    return v


SINGLE = [({"screw_lead": 0.02}, 3), ({"leg_length_offset": one_leg(0.001, 2)}, 4), ({"delay": 0.003}, 5),
          ({"base_joint_angle_error": one_leg(0.005, 3)}, 6),
          ({"platform_joint_angle_error": one_leg(0.005, 4)}, 7), ({"leg_scale_error": 0.01}, 8)]
PAIRS = [({"screw_lead": 0.02, "delay": 0.003}, 11),
         ({"screw_lead": 0.02, "leg_length_offset": one_leg(0.001, 1)}, 12),
         ({"leg_length_offset": one_leg(0.001, 5), "delay": 0.003}, 13),
         ({"screw_lead": 0.02, "base_joint_angle_error": one_leg(0.005, 2)}, 14),
         # was an xfail (a residual 1.5 times its floor left on encoder 1) until the signals were
         # weighted by their noise floor instead of their nominal RMSE (issue 15)
         ({"leg_scale_error": 0.01, "platform_joint_angle_error": one_leg(0.005, 6)}, 15)]


@pytest.mark.slow
@pytest.mark.parametrize("effects, seed", SINGLE + PAIRS)
def test_tank_effects_alone_and_in_pairs(effects, seed, tank_fmus):
    """The joint position errors need a multi-axis motion to tell apart (under the paper's yaw
    sine alone a base and a platform joint error look alike); every case runs on one."""
    _, d = run(effects, seed=seed, duration=6.0, excitation=MULTI_AXIS)
    assert_found(d, effects)
