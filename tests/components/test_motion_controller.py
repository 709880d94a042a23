"""MotionController FMU: sampling, the minimum-time shaper's limits, quantisation, the
delay, the cascade law of the EMPS bench, and the refusal of bad parameters.

Every check runs on the FMI 2.0 and the FMI 3.0 binary. The limits are checked at every
sample with a tolerance for floating-point rounding only (1e-12 relative); minimum time is
compared with the exact discrete optimum (equal sample counts) and with the analytic
trapezoidal/triangular time (within one sample).
"""

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from stewartsim.fmi.slave import Slave, SlaveError

VERSIONS = [2, 3]
LEGS = range(1, 7)
EPS = np.finfo(float).eps
REL = 1e-12          # rounding tolerance of the limit checks, relative
TS = 1e-3

SETPOINT = [f"setpoint[{i}]" for i in LEGS]
FEEDBACK = [f"feedback[{i}].position" for i in LEGS]
POSITION = [f"command[{i}].position" for i in LEGS]
VELOCITY = [f"command[{i}].velocity" for i in LEGS]
DRIVE = [f"command[{i}].drive" for i in LEGS]
DQ = [f"feedback[{i}].velocity" for i in LEGS]
PULSES = [f"command[{i}].pulses" for i in LEGS]
SATURATED = [f"command[{i}].saturated" for i in LEGS]
LIMITED = [f"command[{i}].limited" for i in LEGS]

EMPS_DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "emps" / "DATA_EMPS.mat"


class Controller:
    """One MotionController instance stepped by a test master."""

    def __init__(self, version, params=None, setpoint0=None, feedback0=None, start_time=0.0):
        self.s = s = Slave.load("MotionController", version)
        s.set_parameters(params or {})
        if setpoint0 is not None:
            s.set_float64(s.refs(SETPOINT), setpoint0)
        if feedback0 is not None:
            s.set_float64(s.refs(FEEDBACK), feedback0)
        s.initialize(start_time=start_time)
        self.sp, self.fb = s.refs(SETPOINT), s.refs(FEEDBACK)
        self.out = s.refs(POSITION + VELOCITY + DRIVE + DQ)

    def read(self):
        return np.array(self.s.get_float64(self.out))

    def step(self, t, h, setpoint=None, feedback=None):
        if setpoint is not None:
            self.s.set_float64(self.sp, setpoint)
        if feedback is not None:
            self.s.set_float64(self.fb, feedback)
        self.s.step(t, h)
        return self.read()

    def run(self, setpoints, feedback=None, h=TS, t0=0.0, extra=()):
        """One master step of h per row of setpoints; the outputs after each step, split as
        position, velocity, drive, dq (arrays K x 6) and the `extra` variables (K x n)."""
        rows, more = [], []
        for j, sp in enumerate(setpoints):
            rows.append(self.step(t0 + j * h, h, sp, None if feedback is None else feedback[j]))
            if extra:
                more.append(self.s.get(list(extra)))
        a = np.array(rows)
        out = dict(x=a[:, 0:6], v=a[:, 6:12], u=a[:, 12:18], dq=a[:, 18:24])
        if extra:
            out["extra"] = np.array(more)
        return out

    def close(self):
        self.s.close()


def simulate(version, params, setpoints, **kw):
    setpoint0 = kw.pop("setpoint0", None)
    feedback0 = kw.pop("feedback0", None)
    c = Controller(version, params, setpoint0=setpoint0, feedback0=feedback0)
    try:
        return c.run(setpoints, **kw)
    finally:
        c.close()


def random_setpoints(rng, n_samples, lo, hi):
    """Per leg: segments of random length that are a held target (sometimes beyond the
    stroke), white noise changing every sample, or a fast sine; targets change mid-motion."""
    out = np.empty((n_samples, 6))
    for leg in range(6):
        k = 0
        while k < n_samples:
            n = int(rng.integers(1, 500))
            kind = rng.choice(["hold", "hold", "noise", "sine", "end"])
            if kind == "end":                      # beyond a stroke end, held long
                n *= 3
                seg = np.full(n, rng.choice([lo - 0.05, hi + 0.05]))
            elif kind == "hold":
                seg = np.full(n, rng.uniform(lo - 0.1, hi + 0.1))
            elif kind == "noise":
                seg = rng.uniform(lo, hi, n)
            else:
                tt = np.arange(n) * TS
                seg = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.sin(2 * np.pi * rng.uniform(0.5, 8) * tt)
            out[k:k + n, leg] = seg[:n_samples - k]
            k += n
    return out


