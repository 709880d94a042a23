"""ActuatorServo FMU: the position servo against python-control, the force-driven axis against
the analytic mass-damper, the convergence of the internal step, the signature of every effect
switched on alone, the saturations, and the errors for bad parameters.

Most effect tests put the effect on actuator 2 only and give actuator 1 the same command: actuator
1 is the nominal reference of the same run (and shows that an effect does not leak into the
neighbouring actuator)."""

import math

import control
import numpy as np
import pytest

from stewartsim.fmi.slave import Slave, SlaveError

ACT = range(1, 7)
H = 1e-3  # communication step of the tests
WIDE = {"servo.stroke_min": -5.0, "servo.stroke_max": 5.0}  # keeps the end stops out of the way
EMPS = {"axis.mass": 95.1089, "axis.viscous": 203.5034, "drive.gain": 35.15}


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def version(request):
    return request.param


def simulate(version, parameters, commands, h=H, extra=(), time=None):
    """Run the FMU with ``commands`` (n x 6, or a function of t giving 6 values) held over each
    communication step, in the input of the mode (position or drive).

    Returns a dict of (n + 1) x 6 arrays: t, position, velocity, acceleration, force and every
    name in ``extra`` (a pattern with {i})."""
    s = Slave.load("ActuatorServo", version)
    try:
        s.set_parameters(parameters)
        s.initialize()
        mode = int(parameters.get("servo.mode", 0))
        cin = s.refs([f"command[{i}].{'drive' if mode else 'position'}" for i in ACT])
        names = ["position", "velocity", "acceleration", "force"]
        patterns = [f"actuator[{{i}}].{n}" for n in names] + list(extra)
        out = s.refs([p.format(i=i) for p in patterns for i in ACT])
        if callable(commands):
            n = int(round(time / h))
            commands = np.array([commands(k * h) for k in range(n)], dtype=float)
        commands = np.asarray(commands, dtype=float)
        if commands.ndim == 1:
            commands = np.repeat(commands[:, None], 6, axis=1)
        n = len(commands)
        rows = np.empty((n + 1, len(out)))
        rows[0] = s.get_float64(out)
        for k in range(n):
            s.set_float64(cin, commands[k])
            s.step(k * h, h)
            rows[k + 1] = s.get_float64(out)
    finally:
        s.close()
    result = {"t": np.arange(n + 1) * h}
    for j, p in enumerate(names + list(extra)):
        result[p] = rows[:, 6 * j:6 * j + 6]
    return result


def servo_tf(wn, zeta):
    return control.tf([wn * wn], [1, 2 * zeta * wn, wn * wn])


