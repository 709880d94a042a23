"""The execution (stewartsim.master.execution): exact answers on trivial FMU chains for
Gauss-Seidel and Jacobi, multi-rate decimation, integer time, parameter overrides, the
call order, and an FMU error mid-run that names the component and keeps the record.
(The schedules alone: test_algorithm.py; scenarios: test_scenario.py; bad systems:
tests/system/test_validation.py; the compiled plan: test_plan.py.)

Exact answers used: Trajectory -> InverseKinematics -> ForwardKinematics with the screw
lead 0 returns the commanded pose (IK then FK is the identity up to FK's Newton
tolerance, 1e-12 m on leg lengths). Gauss-Seidel gives FK the legs at t + h, so FK's
pose equals the trajectory's at the same time; Jacobi delays one step per stage, so FK
lags the trajectory by exactly two steps.
"""

import numpy as np
import pytest

from stewartsim.fmi.slave import SlaveError
from stewartsim.master.execution import Execution, ticks_from_seconds
from stewartsim.master.observer import Recorder
from stewartsim.master.scenario import Scenario
from stewartsim.paths import SYSTEMS
from stewartsim.system.ssp import System, load_system
from stewartsim.system.validation import SystemValidationError

KL = SYSTEMS / "kinematics_loop"
DOF = ["x", "y", "z", "roll", "pitch", "yaw"]
POSE = [f"pose.{d}" for d in DOF] + [f"pose_rate.{d}" for d in DOF]
ACTUATORS = [f"fk.actuator[{i}].position" for i in range(1, 7)] + \
            [f"fk.actuator[{i}].velocity" for i in range(1, 7)]


def run(system, stop, names, **kw):
    with Execution(system, **kw) as ex:
        rec = ex.add_observer(Recorder(names))
        ex.run(stop)
    return ex, rec


def traj_and_fk(rec):
    v = rec.values
    return v[:, :len(POSE)], v[:, len(POSE):]


def fk_alone():
    """ForwardKinematics as the only component (its inputs free for a scenario)."""
    return System.from_fmus("fk_alone", {"fk": "ForwardKinematics"}, step_size=1e-3)


# ---- algorithm on the kinematics chain --------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_gauss_seidel_returns_the_trajectory_pose_at_t_plus_h(version):
    names = [f"trajectory.{p}" for p in POSE] + [f"fk.{p}" for p in POSE]
    ex, rec = run(load_system(KL, fmi_version=version), 2.0, names)
    traj, fk = traj_and_fk(rec)
    assert ex.order == ["trajectory", "ik", "fk"] and ex.feedback == []
    assert len(rec) == 2001 and np.ptp(traj[:, 5]) > 0.5      # yaw moved by > 0.5 rad
    np.testing.assert_allclose(fk[:, :6], traj[:, :6], rtol=0, atol=1e-9)
    # FK's pose rates solve J(pose) dpose/dt = dq/dt with its own Jacobian; they agree with
    # the commanded rates to ~1e-7 relative (measured 3.7e-8 m/s at 0.27 m/s), not 1e-9
    np.testing.assert_allclose(fk[:, 6:], traj[:, 6:], rtol=0, atol=1e-6)


def test_jacobi_lags_exactly_one_step_per_stage():
    names = [f"trajectory.{p}" for p in POSE] + [f"fk.{p}" for p in POSE]
    _, rec = run(KL, 2.0, names, algorithm="jacobi")
    traj, fk = traj_and_fk(rec)
    np.testing.assert_allclose(fk[2:, :6], traj[:-2, :6], rtol=0, atol=1e-9)  # 2 stages: 2 steps
    np.testing.assert_allclose(fk[2:, 6:], traj[:-2, 6:], rtol=0, atol=1e-6)
    assert np.abs(fk[2:, :6] - traj[2:, :6]).max() > 1e-4              # and it does lag


# ---- multi-rate -------------------------------------------------------------------------
def multirate(ik_hint):
    s = load_system(KL)
    s.components["ik"].step_size_hint = ik_hint
    return s