# -- limits ----------------------------------------------------------------------------------

LIMITS = {"controller.period": TS, "limit.velocity": 0.4, "limit.acceleration": 3.0,
          "limit.stroke_min": -0.25, "limit.stroke_max": 0.2}


@pytest.mark.parametrize("version", VERSIONS)
def test_limits_hold_at_every_sample_of_random_setpoint_sequences(version):
    rng = np.random.default_rng(31)
    vmax, amax = LIMITS["limit.velocity"], LIMITS["limit.acceleration"]
    smin, smax = LIMITS["limit.stroke_min"], LIMITS["limit.stroke_max"]
    sp = random_setpoints(rng, 6000, smin, smax)
    r = simulate(version, LIMITS, sp, setpoint0=np.zeros(6))
    x, v = r["x"], r["v"]
    dv = np.diff(np.vstack([np.zeros(6), v]), axis=0)   # v = 0 at initialisation

    v_excess = np.max(np.abs(v) - vmax) / vmax
    a_excess = np.max(np.abs(dv) - amax * TS) / (amax * TS)
    print(f"\nworst velocity excess {v_excess:.3g}, acceleration excess {a_excess:.3g} "
          "(relative; <= 0 means within the limit)")
    assert v_excess <= REL
    assert a_excess <= REL
    assert x.min() >= smin and x.max() <= smax          # the stroke exactly, no tolerance
    # the velocity output is the velocity of the position output, to rounding of positions
    dx = np.diff(np.vstack([np.zeros(6), x]), axis=0)
    assert np.max(np.abs(dx - v * TS)) <= 4 * EPS * max(abs(smin), abs(smax))
    # so the second difference of the position respects a_max Ts^2 up to that rounding
    d2x = np.diff(x, n=2, axis=0)
    assert np.max(np.abs(d2x)) <= amax * TS**2 * (1 + REL) + 16 * EPS * 0.25
    # the limits were really at work: the checks above are not vacuous
    assert np.mean(np.abs(v) == vmax) > 0.05
    assert np.mean(np.abs(np.abs(dv) - amax * TS) < 1e-9 * amax * TS) > 0.3
    assert np.mean(x == smax) > 0.001 and np.mean(x == smin) > 0.001


def test_fmi2_and_fmi3_give_identical_numbers():
    rng = np.random.default_rng(5)
    sp = random_setpoints(rng, 1500, -0.25, 0.2)
    fb = sp + rng.normal(0, 1e-3, sp.shape)
    params = dict(LIMITS, **{"controller.mode": 1, "delay.samples": 3,
                             "quantisation.pulses_per_metre": 1e5})
    a = simulate(2, params, sp, feedback=fb)
    b = simulate(3, params, sp, feedback=fb)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


# -- minimum time, no overshoot ------------------------------------------------------------

def discrete_minimum_samples(d, vmax, amax, ts):
    """The fewest samples N in which any admissible velocity sequence from rest covers d and
    can stop: the largest distance in N samples is ts * sum_j min(j dv, (N + 1 - j) dv, vmax)
    (accelerate from 0, be able to reach 0 after sample N), so N is the first that reaches d."""
    dv = amax * ts
    n = 1
    while True:
        j = np.arange(1, n + 1)
        if ts * np.sum(np.minimum(np.minimum(j * dv, (n + 1 - j) * dv), vmax)) >= d * (1 - 1e-12):
            return n
        n += 1


def analytic_minimum_time(d, vmax, amax):
    """Continuous time-optimal rest-to-rest motion: trapezoid, or triangle when vmax is not reached."""
    if d >= vmax**2 / amax:
        return d / vmax + vmax / amax
    return 2 * np.sqrt(d / amax)