def servo_step(t, wn, zeta):
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1, for t >= 0."""
    t = np.maximum(t, 0)
    wd = wn * math.sqrt(1 - zeta * zeta)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


# ---- the nominal position servo -----------------------------------------------------------

@pytest.mark.parametrize("wn, zeta", [(60.0, 0.7), (25.0, 1.5), (100.0, 0.15)])
def test_servo_step_matches_python_control(version, wn, zeta):
    """Step of 0.1 m: position, velocity, acceleration and force against step_response of the
    transfer function (and its derivatives), over 3 s."""
    A = 0.1
    params = {"servo.wn": wn, "servo.zeta": zeta, "servo.velocity_limit": 0.0, **WIDE}
    r = simulate(version, params, np.full(3000, A))
    t = r["t"]
    G = servo_tf(wn, zeta)
    q = A * control.step_response(G, t).outputs
    dq = A * control.step_response(control.tf([1, 0], [1]) * G, t).outputs
    for i in range(6):
        assert np.max(np.abs(r["position"][:, i] - q)) < 1e-6 * A
        assert np.max(np.abs(r["velocity"][:, i] - dq)) < 1e-6 * np.max(np.abs(dq))
    # after t = 0 the command is the step: ddq = wn^2 (A - q) - 2 zeta wn dq, F = M ddq + Fv dq
    ddq = wn * wn * (A - q[1:]) - 2 * zeta * wn * dq[1:]
    assert np.max(np.abs(r["acceleration"][1:, 0] - ddq)) < 1e-6 * wn * wn * A
    F = 95.0 * ddq + 200.0 * dq[1:]
    assert np.max(np.abs(r["force"][1:, 0] - F)) < 1e-6 * np.max(np.abs(F))
    assert r["position"][0, 0] == 0 and r["velocity"][0, 0] == 0


def test_servo_sine_matches_python_control(version):
    """A 2 Hz + 0.7 Hz sine held over each 1 ms step: the FMU against forced_response of the
    exact zero-order-hold discretisation of the same transfer function, over 10 s."""
    wn, zeta, A = 60.0, 0.7, 0.1

    def u(t):
        return A * (0.7 * np.sin(2 * np.pi * 2 * t) + 0.3 * np.sin(2 * np.pi * 0.7 * t + 1))

    params = {"servo.wn": wn, "servo.zeta": zeta, "servo.velocity_limit": 0.0, **WIDE}
    t = np.arange(10001) * H
    r = simulate(version, params, u(t[:-1]))
    # the FMU starts at rest at its command at initialisation (the start value 0) and gets u(0)
    # from the first step on: the response of the discretised system from rest
    Gd = control.c2d(servo_tf(wn, zeta), H, "zoh")
    y = control.forced_response(Gd, t, u(t)).outputs
    assert np.max(np.abs(r["position"][:, 0] - y)) < 1e-6 * A
    # and the response is not trivially small: it tracks with the expected phase lag
    assert np.max(np.abs(r["position"][:, 0])) > 0.8 * A


def test_servo_starts_at_rest_at_its_command(version):
    s = Slave.load("ActuatorServo", version)
    s.enter_initialization()
    s.set({f"command[{i}].position": 0.01 * i for i in ACT})
    s.exit_initialization()
    pos = [f"actuator[{i}].position" for i in ACT]
    assert s.get(pos) == [0.01 * i for i in ACT]
    for k in range(100):
        s.step(k * H, H)
    assert s.get(pos) == [0.01 * i for i in ACT]
    assert s.get([f"actuator[{i}].velocity" for i in ACT]) == [0.0] * 6
    s.close()


def test_velocity_and_stroke_saturation(version):
    """velocity_limit 0.2 m/s on a 0.25 m step: |v| never exceeds it and reaches it; a 0.5 m
    command on actuator 2 ends at stroke_max = 0.3 m; an underdamped servo (zeta 0.2)
    commanded to 0.29 m overshoots into the end stop and never passes it."""
    params = {"servo.velocity_limit": 0.2}
    cmd = np.zeros((2000, 6))
    cmd[:, 0] = 0.25
    cmd[:, 1] = 0.5
    r = simulate(version, params, cmd)
    v = r["velocity"][:, 0]
    assert np.max(np.abs(v)) <= 0.2 + 1e-12
    assert np.max(v) > 0.2 - 1e-6
    # saturated: kv (vmax - v) is the acceleration, so v approaches vmax as 1 - exp(-kv t)
    kv = 2 * 0.7 * 60
    assert v[30] == pytest.approx(0.2 * (1 - np.exp(-kv * 0.030)), rel=1e-6)
    assert r["position"][-1, 0] == pytest.approx(0.25, abs=1e-9)
    assert np.max(r["position"][:, 1]) <= 0.3
    assert r["position"][-1, 1] == pytest.approx(0.3, abs=1e-9)
    r = simulate(version, {"servo.zeta": 0.2, "servo.velocity_limit": 0.0}, np.full(1000, 0.29))
    q = r["position"][:, 0]
    # free, the overshoot would reach 0.29 (1 + exp(-0.2 pi / 0.98)) = 0.44 m; the stop ends it
    # and the servo pulls the axis back within the same step
    assert 0.3 - 1e-4 < np.max(q) <= 0.3
    hit = np.argmax(q)
    assert np.all(r["velocity"][hit:hit + 20, 0] <= 0)  # the stop took all the velocity
    assert r["position"][-1, 0] == pytest.approx(0.29, abs=1e-6)


# ---- the nominal force-driven axis ----------------------------------------------------------

def test_force_mode_constant_drive_matches_the_mass_damper(version):
    """u = 1 V for 3 s: v = g u / Fv (1 - exp(-t Fv/M)), q its integral, ddq = g u / M exp(-t Fv/M),
    F = g u."""
    M, Fv, g, u = EMPS["axis.mass"], EMPS["axis.viscous"], EMPS["drive.gain"], 1.0
    r = simulate(version, {"servo.mode": 1, **EMPS, **WIDE}, np.full(3000, u))
    t = r["t"]
    a = Fv / M
    v = g * u / Fv * (1 - np.exp(-a * t))
    q = g * u / Fv * (t - (1 - np.exp(-a * t)) / a)
    assert np.max(np.abs(r["position"][:, 0] - q)) < 1e-6 * np.max(q)
    assert np.max(np.abs(r["velocity"][:, 0] - v)) < 1e-6 * np.max(v)
    assert np.max(np.abs(r["acceleration"][1:, 0] - g * u / M * np.exp(-a * t[1:]))) \
        < 1e-6 * g * u / M
    assert np.all(r["force"][1:] == g * u)


def test_force_mode_sine_drive_matches_the_mass_damper(version):
    """u = U sin(w t), w = 2 pi 1.5 rad/s, from rest, 2.5 s: the closed-form solution
    v = b U / (a^2 + w^2) (a sin wt - w cos wt + w exp(-a t)) with a = Fv / M, b = g / M and q its
    integral. The FMU gets the mean of the drive over each 0.2 ms step, which is second-order
    accurate in the step (6e-8 of the amplitude here; the midpoint value would carry a
    bias of (w h)^2 / 24)."""
    M, Fv, g = EMPS["axis.mass"], EMPS["axis.viscous"], EMPS["drive.gain"]
    U, w, h = 2.0, 2 * np.pi * 1.5, 2e-4
    edges = np.arange(12501) * h
    mean = U * (np.cos(w * edges[:-1]) - np.cos(w * edges[1:])) / (w * h)
    r = simulate(version, {"servo.mode": 1, **EMPS, **WIDE}, mean, h=h)
    t = r["t"]
    a, b = Fv / M, g / M
    k = b * U / (a * a + w * w)
    v = k * (a * np.sin(w * t) - w * np.cos(w * t) + w * np.exp(-a * t))
    q = k * (a / w * (1 - np.cos(w * t)) - np.sin(w * t) + w / a * (1 - np.exp(-a * t)))
    assert np.max(np.abs(r["position"][:, 0] - q)) < 1e-6 * np.max(np.abs(q))
    assert np.max(np.abs(r["velocity"][:, 0] - v)) < 1e-6 * np.max(np.abs(v))
    assert np.max(np.abs(q)) > 0.04  # a response of a few cm, not a trivially small one


def test_force_mode_end_stop(version):
    """Driven into stroke_max the axis stops there: velocity and acceleration 0, force g u."""
    r = simulate(version, {"servo.mode": 1, "servo.stroke_max": 0.05}, np.full(2000, 3.0))
    assert np.max(r["position"]) == 0.05
    assert r["position"][-1, 0] == 0.05
    assert r["velocity"][-1, 0] == 0 and r["acceleration"][-1, 0] == 0
    assert r["force"][-1, 0] == pytest.approx(35.15 * 3.0, rel=1e-15)


# ---- the internal step -----------------------------------------------------------------------

def rich_command(t):
    """Steps, ramps and sines in one signal (any 6 actuators get shifted copies)."""
    base = 0.12 * np.sin(2 * np.pi * 0.4 * t) + 0.05 * np.sin(2 * np.pi * 3.1 * t) \
        + 0.1 * (np.floor(t / 1.3) % 2) - 0.05
    return [base * (1 - 0.1 * i) for i in range(6)]


@pytest.mark.parametrize("case", ["servo nominal", "servo saturated, all effects",
                                  "force, all effects"])
def test_halving_the_solver_step_changes_a_10_s_run_by_less_than_1e_6(version, case):
    params = {"servo.velocity_limit": 0.0, **WIDE}
    command = rich_command
    effects = {"gain[{i}].error": 0.02, "delay[{i}].time": 0.00737, "offset[{i}].force": 3.0,
               "coulomb[{i}].positive": 20.0, "coulomb[{i}].negative": 15.0,
               "viscous[{i}].delta_positive": 40.0, "viscous[{i}].delta_negative": -30.0,
               "backlash[{i}].width": 0.002}
    if case == "servo saturated, all effects":
        params = {"servo.velocity_limit": 0.3, "servo.stroke_max": 0.15,
                  "deadzone[{i}].position": 0.004, "offset[{i}].position": 0.01, **effects}
    elif case == "force, all effects":
        params = {"servo.mode": 1, **EMPS, **WIDE, "deadzone[{i}].drive": 0.2, **effects}

        def command(t):
            return [2.0 * np.sin(2 * np.pi * 0.5 * t) + 1.5 * np.sin(2 * np.pi * 2.3 * t)] * 6
    params = {k.format(i=i): v for k, v in params.items() for i in ACT}
    runs = [simulate(version, {**params, "solver.step": step}, command, time=10.0)
            for step in (1e-4, 5e-5)]
    # the requirement is 1e-6; cutting the steps at every kink, stop and switch makes it about
    # 1e-11, and 1e-9 catches a lost event (which costs first order, some 1e-6)
    for name in ("position", "velocity"):
        full_scale = np.max(np.abs(runs[0][name]))
        change = np.max(np.abs(runs[0][name] - runs[1][name]))
        assert change < 1e-9 * full_scale, (name, change / full_scale)
        assert full_scale > 0.01


# ---- effects, one at a time -------------------------------------------------------------------

def triangle(t, amplitude=0.1, rate=0.05):
    """0 -> amplitude -> 0 -> amplitude -> 0 at +-rate."""
    period = 2 * amplitude / rate
    phase = (t % period) / period
    return amplitude * (1 - np.abs(2 * phase - 1))


def runs_of(mask):
    """(first, last) index of every run of True in mask."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2], edges[1::2] - 1))


