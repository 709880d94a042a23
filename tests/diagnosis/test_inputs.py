"""Input paths (stewartsim.diagnosis.inputs): the FMUs' additive disturbance inputs, the simulator that
feeds a record column to them with a gain and a lag, and the diagnosis that names an extra excitation
column of an EMPS record (added to the drive) and of a tank record (added to one leg's force), with
its gain within 5 % and the residual after at the noise floor."""

import math

import numpy as np
import pytest

from stewartsim.diagnosis.inputs import (InputPath, InputPathSimulator, additive_inputs, input_paths,
                                         is_path_parameter, path_effects, shifted)
from stewartsim.diagnosis.synthetic import Excitation, random_multisine
from stewartsim.fmi.slave import Slave
from stewartsim.paths import SYSTEMS

H = 1e-3


def _run(name, parameters, inputs, n, outputs):
    """Run FMU `name` (FMI 2) n steps of H with `inputs` (name -> array of n) held over each step."""
    s = Slave.load(name, 2)
    try:
        s.set_parameters(parameters)
        refs_in = {k: s.refs([k])[0] for k in inputs}
        for k, v in inputs.items():
            s.set_float64([refs_in[k]], [v[0]])
        s.initialize()
        out_refs = s.refs(outputs)
        rows = [s.get_float64(out_refs)]
        for k in range(n):
            for name_, v in inputs.items():
                s.set_float64([refs_in[name_]], [v[k]])
            s.step(k * H, H)
            rows.append(s.get_float64(out_refs))
    finally:
        s.close()
    return np.array(rows)


SERVO_OUT = [f"actuator[{i}].{q}" for i in (1, 2) for q in ("position", "velocity", "acceleration", "force")]


@pytest.mark.parametrize("mode", [0, 1])
def test_a_zero_disturbance_force_leaves_the_servo_bit_identical(require_fmus, mode):
    require_fmus("ActuatorServo")
    n = 400
    cmd = 0.02 * np.sin(2 * np.pi * 1.3 * H * np.arange(n)) if mode == 0 else np.sin(H * np.arange(n))
    c = f"command[1].{'drive' if mode else 'position'}"
    par = {"servo.mode": mode, "coulomb[1].positive": 5.0, "coulomb[1].negative": 4.0, "offset[1].force": -2.0}
    plain = _run("ActuatorServo", par, {c: cmd}, n, SERVO_OUT)
    zero = _run("ActuatorServo", par, {c: cmd, "disturbance[1].force": np.zeros(n)}, n, SERVO_OUT)
    assert np.array_equal(plain.view(np.int64), zero.view(np.int64))


@pytest.mark.parametrize("mode", [0, 1])
def test_a_constant_disturbance_force_acts_as_a_negative_offset_force(require_fmus, mode):
    """Fd = 7 N on the drive side is F0 = -7 N on the friction side (both modes), and it stays on its leg."""
    require_fmus("ActuatorServo")
    n = 300
    cmd = np.full(n, 0.3 if mode else 0.01)
    c = f"command[1].{'drive' if mode else 'position'}"
    both = {c: cmd, "command[2]." + ("drive" if mode else "position"): cmd}
    base = {"servo.mode": mode}
    dist = _run("ActuatorServo", base, {**both, "disturbance[1].force": np.full(n, 7.0)}, n, SERVO_OUT)
    offs = _run("ActuatorServo", {**base, "offset[1].force": -7.0}, both, n, SERVO_OUT)
    nominal = _run("ActuatorServo", base, both, n, SERVO_OUT)
    np.testing.assert_allclose(dist, offs, rtol=1e-12, atol=1e-15)
    assert abs(dist[-1, 0] - nominal[-1, 0]) > 1e-6          # leg 1 moved by it
    assert np.array_equal(dist[:, 4:], nominal[:, 4:])       # leg 2 did not
    if mode == 0:  # the servo's stiffness M wn^2 (95 kg, 60 rad/s) turns 7 N into +7 / (M wn^2) m
        assert dist[-1, 0] - nominal[-1, 0] == pytest.approx(7.0 / (95.0 * 3600.0), rel=1e-3)


def test_the_controller_adds_its_drive_disturbance_to_the_drive(require_fmus):
    """Open loop (feedback held): the drive is the cascade law plus ud exactly; ud = 0 is bit-identical."""
    require_fmus("MotionController")
    n = 50
    par = {"controller.mode": 1, "limit.velocity": 100.0, "limit.acceleration": 1e6}
    sp = np.linspace(0.0, 1e-5, n)  # kp kv 1e-5 m = 0.39 V: below the 10 V saturation
    ud = 0.25 * np.cos(np.arange(n))
    outs = ["command[1].drive", "command[1].position", "feedback[1].velocity"]
    plain = _run("MotionController", par, {"setpoint[1]": sp}, n, outs)
    zero = _run("MotionController", par, {"setpoint[1]": sp, "disturbance[1].drive": np.zeros(n)}, n, outs)
    with_ud = _run("MotionController", par, {"setpoint[1]": sp, "disturbance[1].drive": ud}, n, outs)
    assert np.array_equal(plain.view(np.int64), zero.view(np.int64))
    np.testing.assert_allclose(with_ud[1:, 0] - plain[1:, 0], ud, rtol=1e-9, atol=1e-12)
    assert np.array_equal(with_ud[:, 1:], plain[:, 1:])