@pytest.mark.parametrize("version", VERSIONS)
def test_reachable_target_is_met_in_minimum_time_without_overshoot(version):
    vmax, amax = LIMITS["limit.velocity"], LIMITS["limit.acceleration"]
    rng = np.random.default_rng(7)
    # triangles, trapezoids, the boundary d = vmax^2 / amax, a move shorter than one a Ts^2
    starts = [np.array([0.0, 0.1, -0.2, 0.05, 0.0, 0.0])]
    targets = [np.array([vmax**2 / amax, 0.1 + 1e-3, 0.2, 0.05 - 1e-6, -0.25, 1e-9])]
    for scale in (1.0, 1.0, 0.1, 1e-2, 1e-3, 1e-5):   # random moves of every size
        starts.append(rng.uniform(-0.25, 0.2, 6))
        targets.append(starts[-1] + scale * rng.uniform(-0.45, 0.45, 6))
    worst = 0.0
    for x0, r in zip(starts, targets):
        r = np.clip(r, -0.25, 0.2)
        K = 1300
        res = simulate(version, LIMITS, np.tile(r, (K, 1)), setpoint0=x0)
        x, v = res["x"], res["v"]
        for leg in range(6):
            d = abs(r[leg] - x0[leg])
            sgn = np.sign(r[leg] - x0[leg])
            path = np.concatenate([[x0[leg]], x[:, leg]])
            assert np.all(sgn * np.diff(path) >= 0), "not monotone"
            assert np.all(sgn * (path - r[leg]) <= 0), "overshoot"
            hit = np.flatnonzero(x[:, leg] == r[leg])
            assert hit.size, f"leg {leg + 1} never lands exactly on {r[leg]}"
            k_arr = hit[0]
            assert np.all(x[k_arr:, leg] == r[leg]) and np.all(v[k_arr + 1:, leg] == 0), "chatter"
            n = k_arr + 1                              # samples with motion: 0 .. k_arr
            assert n == discrete_minimum_samples(d, vmax, amax, TS), (x0[leg], r[leg])
            err = n - analytic_minimum_time(d, vmax, amax) / TS
            worst = max(worst, abs(err))
            assert abs(err) <= 1.0, (d, n, err)
    print(f"\nworst arrival time against the analytic minimum: {worst:.3f} samples")


# -- sampling --------------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_outputs_change_only_at_sample_instants_when_the_master_steps_at_a_quarter_period(version):
    rng = np.random.default_rng(11)
    params = dict(LIMITS, **{"controller.mode": 1, "delay.samples": 2})
    K = 400                                        # samples
    sp_fast = rng.uniform(-0.25, 0.2, (4 * K, 6))  # a new setpoint at every master step
    fb_fast = rng.uniform(-0.25, 0.2, (4 * K, 6))
    fast = simulate(version, params, sp_fast, feedback=fb_fast, h=TS / 4)
    ref = simulate(version, params, sp_fast[::4], feedback=fb_fast[::4], h=TS)
    out_fast = np.hstack([fast[k] for k in ("x", "v", "u", "dq")])
    out_ref = np.hstack([ref[k] for k in ("x", "v", "u", "dq")])
    changed = np.any(np.diff(out_fast, axis=0) != 0, axis=1)   # step j + 1 against step j
    j = np.arange(1, 4 * K)
    assert not np.any(changed[j % 4 != 0]), "an output changed between sample instants"
    assert np.mean(changed[j % 4 == 0]) > 0.95
    # the step containing sample m uses the inputs set before it: those of the reference run
    for phase in range(4):
        np.testing.assert_array_equal(out_fast[phase::4], out_ref)