def test_backlash_is_a_dead_band_of_its_width_at_each_reversal(version):
    """Backlash 4 mm on actuator 2, a 0.05 m/s triangle with reversals at 2, 4 and 6 s."""
    b = 0.004
    r = simulate(version, {"servo.velocity_limit": 0.0, "backlash[2].width": b}, triangle,
                 time=7.0, extra=["state[{i}].position"])
    x, y, vy = r["state[{i}].position"][:, 1], r["position"][:, 1], r["velocity"][:, 1]
    # the motor side is untouched: the nominal actuator 1 (up to the rounding of the steps that
    # backlash cuts at each reversal)
    assert np.max(np.abs(x - r["position"][:, 0])) < 1e-15
    # engaged, the load is b/2 behind the motor on the side the motor pushes from
    up, down = vy > 0, vy < 0
    assert np.max(np.abs(y[up] - (x[up] - b / 2))) < 1e-15
    assert np.max(np.abs(y[down] - (x[down] + b / 2))) < 1e-15
    assert np.max(np.abs(vy[up] - r["velocity"][up, 0])) < 1e-14  # pushed: the motor's velocity
    assert up.sum() > 3000 and down.sum() > 2000
    # dead bands: the load stands still while the motor travels b (b/2 at the start, from the
    # centre of the gap); the motor moves 5e-5 m per sample, which bounds the measurement
    bands = runs_of(vy == 0)
    assert len(bands) == 4
    for k, (first, last) in enumerate(bands):
        assert np.all(y[first:last + 1] == y[first])
        travel = np.ptp(x[max(first - 1, 0):last + 2])
        assert travel == pytest.approx(b / 2 if k == 0 else b, abs=6e-5)
        if k:
            assert r["t"][first] == pytest.approx(2.0 * k, abs=0.05)