# ---- the simulator and the effects --------------------------------------------------------------

class _Toy:
    """y = 2 u + 3 d, driven by named inputs as the FMU simulator is."""
    outputs, n = ("m.y",), 200

    def __init__(self, inputs):
        self.inputs = dict(inputs)

    def supports(self, p):
        return p == "m.k"

    def nominal(self, p):
        return 1.0

    def simulate(self, overrides, stop=None):
        d = self.inputs.get("m.disturbance[1].u", 0.0)
        return {"m.y": (2 * self.inputs["m.u"] + 3 * np.asarray(d) * overrides.get("m.k", 1.0))[:stop]}


def test_the_path_simulator_adds_gain_times_the_lagged_column():
    t = H * np.arange(200)
    u, col = np.sin(t), np.cos(7 * t)
    base = _Toy({"m.u": u})
    path = InputPath("aux", "m.disturbance[1].u", "V", "V")
    sim = InputPathSimulator(base, _Toy({"m.u": u, path.target: np.zeros(200)}), [path], {"aux": col}, t)
    assert sim.supports(path.gain_parameter) and sim.supports("m.k") and not sim.supports("m.other")
    assert sim.nominal(path.lag_parameter) == 0.0
    out = sim.simulate({path.gain_parameter: 0.5, path.lag_parameter: 2.5e-3})
    np.testing.assert_allclose(out["m.y"], 2 * u + 3 * 0.5 * np.interp(t - 2.5e-3, t, col), rtol=0, atol=1e-12)
    assert np.array_equal(sim.simulate({path.gain_parameter: 0.0})["m.y"], 2 * u)   # gain 0: the base run
    assert is_path_parameter(path.gain_parameter) and not is_path_parameter("servo.offset[1].force")


def test_shifted_delays_by_a_fraction_of_a_sample():
    t = np.arange(6.0)
    np.testing.assert_allclose(shifted(t ** 2, t, 0.25), [0.0, 0.75, 3.25, 7.75, 14.25, 22.75])
    assert np.array_equal(shifted(t, t, 0.0), t)


def test_path_effects_carry_units_bounds_and_the_lag_requires_the_gain():
    p = InputPath("f ext", "servo.disturbance[3].force", "V", "N")
    col = 2.0 * np.ones(100)
    gain, lag = path_effects(p, col, 1e-3, 40)
    assert gain.unit == "N/V" and gain.step == pytest.approx(1.0 / 2.0)
    assert gain.parameters == ["servo.disturbance[3].force@f_ext:gain"]
    assert lag.requires == (gain.name,) and lag.tier == 2 and lag.bounds == (-0.04, 0.04)
    assert InputPath("c", "x.disturbance[1].drive", None, "V").gain_unit == "V per column unit"
    assert InputPath("c", "x.disturbance[1].drive", "m/s", "V").gain_unit == "V/(m/s)"


def test_the_emps_system_offers_the_drive_and_force_inputs_of_its_one_leg(require_fmus):
    from stewartsim.system.ssp import load_system

    require_fmus("ActuatorServo", "MotionController")
    used = ["controller.setpoint[1]", "servo.actuator[1].position", "controller.command[1].drive"]
    got = additive_inputs(load_system(SYSTEMS / "emps"), used)
    assert got == {"controller.disturbance[1].drive": "V", "servo.disturbance[1].force": "N"}


def test_no_unmapped_column_gives_no_input_path():
    assert input_paths(None, None, {}, {}, np.arange(10.0)) is None


# ---- the diagnosis finds the path ------------------------------------------------------------------

def _emps_case(tmp_path, n, gain, target, lag=0.0, seed=7):
    from stewartsim.data.measurements import load_measurements
    from stewartsim.paths import ROOT
    from stewartsim.studies.emps.model import EmpsParameters
    from stewartsim.studies.emps.synthetic import emps_record

    m = load_measurements(ROOT.parent / "shared" / "data" / "emps" / "DATA_EMPS.mat")
    qg, t = m["qg"][:n], m.time[:n] - m.time[0]
    aux = random_multisine(t, 0.3, (0.2, 20.0), seed=seed)
    # the nominal axis of systems/emps, the column added at the drive of the real record's reference
    rec = emps_record({}, backend="fmu", reference=qg, seed=seed, nominal=EmpsParameters.symmetric(M=95.1916, Fv=410.8293),
                      excitations=[Excitation("aux", "V", aux, target, gain, lag)])
    return rec.write(tmp_path, "emps_aux")