@pytest.mark.parametrize("version", VERSIONS)
def test_sample_counter_ignores_accumulated_master_time(version):
    """A master adding h = 0.3 Ts (inexact in binary) to its clock: the samples processed in
    each step are exactly those k with k Ts in [t, t + h), counted with exact fractions."""
    c = Controller(version, LIMITS, setpoint0=np.zeros(6))
    try:
        h = 0.3 * TS
        t = 0.0
        nxt = c.s.refs(["sample.next"])
        moved = []
        for j in range(3000):
            before = c.s.get_float64(nxt)[0]
            c.step(t, h, setpoint=np.full(6, 0.1))
            moved.append(c.s.get_float64(nxt)[0] - before)
            t += h
        lo = [Fraction(3 * j, 10) for j in range(3000)]
        expected = [sum(1 for k in range(int(a) - 1, int(a) + 3) if a <= k < a + Fraction(3, 10))
                    for a in lo]
        assert moved == expected
        assert c.s.get_float64(nxt)[0] == 900
    finally:
        c.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_a_long_step_processes_every_sample_inside_it(version):
    """h = 2.5 Ts: step m processes the samples ceil(2.5 m) .. ceil(2.5 (m + 1)) - 1, each
    with the inputs set before the step; the result equals stepping at Ts with those inputs."""
    rng = np.random.default_rng(13)
    M = 200
    sp = rng.uniform(-0.25, 0.2, (M, 6))
    fb = rng.uniform(-0.25, 0.2, (M, 6))
    params = dict(LIMITS, **{"controller.mode": 1, "delay.samples": 3})
    c = Controller(version, params)
    try:
        long = c.run(sp, feedback=fb, h=2.5 * TS)
        warnings = [r for r in c.s.log if r.status == "Warning"]
    finally:
        c.close()
    first = np.ceil(2.5 * np.arange(M + 1)).astype(int)        # first sample of each step
    owner = np.repeat(np.arange(M), np.diff(first))           # step of each sample
    ref = simulate(version, params, sp[owner], feedback=fb[owner], h=TS)
    last = first[1:] - 1
    for key in ("x", "v", "u", "dq"):
        np.testing.assert_array_equal(long[key], ref[key][last])
    assert len(warnings) == 1 and "holds the feedback" in warnings[0].message


# -- delay and quantisation ---------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("n_delay", [1, 7, 100])
def test_delay_is_exactly_n_samples(version, n_delay):
    rng = np.random.default_rng(17 + n_delay)
    sp = random_setpoints(rng, 800, -0.25, 0.2)
    x0 = np.array([0.01, -0.02, 0.03, 0.0, 0.1, -0.1])
    params = dict(LIMITS, **{"quantisation.pulses_per_metre": 1e5})
    base = simulate(version, params, sp, setpoint0=x0)
    late = simulate(version, dict(params, **{"delay.samples": n_delay}), sp, setpoint0=x0)
    for key in ("x", "v"):
        np.testing.assert_array_equal(late[key][n_delay:], base[key][:-n_delay])
    # before sample N the delay line still holds the state of the initialisation
    np.testing.assert_array_equal(late["x"][:n_delay], np.tile(np.round(x0 * 1e5) / 1e5, (n_delay, 1)))
    np.testing.assert_array_equal(late["v"][:n_delay], 0.0)
    assert np.any(base["x"][:-n_delay] != base["x"][n_delay:])  # the signal did move


def round_half_away(y):
    return np.sign(y) * np.floor(np.abs(y) + 0.5)


@pytest.mark.parametrize("version", VERSIONS)
def test_quantisation_gives_whole_pulses(version):
    rng = np.random.default_rng(19)
    sp = random_setpoints(rng, 1000, -0.25, 0.2)
    ppm = 12345.678                               # not a power of ten or two on purpose
    plain = simulate(version, LIMITS, sp)
    c = Controller(version, dict(LIMITS, **{"quantisation.pulses_per_metre": ppm}))
    try:
        q = c.run(sp, extra=PULSES)
    finally:
        c.close()
    pulses = q["extra"]
    np.testing.assert_array_equal(pulses, round_half_away(plain["x"] * ppm))
    np.testing.assert_array_equal(q["x"], pulses / ppm)
    assert np.max(np.abs(q["x"] * ppm - np.round(q["x"] * ppm))) < 1e-9
    assert np.max(np.abs(q["x"] - plain["x"])) <= 0.5 / ppm * (1 + REL)
    assert np.max(np.abs(q["x"] - plain["x"])) > 0.45 / ppm        # really quantised
    np.testing.assert_array_equal(q["v"], plain["v"])               # velocity is not quantised


# -- cascade closed loop -------------------------------------------------------------------