def test_dead_zone_on_the_position_command(version):
    """Width 4 mm: commands within +-2 mm give no motion at all; outside, the servo acts on the
    command moved 2 mm toward zero (actuator 1 gets that moved command without the effect)."""
    w = 0.004
    c = np.concatenate([np.full(500, 0.0015), np.full(500, -0.002), np.full(1000, 0.05),
                        np.full(1000, -0.03)])
    moved = np.where(c > w / 2, c - w / 2, np.where(c < -w / 2, c + w / 2, 0.0))
    cmd = np.zeros((len(c), 6))
    cmd[:, 0], cmd[:, 1] = moved, c
    r = simulate(version, {"deadzone[2].position": w}, cmd)
    assert np.all(r["position"][:1001, 1] == 0) and np.all(r["velocity"][:1001, 1] == 0)
    assert np.array_equal(r["position"][:, 1], r["position"][:, 0])
    assert r["position"][2000, 1] == pytest.approx(0.048, abs=1e-9)
    assert r["position"][-1, 1] == pytest.approx(-0.028, abs=1e-9)


def test_dead_zone_on_the_drive(version):
    """Width 1 V in force mode: 0.45 V moves nothing, 2 V acts like 1.5 V."""
    cmd = np.zeros((2000, 6))
    cmd[:1000, 1] = 0.45
    cmd[1000:, 1] = 2.0
    cmd[1000:, 0] = 1.5
    r = simulate(version, {"servo.mode": 1, "deadzone[2].drive": 1.0, **WIDE}, cmd)
    assert np.all(r["position"][:1001, 1] == 0) and np.all(r["force"][:1001, 1] == 0)
    assert np.array_equal(r["position"][:, 1], r["position"][:, 0])
    assert r["force"][-1, 1] == pytest.approx(35.15 * 1.5, rel=1e-15)


@pytest.mark.parametrize("fc_pos, fc_neg", [(20.0, 10.0), (5.0, 25.0)])
def test_coulomb_friction_reduces_the_steady_velocity_with_its_asymmetry(version, fc_pos, fc_neg):
    """Force mode, M = 20 kg (time constant 0.1 s), +1 V then -1 V: the steady velocities are
    (g u - Fc+) / Fv up and -(g u - Fc-) / Fv down; the nominal actuator 1 gives +-g u / Fv."""
    g, Fv = 35.15, 200.0
    c = np.concatenate([np.full(2000, 1.0), np.full(2000, -1.0)])
    r = simulate(version, {"servo.mode": 1, "axis.mass": 20.0, "coulomb[2].positive": fc_pos,
                           "coulomb[2].negative": fc_neg, **WIDE}, c)
    v1, v2 = r["velocity"][:, 0], r["velocity"][:, 1]
    assert v1[2000] == pytest.approx(g / Fv, rel=1e-7)
    assert v2[2000] == pytest.approx((g - fc_pos) / Fv, rel=1e-7)
    assert v2[4000] == pytest.approx(-(g - fc_neg) / Fv, rel=1e-7)
    assert v1[4000] == pytest.approx(-g / Fv, rel=1e-7)


def test_coulomb_friction_holds_the_axis_below_its_level_without_chatter(version):
    """Stiction: the drive force g u = 35.15 N is held by Fc+ = 36 N (not a single bit of motion,
    the velocity exactly 0 throughout) and against Fc- = 30 N it slips; once the drive is off the
    axis coasts to rest and stays there, exactly."""
    c = np.concatenate([np.full(1000, 1.0), np.full(2000, -1.0), np.zeros(1000)])
    r = simulate(version, {"servo.mode": 1, "axis.mass": 20.0, "coulomb[2].positive": 36.0,
                           "coulomb[2].negative": 30.0, **WIDE}, c)
    q, v, a = r["position"][:, 1], r["velocity"][:, 1], r["acceleration"][:, 1]
    assert np.all(q[:1001] == 0) and np.all(v[:1001] == 0) and np.all(a[1:1001] == 0)
    assert v[3000] == pytest.approx(-(35.15 - 30.0) / 200.0, rel=1e-7)
    # friction stops it in finite time, not asymptotically: M dv/dt = -Fv v + Fc- reaches v = 0
    # after tau log(1 + |v0| Fv / Fc-), tau = M / Fv; then it stays, exactly
    t_stop = 3.0 + 0.1 * np.log(1 + 0.02575 * 200 / 30)
    rest = np.flatnonzero(v[3000:] == 0)[0] + 3000
    assert rest == int(np.ceil(t_stop / H)) and v[rest - 1] < 0
    assert np.all(v[rest:] == 0) and np.all(q[rest:] == q[rest]) and np.all(a[rest:] == 0)


