"""Tests of stewartsim.tuning.runs' reuse of FMU instances: kept executions give a fresh run's bits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stewartsim.fmi.slave import SlaveError
from stewartsim.paths import SYSTEMS
from stewartsim.tuning import runs
from stewartsim.tuning.runs import heave_map, reuse_executions, simulate_sine, simulate_step, simulate_trajectory
from stewartsim.tuning.system import loop_from_system

FIELDS = ("time", "setpoint", "position", "velocity", "command", "limited")


def _same(a: runs.Run, b: runs.Run) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and np.array_equal(x, y), f
    assert np.array_equal(a.setpoint_before, b.setpoint_before) and a.command_before == b.command_before
    assert a.metadata == b.metadata


def _emps_batch(setup):
    """Steps, a sine and a failed run between them, with two gain sets and both limits."""
    other = dataclasses.replace(setup.design, kp=1.5 * setup.design.kp)
    out = [simulate_step(setup, setup.design, 1e-3, "on", 0.3),
           simulate_sine(setup, other, 2e-3, 5.0, 0.2, "off", 0.4),
           simulate_step(setup, other, 5e-3, "off", 0.2, "large step")]
    with pytest.raises(SlaveError, match="axis.mass"):
        runs._execute(setup, {"servo.axis.mass": -1.0}, 0.1, [setup.position])
    out += [simulate_step(setup, setup.design, 1e-3, "on", 0.3),
            simulate_sine(setup, setup.design, 2e-3, 5.0, 0.2, "on", 0.5)]
    return out


def test_kept_executions_give_the_bits_of_fresh_ones_also_after_a_failed_run(require_fmus):
    require_fmus("MotionController", "ActuatorServo")
    setup = loop_from_system(SYSTEMS / "emps")
    fresh = _emps_batch(setup)
    built = []
    real = runs.Execution

    def counting(*args, **kwargs):
        built.append(1)
        return real(*args, **kwargs)

    runs.Execution = counting
    try:
        with reuse_executions():
            kept = _emps_batch(setup)
            assert len(runs._KEPT) == 1          # the failed run's execution was closed and dropped
        assert runs._KEPT is None
    finally:
        runs.Execution = real
    # one execution for the leg's runs (a step's hold scenario, a sine's linear one), one for the
    # failed run, none for the runs after it
    assert len(built) == 2
    for a, b in zip(kept, fresh):
        _same(a, b)
    _same(kept[3], fresh[0])                      # the first run again, after the failure: nothing carried over
    assert np.max(np.abs(fresh[2].position)) > 2 * np.max(np.abs(fresh[0].position))   # the runs differ
    assert kept[0].metadata["components"]["controller"]["parameters"]["gain.kp"] == setup.design.kp
    assert kept[1].metadata["components"]["controller"]["parameters"]["gain.kp"] == 1.5 * setup.design.kp


def test_the_trajectory_drive_reuses_its_executions_with_the_same_bits(require_fmus):
    require_fmus("Trajectory", "InverseKinematics", "CouplingCompensator", "ForwardKinematics",
                 "MotionController", "ActuatorServo")
    setup = loop_from_system(SYSTEMS / "tank_simulator")

    def batch():
        heave = heave_map(setup, 4e-3)
        return [simulate_step(setup, setup.design, 2e-3, "on", 0.1, heave=heave),
                simulate_trajectory(setup, setup.design, "off", 0.1),
                simulate_step(setup, setup.design, 4e-3, "off", 0.15, heave=heave),
                simulate_trajectory(setup, setup.design, "on", 0.2)]

    fresh = batch()
    with reuse_executions():
        kept = batch()
        assert len(runs._KEPT) == 3              # the heave map's, the leg's and the trajectory's
    for a, b in zip(kept, fresh):
        _same(a, b)
    assert not np.array_equal(fresh[0].setpoint, fresh[2].setpoint[:len(fresh[0].setpoint)])