def cascade_reference(q_ref, q, q0, kp, kv, b0, usat, ts):
    """u_k = sat(kp kv (q_ref_k - q_k) - kv dq_k), qf_k = b0 q_k + (1 - b0) q_(k-1),
    dq_k = (qf_k - qf_(k-1)) / ts, with q_(-1) = qf_(-1) = q0 (the feedback at initialisation)."""
    q_prev = np.concatenate([[q0], q[:-1]])
    qf = b0 * q + (1 - b0) * q_prev
    qf_prev = np.concatenate([[q0], qf[:-1]])
    dq = (qf - qf_prev) / ts
    u = kp * kv * (q_ref - q) - kv * dq
    return np.clip(u, -usat, usat), dq, np.abs(u) > usat


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("b0", [0.5, 1.0, 0.3])
def test_cascade_law_matches_python_sample_by_sample(version, b0):
    rng = np.random.default_rng(23)
    K = 1500
    sp = random_setpoints(rng, K, -0.25, 0.2)
    kp, kv, usat = 160.18, 243.45, 10.0
    params = dict(LIMITS, **{"controller.mode": 1, "gain.kp": kp, "gain.kv": kv,
                             "drive.saturation": usat, "velocity_filter.b0": b0,
                             "delay.samples": 2, "quantisation.pulses_per_metre": 1e5})
    shaped = simulate(version, dict(params, **{"controller.mode": 0}), sp)
    # feedback: the shaped command minus the lag v / kp of the loop, a slow tracking error of up to 0.4 mm, measurement
    # noise of 1e-7 m, and jumps of 2 cm at 1 % of the samples (saturating the drive)
    tt = np.arange(K)[:, None] * TS
    fb = (shaped["x"] - shaped["v"] / kp + rng.uniform(0, 4e-4, 6) * np.sin(2 * np.pi * rng.uniform(0.5, 3, 6) * tt)
          + rng.normal(0, 1e-7, (K, 6)))
    fb[rng.random((K, 6)) < 0.01] += 0.02
    q0 = np.full(6, 1e-4)
    c = Controller(version, params, setpoint0=np.zeros(6), feedback0=q0)
    try:
        u0 = np.array(c.s.get(DRIVE))
        loop = c.run(sp, feedback=fb, extra=SATURATED)
    finally:
        c.close()
    np.testing.assert_array_equal(loop["x"], shaped["x"])     # the mode does not change q_ref
    assert np.all(shaped["u"] == 0)                            # mode 0 drives nothing
    np.testing.assert_allclose(u0, np.clip(kp * kv * (0 - q0), -usat, usat), rtol=1e-15)
    for leg in range(6):
        u, dq, sat = cascade_reference(loop["x"][:, leg], fb[:, leg], q0[leg], kp, kv, b0, usat, TS)
        np.testing.assert_allclose(loop["dq"][:, leg], dq, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(loop["u"][:, leg], u, rtol=1e-12, atol=1e-12 * usat)
        np.testing.assert_array_equal(loop["extra"][:, leg], sat)
    assert np.max(np.abs(loop["u"])) == usat
    assert 0.02 < np.mean(loop["extra"]) < 0.6                 # saturation on and off


@pytest.mark.parametrize("version", VERSIONS)
def test_cascade_reproduces_the_measured_emps_drive_signal(version):
    """Fed with the EMPS record's reference qg and measured position qm, the closed loop
    gives the recorded control signal vir (the bench's own controller, 1 kHz)."""
    if not EMPS_DATA.exists():
        pytest.skip(f"{EMPS_DATA} is not there")
    from scipy.io import loadmat
    d = loadmat(EMPS_DATA)
    qg, qm, vir = (d[k].ravel() for k in ("qg", "qm", "vir"))
    params = {"controller.mode": 1, "gain.kp": float(d["kp"].squeeze()),
              "gain.kv": float(d["kv"].squeeze()), "drive.saturation": 10.0,
              "velocity_filter.b0": 0.5, "limit.velocity": 1e3, "limit.acceleration": 1e7,
              "limit.stroke_min": -1.0, "limit.stroke_max": 1.0}
    pad = np.zeros((qg.size, 5))
    sp, fb = np.column_stack([qg, pad]), np.column_stack([qm, pad])
    r = simulate(version, params, sp, feedback=fb, setpoint0=sp[0], feedback0=fb[0])
    np.testing.assert_array_equal(r["x"][:, 0], qg)            # shaping is transparent here
    u = r["u"][:, 0]
    rel = np.linalg.norm(u[2:] - vir[2:]) / np.linalg.norm(vir[2:])
    shifted = np.linalg.norm(u[3:] - vir[2:-1]) / np.linalg.norm(vir[2:-1])
    print(f"\nEMPS: relative error of the drive signal against vir {100 * rel:.3f} % "
          f"(one sample late: {100 * shifted:.2f} %)")
    assert rel < 0.003 and shifted > 0.03


# -- initialisation and bad input -------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_initial_outputs_hold_the_clamped_setpoint(version):
    c = Controller(version, dict(LIMITS, **{"controller.mode": 1}),
                   setpoint0=[0.5, -0.5, 0.1, 0, 0, 0], feedback0=[0.2, -0.25, 0.1, 0, 0, 0])
    try:
        assert c.s.get(POSITION[:3]) == [0.2, -0.25, 0.1]
        assert c.s.get(LIMITED[:3]) == [True, True, False]
        assert c.s.get(DRIVE[:3]) == [0.0, 0.0, 0.0]
        r = c.step(0.0, TS)
        assert list(r[:3]) == [0.2, -0.25, 0.1]                  # at rest: nothing moves
    finally:
        c.close()


BAD = [
    ("controller.period", 0.0, "controller.period = 0 must be positive"),
    ("controller.period", -1e-3, "controller.period = -0.001 must be positive"),
    ("limit.velocity", 0.0, "limit.velocity = 0 must be positive"),
    ("limit.velocity", -0.5, "limit.velocity = -0.5 must be positive"),
    ("limit.acceleration", 0.0, "limit.acceleration = 0 must be positive"),
    ("limit.stroke_min", 0.3, "limit.stroke_min = 0.3 m and limit.stroke_max = 0.3 m contradict"),
    ("limit.stroke_max", -0.4, "limit.stroke_min = -0.3 m and limit.stroke_max = -0.4 m contradict"),
    ("quantisation.pulses_per_metre", -1.0, "quantisation.pulses_per_metre = -1 must be >= 0"),
    ("quantisation.pulses_per_metre", 1e10, "quantisation.pulses_per_metre = 1e+10 is too fine"),
    ("delay.samples", -1, "delay.samples = -1 must be in [0, 100]"),
    ("delay.samples", 101, "delay.samples = 101 must be in [0, 100]"),
    ("controller.mode", 2, "controller.mode = 2 must be 0"),
    ("controller.mode", -1, "controller.mode = -1 must be 0"),
    ("gain.kp", 0.0, "gain.kp = 0 must be positive"),
    ("gain.kv", -243.45, "gain.kv = -243.45 must be positive"),
    ("drive.saturation", 0.0, "drive.saturation = 0 must be positive"),
    ("velocity_filter.b0", 1.5, "velocity_filter.b0 = 1.5 must be in [0, 1]"),
    ("velocity_filter.b0", -0.1, "velocity_filter.b0 = -0.1 must be in [0, 1]"),
    ("limit.acceleration", 1e-300, "too fine to shape in double precision"),
    # issue 11: a period below the declared min (1 MHz) made one DoStep of 1 ms run for > 10 s
    ("controller.period", 1e-12, "controller.period = 1e-12 s is below its minimum 1e-06 s"),
    ("controller.period", 9.9e-7, "controller.period = 9.9e-07 s is below its minimum 1e-06 s"),
    ("gain.kp", 1e307, "their product kp kv overflows"),
]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name,value,message", BAD, ids=[f"{n}={v}" for n, v, _ in BAD])
def test_bad_parameter_is_refused_at_initialisation(version, name, value, message):
    s = Slave.load("MotionController", version)
    try:
        s.set({name: value})                       # set() skips the min/max of the description
        with pytest.raises(SlaveError) as err:
            s.initialize()
        assert "exitInitializationMode" in str(err.value)
        assert message in str(err.value), str(err.value)
    finally:
        s.close()


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", ["controller.period", "limit.velocity", "limit.stroke_min",
                                  "gain.kp", "setpoint[3]", "feedback[2].position"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_values_are_refused_where_they_are_set(version, name, value):
    s = Slave.load("MotionController", version)
    try:
        with pytest.raises(SlaveError) as err:
            s.set_float64(s.refs([name]), [value])
        assert name in str(err.value) and "not finite" in str(err.value)
    finally:
        s.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_every_bad_parameter_is_reported_not_just_the_first(version):
    s = Slave.load("MotionController", version)
    try:
        s.set({"controller.period": 0.0, "limit.acceleration": -1.0, "controller.mode": 3})
        with pytest.raises(SlaveError):
            s.initialize()
        text = " | ".join(r.message for r in s.log)
        for name in ("controller.period", "limit.acceleration", "controller.mode"):
            assert name in text
    finally:
        s.close()


# ---- the tracking shaper (shaper.mode = 1) ------------------------------------------------

TRACK = {"shaper.mode": 1, "limit.velocity": 0.5, "limit.acceleration": 5.0}


@pytest.mark.parametrize("version", VERSIONS)
def test_tracking_follows_a_setpoint_within_the_limits_exactly(version):
    """r = A (1 - cos(w t)), peak speed A w = 0.3 m/s < 0.5 and peak acceleration A w^2 =
    1.8 m/s^2 < 5: the tracking shaper gives x_k = r_k at every sample, its velocity the
    setpoint's difference quotient; the minimum-time shaper (mode 0) trails it by about
    v^2 / (2 a_max) (up to 9 mm here)."""
    A, w = 0.05, 6.0
    t = np.arange(3000) * TS
    r = A * (1 - np.cos(w * t))
    sp = np.repeat(r[:, None], 6, axis=1)
    out = simulate(version, TRACK, sp)
    assert np.array_equal(out["x"], sp)
    u = np.diff(r, prepend=0.0) / TS
    assert np.max(np.abs(out["v"][:, 0] - u)) < 1e-9
    lag = simulate(version, {**TRACK, "shaper.mode": 0}, sp)["x"][:, 0] - r
    assert np.max(np.abs(lag)) > 2e-3


@pytest.mark.parametrize("version", VERSIONS)
def test_tracking_limits_a_too_fast_setpoint_without_overshoot(version):
    """A ramp at 0.5 m/s (twice limit.velocity) to 0.25 m, then held: the shaped setpoint
    accelerates at a_max, runs at v_max, and stops on 0.25 m without passing it, at the
    analytic minimum time R / v_max + v_max / a_max = 1.05 s (within two samples)."""
    R, V, vmax = 0.25, 0.5, 0.25
    t = np.arange(2000) * TS
    r = np.minimum(V * t, R)
    out = simulate(version, {**TRACK, "limit.velocity": vmax}, np.repeat(r[:, None], 6, axis=1))
    x, v = out["x"][:, 0], out["v"][:, 0]
    assert np.all(x <= R) and np.all(x >= 0)
    assert np.all(np.abs(v) <= vmax * (1 + REL))
    assert np.all(np.abs(np.diff(v)) <= 5.0 * TS * (1 + REL))
    k = int(np.argmax(x == R))                   # row k: the sample at t_k
    assert abs(t[k] - (R / vmax + vmax / 5.0)) <= 2 * TS
    assert np.all(x[k:] == R) and np.all(v[k + 1:] == 0)


@pytest.mark.parametrize("version", VERSIONS)
def test_tracking_keeps_the_limits_on_random_setpoints(version):
    rng = np.random.default_rng(7)
    sp = random_setpoints(rng, 4000, -0.25, 0.25)
    out = simulate(version, TRACK, sp)
    assert np.all(np.abs(out["v"]) <= 0.5 * (1 + REL))
    dv = np.abs(np.diff(np.vstack([np.zeros(6), out["v"]]), axis=0))
    assert np.all(dv <= 5.0 * TS * (1 + REL) + 1e-15)
    assert np.all(out["x"] <= 0.3) and np.all(out["x"] >= -0.3)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_bad_shaper_mode_is_refused(version):
    s = Slave.load("MotionController", version)
    try:
        s.set({"shaper.mode": 2})
        with pytest.raises(SlaveError):
            s.initialize()
        assert "shaper.mode" in " | ".join(r.message for r in s.log)
    finally:
        s.close()


# ---- bounded work per DoStep (issue 11) ------------------------------------------------------
# Before: the sample counter was a double and the loop unbounded: DoStep(0, 1e4) ran 10^7 samples
# (4.7 s) and returned OK, h >= 1e15 never returned, controller.period = 1e-12 made a 1 ms step
# take > 10 s. The h = 1e15 and tiny-period steps, which hung, run under a timeout in
# tests/components/test_fmus.py.

def declared_max_samples(s):
    """The most samples one DoStep may process, as the model description states it."""
    import re
    match = re.search(r"at most (\d+) samples", s.variable("controller.period").description)
    assert match, s.variable("controller.period").description
    return int(match.group(1))


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("mode", [0, 1])
def test_a_step_over_more_samples_than_the_maximum_is_an_error_before_any_sample(version, mode):
    c = Controller(version, dict(LIMITS, **{"controller.mode": mode}), setpoint0=np.zeros(6))
    try:
        n_max = declared_max_samples(c.s)
        assert n_max == 100_000
        before = c.read()
        with pytest.raises(SlaveError) as err:
            c.step(0.0, 1e4, setpoint=np.full(6, 0.1))       # 10^7 samples of 1 ms
        text = str(err.value)
        assert err.value.status == "Error" and err.value.call == "doStep"
        for part in ("t = 0 s", "h = 10000 s", "10000000 samples", "controller.period = 0.001 s",
                     f"the {n_max} allowed in one DoStep", "step by at most 100 s"):
            assert part in text, text
        # nothing was processed: the counter and the outputs are those of the initialisation
        assert c.s.get_float64(c.s.refs(["sample.next"])) == [0.0]
        np.testing.assert_array_equal(c.read(), before)
        assert not [r for r in c.s.log if r.status == "Warning"]   # the Error comes first
    finally:
        c.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_a_step_of_exactly_the_maximum_is_processed_like_shorter_steps(version):
    """h = 100 s at Ts = 1 ms is 10^5 samples, the maximum: one step gives bit for bit what 100
    steps of 1 s give (the setpoint held); one sample more (h = 100.001 s) is refused."""
    sp = np.array([0.1, -0.2, 0.15, 0.0, 0.05, -0.05])
    one = Controller(version, LIMITS, setpoint0=np.zeros(6))
    many = Controller(version, LIMITS, setpoint0=np.zeros(6))
    over = Controller(version, LIMITS, setpoint0=np.zeros(6))
    try:
        n_max = declared_max_samples(one.s)
        x_one = one.step(0.0, n_max * TS, setpoint=sp)
        for j in range(100):
            x_many = many.step(j * 1.0, 1.0, setpoint=sp)
        np.testing.assert_array_equal(x_one, x_many)
        assert one.s.get_float64(one.s.refs(["sample.next"])) == [float(n_max)]
        assert np.all(x_one[:6] == sp)                         # it got there and stopped
        with pytest.raises(SlaveError, match=f"{n_max + 1} samples"):
            over.step(0.0, (n_max + 1) * TS, setpoint=sp)
    finally:
        for c in (one, many, over):
            c.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_the_period_lower_bound_is_declared_and_refused_below_not_at_it(version):
    """controller.period >= 1e-6 s: the model description says so, set_parameters refuses below
    it, and the FMU itself (set() skips the Python check) refuses below and accepts at it."""
    s = Slave.load("MotionController", version)
    try:
        assert s.variable("controller.period").min == 1e-6
        with pytest.raises(ValueError, match="controller.period = 1e-12 is outside"):
            s.set_parameters({"controller.period": 1e-12})
    finally:
        s.close()
    c = Controller(version, dict(LIMITS, **{"controller.period": 1e-6}), setpoint0=np.zeros(6))
    try:
        c.step(0.0, 1e-3, setpoint=np.full(6, 0.1))              # 1000 samples of 1 us
        assert c.s.get_float64(c.s.refs(["sample.next"])) == [1000.0]
    finally:
        c.close()