def test_coulomb_friction_in_the_servo_adds_its_force_and_a_lag(version):
    """Position servo on a 0.05 m/s triangle: while moving up the servo's force is higher by
    Fc+ and the position lags by an extra Fc+ / (M wn^2); down by Fc- the other way."""
    M, wn, fcp, fcn = 95.0, 60.0, 30.0, 12.0
    r = simulate(version, {"servo.velocity_limit": 0.0, "coulomb[2].positive": fcp,
                           "coulomb[2].negative": fcn}, triangle, time=4.0)
    up, down = np.argmin(np.abs(r["t"] - 1.5)), np.argmin(np.abs(r["t"] - 3.5))
    dF = r["force"][:, 1] - r["force"][:, 0]
    dq = r["position"][:, 1] - r["position"][:, 0]
    assert dF[up] == pytest.approx(fcp, rel=1e-6)
    assert dF[down] == pytest.approx(-fcn, rel=1e-6)
    assert dq[up] == pytest.approx(-fcp / (M * wn * wn), rel=1e-6)
    assert dq[down] == pytest.approx(fcn / (M * wn * wn), rel=1e-6)


def test_viscous_asymmetry_gives_different_steady_velocities(version):
    """Fv = 200 N.s/m with delta +100 up and -50 down: +1 V gives g / 300 m/s, -1 V -g / 150 m/s."""
    g = 35.15
    c = np.concatenate([np.full(2000, 1.0), np.full(3000, -1.0)])
    r = simulate(version, {"servo.mode": 1, "axis.mass": 20.0, "viscous[2].delta_positive": 100.0,
                           "viscous[2].delta_negative": -50.0, **WIDE}, c)
    v = r["velocity"][:, 1]
    assert v[2000] == pytest.approx(g / 300, rel=1e-7)
    assert v[5000] == pytest.approx(-g / 150, rel=1e-7)
    assert r["velocity"][2000, 0] == pytest.approx(g / 200, rel=1e-7)


def test_offset_force_acts_like_a_drive_shift(version):
    """Force mode: F0 = 5 N on actuator 2 is actuator 1 driven with u - F0 / g; with u = 0 the
    axis drifts at -F0 / Fv."""
    g, F0 = 35.15, 5.0
    c = np.sin(np.arange(3000) * H * 3.0)
    cmd = np.zeros((3000, 6))
    cmd[:, 0], cmd[:, 1] = c - F0 / g, c
    cmd[:, 3] = -F0 / g  # actuator 4: the shift alone; actuator 3 gets the offset and u = 0
    params = {"servo.mode": 1, "axis.mass": 20.0, "offset[2].force": F0, "offset[3].force": F0,
              **WIDE}
    r = simulate(version, params, cmd)
    assert np.max(np.abs(r["position"][:, 1] - r["position"][:, 0])) < 1e-12
    assert r["velocity"][-1, 2] == pytest.approx(-F0 / 200.0, rel=1e-9)
    assert np.max(np.abs(r["position"][:, 2] - r["position"][:, 3])) < 1e-12
    assert r["force"][-1, 2] == 0.0  # the drive gives nothing; the offset pulls


def test_offset_in_the_servo(version):
    """Position offset 10 mm: the response is the nominal one shifted by exactly 10 mm, from the
    start. Force offset 30 N: a constant shift of -F0 / (M wn^2) of the servo position."""
    cmd = np.repeat(0.05 * np.sin(np.arange(2000) * H * 5.0)[:, None], 6, axis=1)
    r = simulate(version, {"offset[2].position": 0.01, "offset[3].force": 30.0}, cmd)
    assert np.max(np.abs(r["position"][:, 1] - r["position"][:, 0] - 0.01)) < 1e-12
    shift = -30.0 / (95.0 * 60.0 ** 2)
    assert np.max(np.abs(r["position"][:, 2] - r["position"][:, 0] - shift)) < 1e-9 * 0.05
    assert np.max(np.abs(r["force"][:, 2] - r["force"][:, 0] - 30.0)) < 1e-6