def test_multirate_gauss_seidel_uses_the_newest_sample_not_after_the_step_end():
    # IK steps every 5 ms: at tick 5m it gets the trajectory at 5m + 1 (already stepped),
    # its sample at 5(m+1) reaches FK for FK's step ending at 5(m+1).
    names = [f"trajectory.{p}" for p in POSE] + [f"fk.{p}" for p in POSE]
    ex, rec = run(multirate(0.005), 0.5, names)
    assert ex.decimations == {"trajectory": 1, "ik": 5, "fk": 1}
    traj, fk = traj_and_fk(rec)
    r = np.arange(len(rec))
    src = np.where(r >= 5, 5 * (r // 5) - 4, 0)
    np.testing.assert_allclose(fk[:, :6], traj[src, :6], rtol=0, atol=1e-9)
    assert np.abs(fk[:, :6] - traj[:, :6]).max() > 1e-4


def test_multirate_jacobi_uses_the_newest_sample_not_after_the_step_start():
    names = [f"trajectory.{p}" for p in POSE] + [f"fk.{p}" for p in POSE]
    _, rec = run(multirate(0.005), 0.5, names, algorithm="jacobi")
    traj, fk = traj_and_fk(rec)
    n = np.arange(len(rec)) - 1                     # row r holds FK after its step at n = r - 1
    src = np.where(n >= 5, 5 * (n // 5) - 5, 0)
    np.testing.assert_allclose(fk[1:, :6], traj[src[1:], :6], rtol=0, atol=1e-9)


def test_a_slow_component_is_recorded_at_its_own_samples_and_held_between():
    _, rec = run(multirate(0.005), 0.1, ["ik.leg[1].position", "ik.pose.yaw"])
    leg = rec["ik.leg[1].position"]
    blocks = leg[:100].reshape(20, 5)
    assert np.all(blocks == blocks[:, :1])                  # constant within each 5 ms
    assert np.all(np.diff(blocks[4:, 0]) != 0)              # and new at each IK sample


# ---- time -----------------------------------------------------------------------------------
def test_times_are_whole_nanoseconds():
    assert ticks_from_seconds(0.001) == 1_000_000
    assert ticks_from_seconds(1e-4 * 3) == 300_000
    with pytest.raises(ValueError, match="not a whole number of nanoseconds"):
        ticks_from_seconds(1.5e-10, "step size")
    with pytest.raises(ValueError, match="not a whole number of steps"):
        Execution(KL).setup(stop_time=0.0015)


# ---- parameters -----------------------------------------------------------------------------
def test_parameter_overrides_reach_the_fmu():
    _, rec = run(KL, 3.2, ["trajectory.pose.yaw"],
                 parameters={"trajectory.yaw.amplitude": 0.1, "trajectory": {"ramp.duration": 0}})
    assert rec["trajectory.pose.yaw"].max() == pytest.approx(0.1, abs=1e-6)


# ---- FMU error mid-run ----------------------------------------------------------------------
def failing_execution():
    ex = Execution(fk_alone())
    names = ACTUATORS[:6]
    ex.set_scenario(Scenario.from_arrays([0, 0.05, 0.1], [[0.0] * 6, [-2.0] * 6, [-2.0] * 6],
                                         names, "hold"))
    rec = ex.add_observer(Recorder(["fk.pose.z", "fk.actuator[1].position"]))
    return ex, rec


def test_an_fmu_error_names_the_component_the_time_and_the_message_and_keeps_the_record():
    ex, rec = failing_execution()
    with pytest.raises(SlaveError) as err:
        ex.run(0.1)
    e = err.value
    # the step from 0.049 s gets the -2 m of 0.05 s (Gauss-Seidel: end of the step)
    assert e.instance == "fk" and e.time == pytest.approx(0.049) and e.status == "Discard"
    assert "fk: doStep returned Discard at t = 0.049 s" in str(e)
    assert "forward kinematics did not converge" in str(e)
    assert ex.state == "failed" and len(rec) == 50 and rec.time[-1] == pytest.approx(0.049)
    assert np.all(rec["fk.actuator[1].position"] == 0.0)
    with pytest.raises(RuntimeError, match="do_step\\(\\) in state failed"):
        ex.do_step()
    ex.close()


def test_recording_an_unknown_variable_names_close_ones():
    ex = Execution(KL)
    ex.add_observer(Recorder(["fk.pose.yow"]))
    with pytest.raises(SystemValidationError, match="recorded variable 'fk.pose.yow': 'fk' "
                                                    r"\(ForwardKinematics.fmu\) has no variable "
                                                    "'pose.yow'; did you mean 'pose.yaw'"):
        ex.setup(stop_time=0.01)
    assert ex.slaves and all(s._closed for s in ex.slaves.values())


# ---- call order -----------------------------------------------------------------------------
def test_the_call_order_is_enforced():
    ex = Execution(KL)
    ex.setup(stop_time=0.01)
    with pytest.raises(RuntimeError, match="add observers before setup"):
        ex.add_observer(Recorder(["fk.pose.x"]))
    with pytest.raises(RuntimeError, match="setup\\(\\) in state setup"):
        ex.setup()
    assert ex.do_step() == pytest.approx(0.001) and ex.state == "initialized"   # initializes
    with pytest.raises(ValueError, match="before the time reached"):
        ex.run(0.0)
    ex.close()
    assert ex.state == "closed" and all(s._closed for s in ex.slaves.values())


def test_metadata_names_the_system_its_parameters_and_checksums():
    with Execution(KL, parameters={"trajectory.yaw.amplitude": 0.1}) as ex:
        ex.run(0.01)
        meta = ex.metadata()
    assert meta["system"]["name"] == "kinematics_loop" and len(meta["system"]["sha256"]) == 64
    traj = meta["components"]["trajectory"]
    assert traj["parameters"]["yaw.amplitude"] == 0.1 and len(traj["sha256"]) == 64
    assert traj["parameters_effective"]["x.offset"] == 0.0          # the FMU's start value
    assert meta["order"] == ["trajectory", "ik", "fk"] and meta["time_reached"] == 0.01
    with Execution(fk_alone()) as ex:                        # no file behind the system
        assert ex.metadata()["system"]["sha256"] is None



def test_a_step_longer_than_the_run_or_a_stop_before_the_start_is_said_so():
    # issue 11: both were reported as "not a whole number of steps"
    one = System.from_fmus("one", {"traj": "Trajectory"}, step_size=0.1)
    with Execution(one) as ex:
        with pytest.raises(ValueError, match=r"communication step 0\.1 s is longer than the "
                                             r"run from 0 s to 0\.05 s"):
            ex.setup(stop_time=0.05)
    with Execution(one) as ex:
        ex.setup(stop_time=1.0)
        with pytest.raises(ValueError, match=r"longer than the run from 0 s to 0\.05 s"):
            ex.run(0.05)
        with pytest.raises(ValueError, match=r"stop time -0\.05 s is before the start time"):
            ex.run(-0.05)
        assert ex.state == "setup" and ex.tick == 0
