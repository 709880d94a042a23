"""Issue 15: Coulomb friction in the tank servos is never reported as a delay (random magnitudes and seeds).

Records come from the project's generator (stewartsim.studies.tank.synthetic.tank_record) with
Coulomb friction in the six servos, its level and the noise seed drawn from a master seed
(``STEWARTSIM_SWEEP_SEED`` fixes it; a failure prints it). The diagnosis is offered Coulomb
friction, a delay and their other look-alikes, and must name Coulomb friction, within 10 %,
and no delay. The CI case is short (3 s, one effect to add); the slow sweep runs the
system's whole library on 6 s records with both excitations.
"""

import os
import secrets
import zlib

import numpy as np
import pytest

from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.diagnose import diagnose
from stewartsim.diagnosis.effects import library_for_system
from stewartsim.paths import SYSTEMS

MASTER = int(os.environ.get("STEWARTSIM_SWEEP_SEED", secrets.randbits(32)))
TANK = SYSTEMS / "tank_measured"
FMUS = ("InverseKinematics", "CouplingCompensator", "MotionController", "ActuatorServo", "ForwardKinematics")


def draw(*key):
    rng = np.random.default_rng([MASTER, *[zlib.crc32(str(k).encode()) for k in key]])
    return float(rng.uniform(50.0, 300.0)), int(rng.integers(0, 2 ** 31))


def coulomb_case(fc, seed, *, duration, excitation=True, names=None, config=None):
    from stewartsim.diagnosis.simulator import FmuSimulator
    from stewartsim.studies.tank.synthetic import MULTI_AXIS, TANK_CHANNELS, tank_record

    rec = tank_record({"coulomb": fc}, duration=duration, seed=seed, excitation=MULTI_AXIS if excitation else None)
    outputs = [c.variable for c in TANK_CHANNELS["outputs"]]
    sim = FmuSimulator(TANK, rec.input_values(), outputs, time=rec.time)
    lib = library_for_system(TANK)
    if names:
        lib = lib.select(names)
    return diagnose(sim, rec.measured(), lib, time=rec.time, config=config,
                    inputs={"yaw": rec.input_values()["ik.pose.yaw"]}, workers=2)


def check(d, fc):
    where = f"STEWARTSIM_SWEEP_SEED={MASTER}: Fc = {fc:.4g} N: named {d.effects} ({d.stop_reason})"
    assert not [n for n in d.effects if "delay" in n], where
    assert "coulomb" in d.effects, where
    est = d.estimate("coulomb")[0]
    assert abs(est - fc) <= 0.10 * fc, f"{where}: Fc estimated {est:.4g} N"


@pytest.mark.parametrize("case", range(2))
def test_coulomb_in_the_tank_servos_is_not_a_delay(case, require_fmus):
    """Two random draws, 3 s records, the look-alikes of Coulomb friction, one effect to add, sparse screening."""
    require_fmus(*FMUS)
    fc, seed = draw("ci", case)
    d = coulomb_case(fc, seed, duration=3.0, names=["delay", "controller_delay", "coulomb", "backlash",
                                                    "gain_error", "screw_lead"],
                     config=DiagnosisConfig(max_effects=1, sparse_above=0, n_fit=2))
    check(d, fc)


@pytest.mark.slow
@pytest.mark.parametrize("excitation", [True, False], ids=["multi-axis", "yaw"])
@pytest.mark.parametrize("case", range(3))
def test_coulomb_is_never_a_delay_with_the_whole_library(case, excitation, require_fmus):
    require_fmus(*FMUS)
    fc, seed = draw("slow", case, excitation)
    check(coulomb_case(fc, seed, duration=6.0, excitation=excitation), fc)


@pytest.mark.slow
def test_backlash_beside_its_coulomb_look_alike_is_told_apart_by_the_fit(require_fmus):
    """Backlash on one leg screens like Coulomb friction on it (|cosine| > 0.98): the look-alike
    is fitted beside the pick, and the closed-loop fit names the backlash (issue 15). Slow: on a
    3 s record the backlash's screening column can be too weak to count as a look-alike
    (STEWARTSIM_SWEEP_SEED=3874792595 names Coulomb friction; NOTES.md), so it runs on 6 s."""
    from stewartsim.diagnosis.simulator import FmuSimulator
    from stewartsim.studies.tank.synthetic import MULTI_AXIS, TANK_CHANNELS, tank_record

    require_fmus(*FMUS)
    rng = np.random.default_rng([MASTER, zlib.crc32(b"backlash-coulomb")])
    leg, width, seed = int(rng.integers(1, 7)), float(rng.uniform(1e-4, 3e-4)), int(rng.integers(0, 2 ** 31))
    lib = library_for_system(TANK)
    lib = lib.select([f"coulomb_{leg}", f"backlash_{leg}", f"delay_{leg}", f"offset_{leg}", f"offset_position_{leg}",
                      "screw_lead", "gain_error"])
    rec = tank_record({f"backlash_{leg}": width}, duration=6.0, seed=seed, excitation=MULTI_AXIS, library=lib)
    sim = FmuSimulator(TANK, rec.input_values(), [c.variable for c in TANK_CHANNELS["outputs"]], time=rec.time)
    d = diagnose(sim, rec.measured(), lib, time=rec.time, config=DiagnosisConfig(max_effects=1, sparse_above=0),
                 inputs={"yaw": rec.input_values()["ik.pose.yaw"]}, workers=2)
    where = f"STEWARTSIM_SWEEP_SEED={MASTER}: backlash {width:.4g} m on leg {leg}: named {d.effects}; {d.notes}"
    assert d.effects == [f"backlash_{leg}"], where
    assert abs(d.estimate(f"backlash_{leg}")[0] - width) <= 0.10 * width, where
    assert any(f"backlash_{leg}" in n and f"coulomb_{leg}" in n and "tells them apart" in n for n in d.notes), where