def test_delay_shifts_the_response_by_exactly_the_delay(version):
    """25 ms (25 steps) on actuator 2: its response is actuator 1's 25 steps later, bit for bit.
    12.345 ms (not a multiple of any step) on actuator 3: the analytic step response shifted by
    12.345 ms."""
    wn, zeta, A = 60.0, 0.7, 0.1
    c = A * np.sign(np.sin(np.arange(1500) * H * 8.0) + 0.5)
    cmd = np.zeros((1500, 6))
    cmd[:, 0] = cmd[:, 1] = c
    cmd[:, 2] = A
    r = simulate(version, {"servo.velocity_limit": 0.0, "delay[2].time": 0.025,
                           "delay[3].time": 0.012345}, cmd)
    q1, q2 = r["position"][:, 0], r["position"][:, 1]
    assert np.all(q2[:26] == 0)
    assert np.array_equal(q2[25:], q1[:-25])
    expected = A * servo_step(r["t"] - 0.012345, wn, zeta)
    assert np.max(np.abs(r["position"][:, 2] - expected)) < 1e-6 * A
    # and it is not the response shifted by a whole step either way
    for T in (0.012, 0.013):
        assert np.max(np.abs(r["position"][:, 2] - A * servo_step(r["t"] - T, wn, zeta))) > 1e-3 * A


def test_gain_error_scales_the_response(version):
    c = 0.05 * np.sin(np.arange(2000) * H * 4.0) + 0.02
    r = simulate(version, {"servo.velocity_limit": 0.0, "gain[2].error": 0.05}, c)
    assert np.max(np.abs(r["position"][:, 1] - 1.05 * r["position"][:, 0])) < 1e-14
    assert np.max(np.abs(r["position"][:, 0])) > 0.05
    r = simulate(version, {"servo.mode": 1, "gain[2].error": -0.1, **WIDE}, np.full(2000, 1.0))
    assert np.max(np.abs(r["velocity"][:, 1] - 0.9 * r["velocity"][:, 0])) < 1e-14


# ---- bad input --------------------------------------------------------------------------------

@pytest.mark.parametrize("parameters, message", [
    ({"servo.wn": 0.0}, "parameter servo.wn = 0 must be positive"),
    ({"servo.wn": -5.0}, "parameter servo.wn = -5 must be positive"),
    ({"axis.mass": 0.0}, "parameter axis.mass = 0 must be positive"),
    ({"axis.mass": -1.0}, "parameter axis.mass = -1 must be positive"),
    ({"solver.step": 0.0}, "parameter solver.step = 0 must be positive"),
    ({"solver.step": -1e-4}, "parameter solver.step = -0.0001 must be positive"),
    # issue 11: below the declared min a 1 ms step hung (1e-12: 10^9 RK4 steps)
    ({"solver.step": 1e-12}, "parameter solver.step = 1e-12 s is below its minimum 1e-07 s"),
    ({"solver.step": 9.9e-8}, "parameter solver.step = 9.9e-08 s is below its minimum 1e-07 s"),
    ({"drive.gain": 0.0}, "parameter drive.gain = 0 must be positive"),
    ({"servo.zeta": -0.1}, "parameter servo.zeta = -0.1 must be >= 0"),
    ({"servo.velocity_limit": -1.0}, "parameter servo.velocity_limit = -1 must be >= 0"),
    ({"servo.zeta": 0.0}, "parameter servo.velocity_limit = 1 m/s needs servo.zeta > 0"),
    ({"servo.stroke_min": 0.3}, "parameters servo.stroke_min = 0.3 m and servo.stroke_max = 0.3 m "
                                "contradict each other"),
    ({"servo.stroke_min": 0.5}, "servo.stroke_min = 0.5 m and servo.stroke_max = 0.3 m contradict"),
    ({"servo.mode": 2}, "parameter servo.mode = 2 must be 0 (position servo) or 1"),
    ({"backlash[3].width": -0.001}, "parameter backlash[3].width = -0.001 must be >= 0"),
    ({"coulomb[1].negative": -2.0}, "parameter coulomb[1].negative = -2 must be >= 0"),
    ({"coulomb[6].positive": -2.0}, "parameter coulomb[6].positive = -2 must be >= 0"),
    ({"deadzone[2].drive": -0.1}, "parameter deadzone[2].drive = -0.1 must be >= 0"),
    ({"deadzone[5].position": -0.1}, "parameter deadzone[5].position = -0.1 must be >= 0"),
    ({"delay[4].time": -0.01}, "parameter delay[4].time = -0.01 must be >= 0"),
    ({"gain[1].error": -1.0}, "parameter gain[1].error = -1 must be finite and > -1"),
    ({"viscous[2].delta_negative": -250.0},
     "parameter viscous[2].delta_negative = -250 N.s/m must be finite and leave axis.viscous + "
     "delta >= 0"),
    ({"servo.mode": 1, "axis[4].start_position": 0.5},
     "parameter axis[4].start_position = 0.5 m is outside the stroke"),
])
def test_bad_parameters_are_refused_at_initialisation(version, parameters, message):
    s = Slave.load("ActuatorServo", version)
    s.set(parameters)  # past set_parameters' own min/max check, so the FMU has to refuse
    with pytest.raises(SlaveError) as err:
        s.initialize()
    assert message in str(err.value)
    assert err.value.call == "exitInitializationMode"
    s.close()


