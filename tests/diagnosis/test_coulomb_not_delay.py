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