def _check_found(diag, column, target, gain):
    path = next(p for p in diag.input_paths if p["column"] == column and p["target"] == target)
    assert path["gain_effect"] in diag.effects, (diag.effects, diag.stop_reason)
    est = diag.estimate(path["gain_effect"])[0]
    assert est == pytest.approx(gain, rel=0.05)
    assert not diag.unexplained, [u.text for u in diag.unexplained]
    for s in diag.signals:   # at the noise floor on the test segment
        c = diag.n_select
        r = diag.measured[s][c:] - diag.final_outputs[s][c:]
        assert math.sqrt(np.mean(r ** 2)) <= 1.5 * diag.noise[s], s
    return est


def test_an_extra_emps_drive_column_is_named_with_its_gain(require_fmus, emps_data, tmp_path):
    """DATA_EMPS.mat's reference, 5 s, a multisine column `aux` [V] added at the drive with gain 0.6:
    named by its column, gain within 5 %, the residual after at the noise floor; the report says so."""
    from stewartsim.diagnosis.run import run_diagnosis

    require_fmus("ActuatorServo", "MotionController")
    csv, mp = _emps_case(tmp_path, 5000, 0.6, "controller.disturbance[1].drive")
    diag = run_diagnosis("emps", csv, mp, output=tmp_path / "report", progress=False, workers=2)
    _check_found(diag, "aux", "controller.disturbance[1].drive", 0.6)
    text = (tmp_path / "report" / "diagnosis.md").read_text()
    assert "## Input paths" in text and "column `aux` added at controller.disturbance[1].drive" in text
    assert "@aux" not in (tmp_path / "report" / "fitted.ssv").read_text()
    _check_validate_applies_the_path(tmp_path, diag)


def _check_validate_applies_the_path(tmp_path, diag):
    """fitted_inputs.json holds the path; validate applies it to a new record (another excitation and
    noise seed) from that record's column: the fitted model at the noise floor, the nominal far off."""
    import json

    from stewartsim.diagnosis.validate import validate_record
    from stewartsim.errors import InputError

    doc = json.loads((tmp_path / "report" / "fitted_inputs.json").read_text())
    (p,) = doc["paths"]
    assert (p["column"], p["target"]) == ("aux", "controller.disturbance[1].drive")
    assert p["gain"] == pytest.approx(diag.estimate("input_aux_to_controller_disturbance_1_drive")[0], rel=1e-12)
    new = tmp_path / "new"
    csv, mp = _emps_case(new, 5000, 0.6, "controller.disturbance[1].drive", seed=8)
    val = validate_record("emps", csv, tmp_path / "report" / "fitted.ssv", mp)
    for s in val.signals:
        assert s.rmse["fitted"] <= 1.5 * s.noise_floor, (s.signal, s.rmse, s.noise_floor)
    drive = next(s for s in val.signals if s.signal.endswith("drive"))
    assert drive.rmse["nominal"] > 10 * drive.rmse["fitted"], drive.rmse
    bad = tmp_path / "bad_inputs.json"
    bad.write_text(json.dumps({**doc, "paths": [{**p, "column": "nope"}]}))
    with pytest.raises(InputError, match="nope"):
        validate_record("emps", csv, tmp_path / "report" / "fitted.ssv", mp, inputs=bad)


@pytest.mark.slow
def test_the_whole_emps_reference_with_a_lagged_drive_column(require_fmus, emps_data, tmp_path):
    """The whole DATA_EMPS.mat reference (24.8 s), `aux` added at the drive with gain 0.8 and 3 ms of lag."""
    from stewartsim.diagnosis.run import run_diagnosis

    require_fmus("ActuatorServo", "MotionController")
    csv, mp = _emps_case(tmp_path, 24841, 0.8, "controller.disturbance[1].drive", lag=3e-3, seed=11)
    diag = run_diagnosis("emps", csv, mp, output=tmp_path / "report", progress=False, workers=2)
    _check_found(diag, "aux", "controller.disturbance[1].drive", 0.8)


def test_an_extra_tank_force_column_on_one_leg_is_named_with_its_gain(require_fmus, tmp_path):
    """A 3 s tank record (the paper's yaw sine) with a column `load3` [V] added to leg 3's force at 40 N/V:
    named by its column and leg against the whole tank library, gain within 5 %, the residual after at the
    noise floor; the mode-0 controller's drive inputs are left out as moving nothing."""
    from stewartsim.diagnosis.run import run_diagnosis
    from stewartsim.studies.tank.synthetic import tank_record

    require_fmus("ActuatorServo", "MotionController", "InverseKinematics", "ForwardKinematics")
    t = 1e-3 * np.arange(3000)
    col = random_multisine(t, 2.0, (0.3, 8.0), seed=5)
    rec = tank_record({}, duration=3.0, seed=4,
                      excitations=[Excitation("load3", "V", col, "servo.disturbance[3].force", 40.0)])
    csv, mp = rec.write(tmp_path, "tank_load3")
    diag = run_diagnosis("tank_measured", csv, mp, output=tmp_path / "report", progress=False, workers=2)
    _check_found(diag, "load3", "servo.disturbance[3].force", 40.0)
    assert {p["gain_unit"] for p in diag.input_paths} == {"N/V"}
    assert {p["target"] for p in diag.input_paths} == {f"servo.disturbance[{i}].force" for i in range(1, 7)}