def test_every_bad_parameter_is_reported_at_once(version):
    s = Slave.load("ActuatorServo", version)
    s.set({"servo.wn": 0.0, "axis.mass": -1.0, "backlash[1].width": -1.0})
    with pytest.raises(SlaveError):
        s.initialize()
    errors = [r.message for r in s.log if r.status == "Error"]
    assert any("servo.wn" in m for m in errors) and any("axis.mass" in m for m in errors) \
        and any("backlash[1].width" in m for m in errors)
    s.close()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", ["servo.wn", "axis.mass", "solver.step", "delay[1].time",
                                  "command[3].position"])
def test_non_finite_values_never_reach_the_model(version, name, value):
    s = Slave.load("ActuatorServo", version)
    with pytest.raises(ValueError, match="is not finite"):
        s.set({name: value})
    vr = s.variable(name).vr
    with pytest.raises(SlaveError) as err:
        s._call("set", s._setf, [vr], [value])  # straight to the FMU, past the Python check
    assert f"for {name} (value reference {vr}) is not finite" in str(err.value)
    s.close()


@pytest.mark.parametrize("parameters, h, message", [
    ({"solver.step": 1e-4}, 1.5e-4, "communication step 0.00014999999999999999 s is not a whole "
                                    "multiple of solver.step = 0.0001"),
    ({"solver.step": 1e-3}, 5e-4, "is not a whole multiple of solver.step = 0.001"),
    ({"delay[2].time": 0.5}, 1e-3, "parameter delay[2].time = 0.5 s is longer than the delay "
                                   "buffer holds: 100 slots of the communication step 0.001 s "
                                   "reach back 0.099 s"),
    ({"solver.step": 1e-2, "servo.wn": 600.0}, 1e-2,
     "parameter solver.step = 0.01 s is too coarse for actuator 1: its fastest rate is 840 1/s"),
    ({"servo.mode": 1, "axis.mass": 0.1, "viscous[3].delta_positive": 3000.0}, 1e-3,
     "too coarse for actuator 3: its fastest rate is 32000 1/s"),
])
def test_bad_steps_are_refused_at_the_first_step(version, parameters, h, message):
    s = Slave.load("ActuatorServo", version)
    s.set_parameters(parameters)
    s.initialize()
    with pytest.raises(SlaveError) as err:
        s.step(0.0, h)
    assert message in str(err.value)
    s.close()


def test_delay_up_to_99_steps_works_and_variable_steps_are_followed(version):
    """99 ms at 1 ms steps is the longest delay the buffer holds; with steps of 1 ms then 2 ms the
    delayed command still switches at the right instant (0.099 s after the 0.1 m command)."""
    s = Slave.load("ActuatorServo", version)
    s.set_parameters({"delay[1].time": 0.099, "servo.velocity_limit": 0.0})
    s.initialize()
    t, pos = 0.0, s.refs(["actuator[1].position"])
    s.set({"command[1].position": 0.1})
    for k in range(150):
        h = 1e-3 if k < 50 else 2e-3
        s.step(t, h)
        t += h
        q = s.get_float64(pos)[0]
        if t < 0.099 - 1e-9:
            assert q == 0
    assert q == pytest.approx(0.1 * servo_step(t - 0.099, 60.0, 0.7), abs=1e-7)
    s.close()


# ---- velocity feed-forward (servo.feedforward) --------------------------------------------

def simulate_ff(version, parameters, r, w, h=H):
    """Position commands r and feed-forward velocities w (n values, all actuators), held over
    each step; the positions (n + 1)."""
    s = Slave.load("ActuatorServo", version)
    try:
        s.set_parameters(parameters)
        s.initialize()
        rin = s.refs([f"command[{i}].position" for i in ACT])
        win = s.refs([f"command[{i}].velocity" for i in ACT])
        out = s.refs([f"actuator[{i}].position" for i in ACT])
        q = [s.get_float64(out)]
        for k in range(len(r)):
            s.set_float64(rin, [r[k]] * 6)
            s.set_float64(win, [w[k]] * 6)
            s.step(k * h, h)
            q.append(s.get_float64(out))
    finally:
        s.close()
    return np.array(q)


@pytest.mark.parametrize("kff", [0.5, 1.0])
def test_feedforward_matches_python_control(version, kff):
    """ddq = wn^2 (r - q) + 2 zeta wn (kff w - dq): the state-space model with inputs (r, w),
    discretised exactly (zero-order hold), against the FMU over 5 s of a sine; with w = dr/dt
    it is q / r = (2 zeta wn kff s + wn^2) / (s^2 + 2 zeta wn s + wn^2)."""
    wn, zeta, A, om = 60.0, 0.7, 0.05, 3.0
    t = np.arange(5001) * H
    r, w = A * np.sin(om * t), A * om * np.cos(om * t)
    params = {"servo.wn": wn, "servo.zeta": zeta, "servo.velocity_limit": 0.0,
              "servo.feedforward": kff, **WIDE}
    q = simulate_ff(version, params, r[:-1], w[:-1])[:, 0]
    sys = control.ss([[0, 1], [-wn * wn, -2 * zeta * wn]], [[0, 0], [wn * wn, 2 * zeta * wn * kff]],
                     [[1, 0]], [[0, 0]])
    y = control.forced_response(control.c2d(sys, H, "zoh"), t, np.vstack([r, w])).outputs
    assert np.max(np.abs(q - y)) < 1e-6 * A
    # with w = dr/dt: the transfer function's steady amplitude (ZOH aside)
    G = control.tf([2 * zeta * wn * kff, wn * wn], [1, 2 * zeta * wn, wn * wn])
    gain = abs(control.evalfr(G, 1j * om))
    steady = t > 2.0
    assert np.max(np.abs(q[steady])) == pytest.approx(gain * A, rel=2e-3)


