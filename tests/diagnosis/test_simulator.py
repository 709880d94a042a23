"""Tests of stewartsim.diagnosis.simulator: the co-simulation master as a simulator on the record's grid."""

import pickle

import numpy as np
import pytest

from stewartsim.diagnosis.simulator import FmuSimulator, SimulationFailed, Simulator
from stewartsim.paths import SYSTEMS

SYSTEM = SYSTEMS / "emps"
POS, DRIVE = "servo.actuator[1].position", "controller.command[1].drive"


def _simulator(**kwargs) -> FmuSimulator:
    t = 1e-3 * np.arange(400)
    return FmuSimulator(SYSTEM, {"controller.setpoint[1]": 0.01 * (1 - np.cos(2 * np.pi * t))}, [POS, DRIVE],
                        time=t, parameters={"servo.axis[1].start_position": 0.0}, **kwargs)


@pytest.fixture
def sim(require_fmus):
    require_fmus("MotionController", "ActuatorServo")
    return _simulator()


#: (overrides, stop) of a batch of runs; None: the run fails (the FMU refuses the mass at initialisation)
BATCH = [({}, None),
         ({"servo.coulomb[1].positive": 20.0, "servo.coulomb[1].negative": 20.0}, None),
         ({"servo.axis.mass": 80.0}, 150),
         ({"servo.axis.mass": -1.0}, None),
         ({"servo.coulomb[1].positive": 5.0}, 250),
         ({}, None),
         ({"servo.axis.mass": 80.0}, None)]


def test_it_is_a_simulator_with_the_systems_parameters(sim):
    assert isinstance(sim, Simulator) and sim.n == 400 and sim.default_workers == 2
    assert sim.supports("servo.coulomb[1].positive") and not sim.supports("servo.actuator[1].position")
    assert sim.nominal("servo.axis.mass") == pytest.approx(95.1916)       # bound in the .ssd
    assert sim.nominal("servo.coulomb[1].positive") == 0.0                 # the FMU's start value
    with pytest.raises(KeyError, match="has no parameter 'servo.cogging'"):
        sim.nominal("servo.cogging")
    assert sim.metadata["system"]["name"] == "emps"


def test_runs_are_fresh_and_on_the_records_grid(sim):
    a = sim.simulate({})
    b = sim.simulate({"servo.coulomb[1].positive": 20.0, "servo.coulomb[1].negative": 20.0})
    c = sim.simulate({}, stop=100)
    assert a[POS].shape == (400,) and c[POS].shape == (100,)
    assert np.array_equal(a[POS][:100], c[POS])                            # nothing carried over between runs
    assert np.max(np.abs(a[DRIVE] - b[DRIVE])) > 0.1                       # 20 N / 35 N/V while moving


def test_a_run_the_fmu_refuses_is_a_failed_run(sim):
    with pytest.raises(SimulationFailed):
        sim.simulate({"servo.axis.mass": -1.0})


def test_a_record_on_another_grid_is_bad_input(require_fmus):
    require_fmus("MotionController", "ActuatorServo")
    t = 2e-3 * np.arange(100)
    with pytest.raises(ValueError, match="sampled every 0.002 s but system 'emps' steps every 0.001 s"):
        FmuSimulator(SYSTEM, {"controller.setpoint[1]": np.zeros(100)}, [POS], time=t)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])   # inputs sampled one step late / not
def test_reused_instances_give_the_bits_of_fresh_ones_also_after_a_failed_run(require_fmus, algorithm):
    require_fmus("MotionController", "ActuatorServo")
    with _simulator(algorithm=algorithm) as reused:
        fresh = _simulator(algorithm=algorithm, reuse=False)
        outs = []
        for overrides, stop in BATCH:
            if overrides.get("servo.axis.mass", 1.0) < 0:
                for s in (reused, fresh):
                    with pytest.raises(SimulationFailed, match="axis.mass"):
                        s.simulate(overrides, stop)
                assert reused._kept.value is None               # closed; the next run builds anew
                continue
            a, b = reused.simulate(overrides, stop), fresh.simulate(overrides, stop)
            for o in (POS, DRIVE):
                assert a[o].shape == (stop or 400,) and np.array_equal(a[o], b[o]), (overrides, stop, o)
            outs.append(a)
        # one set of instances before the failure, one after it; a fresh set for every run
        assert (reused.instantiations, reused.runs) == (2, len(BATCH))
        assert fresh.instantiations == len(BATCH)
    assert reused._kept.value is None
    # the runs differ, so the comparison can fail: the overrides reach the reused FMUs
    assert np.max(np.abs(outs[0][DRIVE] - outs[1][DRIVE])) > 0.1
    assert not np.array_equal(outs[0][POS], outs[5][POS])          # the mass 80 kg
    assert np.array_equal(outs[0][POS], outs[4][POS])              # nominal again: nothing carried over


def test_a_refused_override_keeps_the_instances_and_a_copy_builds_its_own(sim):
    a = sim.simulate({"servo.coulomb[1].positive": 20.0})
    with pytest.raises(SimulationFailed, match="velocity_filter.b0"):
        sim.simulate({"controller.velocity_filter.b0": 2.0})    # above its maximum: refused before the reset
    assert sim._kept.value is not None and sim.instantiations == 1
    copy = pickle.loads(pickle.dumps(sim))                        # what a worker process receives
    assert copy._kept.value is None and copy.instantiations == 0
    b, c = sim.simulate({"servo.coulomb[1].positive": 20.0}), copy.simulate({"servo.coulomb[1].positive": 20.0})
    assert np.array_equal(a[DRIVE], b[DRIVE]) and np.array_equal(a[DRIVE], c[DRIVE])
    assert (sim.instantiations, copy.instantiations) == (1, 1)
    sim.close()
    sim.simulate({})
    assert sim.instantiations == 2


def test_inputs_changed_between_runs_reach_the_kept_instances(sim):
    """A caller may change ``inputs`` between runs (input paths do): each run drives its own."""
    a = sim.simulate({})
    fresh = _simulator(reuse=False)
    for s in (sim, fresh):
        s.inputs["controller.setpoint[1]"] = 2.0 * s.inputs["controller.setpoint[1]"]
    b, c = sim.simulate({}, stop=300), fresh.simulate({}, stop=300)
    assert np.array_equal(b[POS], c[POS]) and np.array_equal(b[DRIVE], c[DRIVE])
    assert np.max(np.abs(b[POS] - a[POS][:300])) > 1e-3                # twice the setpoint's travel
    assert sim.instantiations == 1