def test_feedforward_removes_the_velocity_lag(version):
    """A 0.3 m/s ramp: without feed-forward the servo trails by 2 zeta v / wn = 7 mm, with
    kff = 1 by the zero-order hold's half step (0.15 mm) only."""
    wn, zeta, v = 60.0, 0.7, 0.3
    t = np.arange(2000) * H
    base = {"servo.wn": wn, "servo.zeta": zeta, "servo.velocity_limit": 0.0, **WIDE}
    lag = {}
    for kff in (0.0, 1.0):
        q = simulate_ff(version, {**base, "servo.feedforward": kff}, v * t, np.full(len(t), v))
        lag[kff] = v * 1.9 - q[1900, 0]          # q after the step from 1.899 s: at 1.9 s
    assert lag[0.0] == pytest.approx(2 * zeta * v / wn + v * H / 2, rel=1e-3)
    assert lag[1.0] == pytest.approx(v * H / 2, rel=1e-3)


# ---- bounded work per DoStep (issue 11) ------------------------------------------------------
# Before: the cost was h / solver.step, unbounded: h = 100 s took 3.3 s and returned OK,
# solver.step = 1e-12 hung a 1 ms step. Steps that hung run under a timeout in
# tests/components/test_fmus.py.

def declared_max_steps(s):
    """The most solver steps one DoStep may take, as the model description states it."""
    import re
    match = re.search(r"of at most (\d+) steps", s.variable("solver.step").description)
    assert match, s.variable("solver.step").description
    return int(match.group(1))


@pytest.mark.parametrize("delay", [0.0, 0.003])
def test_a_step_over_more_solver_steps_than_the_maximum_is_an_error_before_any_step(version,
                                                                                    delay):
    s = Slave.load("ActuatorServo", version)
    try:
        s.set_parameters({"delay[2].time": delay, "coulomb[3].positive": 5.0})
        s.initialize()
        n_max = declared_max_steps(s)
        assert n_max == 100_000
        out = s.refs([f"actuator[{i}].{n}" for n in ("position", "velocity", "force") for i in ACT])
        s.set({f"command[{i}].position": 0.1 for i in ACT})
        s.step(0.0, H)
        before = s.get_float64(out)
        with pytest.raises(SlaveError) as err:
            s.step(H, 100.0)                                # 10^6 steps of 0.1 ms
        text = str(err.value)
        assert err.value.status == "Error" and err.value.call == "doStep"
        for part in ("t = 0.001 s", "h = 100 s", "1000000 solver steps", "solver.step = 0.0001 s",
                     f"the {n_max} allowed in one DoStep", "step by at most 10 s"):
            assert part in text, text
        assert s.get_float64(out) == before                 # nothing was integrated
    finally:
        s.close()


def test_a_step_of_exactly_the_maximum_is_taken_like_shorter_steps(version):
    """h = 10 s at solver.step = 0.1 ms is 10^5 solver steps, the maximum: one step gives bit for
    bit what 10 steps of 1 s give (the command held); 10 s + 0.1 ms is refused."""
    def run(steps, h):
        s = Slave.load("ActuatorServo", version)
        try:
            s.set_parameters({"servo.velocity_limit": 0.05})
            s.initialize()
            s.set({f"command[{i}].position": 0.02 * i for i in ACT})
            for k in range(steps):
                s.step(k * h, h)
            return s.get_float64(s.refs([f"actuator[{i}].position" for i in ACT]))
        finally:
            s.close()
    one, ten = run(1, 10.0), run(10, 1.0)
    assert one == ten
    assert one == pytest.approx([0.02 * i for i in ACT], abs=1e-9)
    s = Slave.load("ActuatorServo", version)
    try:
        s.initialize()
        with pytest.raises(SlaveError, match="100001 solver steps"):
            s.step(0.0, 10.0001)
    finally:
        s.close()


def test_the_solver_step_lower_bound_is_declared_and_refused_below_not_at_it(version):
    s = Slave.load("ActuatorServo", version)
    try:
        assert s.variable("solver.step").min == 1e-7
        with pytest.raises(ValueError, match="solver.step = 1e-12 is outside"):
            s.set_parameters({"solver.step": 1e-12})
        s.set_parameters({"solver.step": 1e-7})
        s.initialize()
        s.set({"command[1].position": 0.01})
        s.step(0.0, 1e-3)                                     # 10^4 steps of 0.1 us
        q = s.get_float64(s.refs(["actuator[1].position"]))[0]
        assert q == pytest.approx(0.01 * servo_step(1e-3, 60.0, 0.7), rel=1e-9)
    finally:
        s.close()
