"""InverseKinematics and ForwardKinematics FMUs: round trips, screw coupling, Jacobian, bad input."""

import ctypes

import numpy as np
import pytest
from scipy.optimize import least_squares

from stewartsim.build.fmubuild import ROOT
from stewartsim.fmi.slave import Slave, SlaveError

POSE = ["x", "y", "z", "roll", "pitch", "yaw"]
LEGS = range(1, 7)

# Table I of paper 000
BASE_DEG = [20, 100, 140, 220, 260, 340]
PLAT_DEG = [40, 80, 160, 200, 280, 320]
RA, RB, H = 0.8, 0.4, 1.4


def started(name, version=2, **parameters):
    s = Slave.load(name, version)
    s.set_parameters(parameters)
    s.initialize()
    return s


class Chain:
    """IK and FK stepped together; FK warm-starts from its previous pose."""

    def __init__(self, version=2, **fk_parameters):
        self.ik = started("InverseKinematics", version)
        self.fk = started("ForwardKinematics", version, **fk_parameters)
        self.pose_in = self.ik.refs([f"pose.{n}" for n in POSE])
        self.pos_out = self.ik.refs([f"leg[{i}].position" for i in LEGS])
        self.act_in = self.fk.refs([f"actuator[{i}].position" for i in LEGS])
        self.pose_out = self.fk.refs([f"pose.{n}" for n in POSE])
        self.it = self.fk.variable("solver.iterations").vr

    def positions(self, pose):
        self.ik.set_float64(self.pose_in, pose)
        self.ik.step(self.ik.time, 1e-3)
        return np.array(self.ik.get_float64(self.pos_out))

    def pose(self, positions, cold=False):
        """(pose, iterations), or (None, None) on a discard."""
        self.fk.set_float64(self.act_in, positions)
        self.fk.set({"solver.cold_start": cold})
        t = self.fk.time
        try:
            self.fk.step(t, 1e-3)
        except SlaveError:
            self.fk.time = t  # a discarded step does not advance the FMU
            return None, None
        return np.array(self.fk.get_float64(self.pose_out)), self.fk.get(["solver.iterations"])[0]

    def close(self):
        self.ik.close()
        self.fk.close()


def random_poses(n, seed):
    """Poses across the reachable workspace of the Table I platform (seeded)."""
    rng = np.random.default_rng(seed)
    lim = np.array([0.12, 0.12, 0.12, np.radians(12), np.radians(12), np.radians(30)])
    return rng.uniform(-lim, lim, size=(n, 6))


def test_round_trip_50000_poses_cold_and_warm():
    """IK then FK on 50,000 seeded poses: cold starts from neutral, warm starts from a
    pose one 1 ms step of a fast motion (0.5 m/s, 1 rad/s) away."""
    chain = Chain()
    poses = random_poses(50_000, seed=2026)
    step = np.array([5e-4, -5e-4, 5e-4, 1e-3, -1e-3, 1e-3])
    cold_it, warm_it, errors, failures, out_of_stroke = [], [], [], 0, 0
    for pose in poses:
        target = chain.positions(pose)
        if np.any(np.abs(target) > 0.3):
            out_of_stroke += 1
            continue
        got, it = chain.pose(target, cold=True)
        if got is None:
            failures += 1
            continue
        cold_it.append(it)
        errors.append(np.max(np.abs(got - pose)))
        near = chain.positions(pose + step)
        got2, it2 = chain.pose(near)
        assert got2 is not None
        warm_it.append(it2)
        errors.append(np.max(np.abs(got2 - (pose + step))))
    chain.close()
    n = len(poses) - out_of_stroke
    assert n > 45_000, "the sampled workspace should be mostly reachable"
    assert max(errors) < 1e-9
    assert max(warm_it) <= 3
    assert max(cold_it) <= 8
    assert failures / n < 1e-3


@pytest.mark.parametrize("version", [2, 3])
def test_fk_reports_failure_by_status_never_a_wrong_pose(version):
    """Unreachable actuator positions: discard with a message naming legs and values; the
    outputs keep the last good pose and the converged flag is false."""
    fk = started("ForwardKinematics", version)
    good = fk.get([f"pose.{n}" for n in POSE])
    fk.set({"actuator[1].position": 0.9, "actuator[4].position": -0.9})
    with pytest.raises(SlaveError) as err:
        fk.step(0.0, 1e-3)
    assert err.value.status == "Discard"
    assert "did not converge" in str(err.value) and "leg 1" in str(err.value)
    assert "0.9" in str(err.value)
    assert fk.get([f"pose.{n}" for n in POSE]) == good
    assert fk.get(["solver.converged"]) == [False]
    fk.close()


# ---- an independent Python model of the screw coupling (paper 000, eq. 14-18) ----------

def _rot(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _legs(pose):
    a = np.radians(BASE_DEG)
    b = np.radians(PLAT_DEG)
    A = np.stack([RA * np.cos(a), RA * np.sin(a), 0 * a], 1)
    B = np.stack([RB * np.cos(b), RB * np.sin(b), 0 * b], 1)
    gn = np.stack([-np.sin(a), np.cos(a), 0 * a], 1)
    gm = np.stack([-np.sin(b), np.cos(b), 0 * b], 1)
    R = _rot(*pose[3:])
    L = pose[:3] + [0, 0, H] + B @ R.T - A
    lengths = np.linalg.norm(L, axis=1)
    Z = L / lengths[:, None]
    xm = np.cross(Z, gm @ R.T)
    xm /= np.linalg.norm(xm, axis=1)[:, None]
    xn = np.cross(Z, gn)
    xn /= np.linalg.norm(xn, axis=1)[:, None]
    cosang = np.clip(np.sum(xm * xn, 1), -1, 1)
    sign = np.sign(np.sum(np.cross(xm, xn) * Z, 1))
    return lengths, np.where(sign == 0, 1, sign) * np.arccos(cosang)


def python_coupled_pose(target_lengths, lead):
    home_l, home_psi = _legs(np.zeros(6))

    def residual(p):
        l, psi = _legs(p)
        return l - lead / (2 * np.pi) * (psi - home_psi) - target_lengths

    return least_squares(residual, np.zeros(6), xtol=1e-15, ftol=1e-15, gtol=1e-15).x


@pytest.mark.parametrize("version", [2, 3])
def test_screw_coupling_heave_error_at_yaw_30_deg(version):
    """Actuators at the ideal lengths of yaw = 30 deg with Da = 0.02 m: the nut turns on
    the screw as the legs twist and the platform rises by about 1.6 mm (paper: 1.74 mm
    including controller effects). Checked to 1 % against the Python model above."""
    pose = np.array([0, 0, 0, 0, 0, np.radians(30)])
    chain = Chain(version, **{"screw.lead": 0.02})
    got, _ = chain.pose(chain.positions(pose))
    chain.close()
    ideal_lengths, _ = _legs(pose)
    expected = python_coupled_pose(ideal_lengths, 0.02)
    heave = got[2]
    assert 1.3e-3 < abs(heave) < 1.9e-3
    assert abs(heave - expected[2]) < 0.01 * abs(expected[2])
    yaw_error = got[5] - pose[5]
    assert abs(yaw_error - (expected[5] - pose[5])) < 0.01 * abs(expected[5] - pose[5])
    assert 0 < abs(np.degrees(yaw_error)) < 1.0  # "a small yaw error"


# ---- analytic Jacobian of common/kinematics/platform.c against central differences -----------------

class _Platform(ctypes.Structure):
    _fields_ = [("base", ctypes.c_double * 18), ("platform", ctypes.c_double * 18),
                ("gimbal_base", ctypes.c_double * 18), ("gimbal_platform", ctypes.c_double * 18),
                ("height", ctypes.c_double)]


class _Leg(ctypes.Structure):
    _fields_ = [("L", ctypes.c_double * 3), ("length", ctypes.c_double),
                ("Z", ctypes.c_double * 3), ("Xm", ctypes.c_double * 3),
                ("Xn", ctypes.c_double * 3), ("am", ctypes.c_double), ("an", ctypes.c_double),
                ("Gm", ctypes.c_double * 3), ("psi", ctypes.c_double)]


def _table_i_platform(lib):
    """(lib, the Table I Platform set up by the library's platform_setup)."""
    p = _Platform()
    D = ctypes.c_double * 6
    zeros = (ctypes.c_double * 18)()
    lib.platform_setup(ctypes.byref(p), ctypes.c_double(RA), ctypes.c_double(RB),
                       D(*np.radians(BASE_DEG)), D(*np.radians(PLAT_DEG)), ctypes.c_double(H),
                       zeros, zeros)
    return lib, p


@pytest.fixture(scope="module")
def platform_lib():
    return _table_i_platform(ctypes.CDLL(str(ROOT / "build" / "libplatform.so")))


def _legs_c(lib, p, pose):
    legs = (_Leg * 6)()
    assert lib.platform_legs(ctypes.byref(p), (ctypes.c_double * 6)(*pose), legs) == 0
    return legs, np.array([g.length for g in legs]), np.array([g.psi for g in legs])


def test_analytic_jacobian_matches_central_difference(platform_lib):
    lib, p = platform_lib
    h = 1e-6
    for pose in random_poses(30, seed=7):
        legs, _, _ = _legs_c(lib, p, pose)
        dl = (ctypes.c_double * 36)()
        dpsi = (ctypes.c_double * 36)()
        lib.platform_jacobian(ctypes.byref(p), (ctypes.c_double * 6)(*pose), legs, dl, dpsi)
        J = np.array(dl).reshape(6, 6)
        Jpsi = np.array(dpsi).reshape(6, 6)
        fd, fdpsi = np.zeros((6, 6)), np.zeros((6, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            _, lp, pp = _legs_c(lib, p, pose + e)
            _, lm, pm = _legs_c(lib, p, pose - e)
            fd[:, k] = (lp - lm) / (2 * h)
            fdpsi[:, k] = (pp - pm) / (2 * h)
        assert np.max(np.abs(J - fd)) < 1e-7 * np.max(np.abs(J))
        assert np.max(np.abs(Jpsi - fdpsi)) < 1e-7 * np.max(np.abs(Jpsi))


# ---- bad input --------------------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
def test_nan_and_inf_inputs_are_rejected_with_a_message(version):
    for value in (float("nan"), float("inf")):
        ik = started("InverseKinematics", version)
        with pytest.raises(SlaveError) as err:
            ik.set_float64(ik.refs(["pose.yaw"]), [value])
        assert "pose.yaw" in str(err.value) and "not finite" in str(err.value)
        ik.close()


@pytest.mark.parametrize("version", [2, 3])
def test_unreachable_pose_is_flagged_and_warned_not_clipped(version):
    ik = started("InverseKinematics", version)
    ik.set({"pose.z": 0.5})
    ik.step(0.0, 1e-3)
    position, ok, mask = ik.get(["leg[1].position", "in_stroke", "stroke_violations"])
    assert position > 0.3          # not clipped to the stroke
    assert not ok and mask == 0b111111
    warnings = [r.message for r in ik.log if r.status == "Warning"]
    assert any("leg 1 needs actuator position" in m and "outside its stroke" in m for m in warnings)
    ik.close()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ["InverseKinematics", "ForwardKinematics"])
@pytest.mark.parametrize("parameters, message", [
    ({"geometry.base_radius": 0.0}, "geometry.base_radius = 0 must be positive"),
    ({"geometry.platform_radius": 0.0}, "geometry.platform_radius = 0 must be positive"),
    ({f"geometry.base_joint[{i}].angle": 0.0 for i in LEGS} |
     {f"geometry.platform_joint[{i}].angle": 0.0 for i in LEGS}, "singular"),
])
def test_singular_geometry_is_an_error_at_initialisation(version, name, parameters, message):
    s = Slave.load(name, version)
    s.set_parameters(parameters)
    with pytest.raises(SlaveError) as err:
        s.initialize()
    assert message in str(err.value)
    s.close()


@pytest.mark.parametrize("version", [2, 3])
def test_pose_rates_round_trip_through_leg_velocities(version):
    """IK maps pose rates to leg velocities; FK maps the actuator velocities back."""
    ik = started("InverseKinematics", version)
    fk = started("ForwardKinematics", version)
    rng = np.random.default_rng(5)
    for k, pose in enumerate(random_poses(50, seed=9)):
        rates = rng.uniform(-1, 1, 6) * [0.2, 0.2, 0.2, 0.5, 0.5, 0.5]
        ik.set({f"pose.{n}": v for n, v in zip(POSE, pose)})
        ik.set({f"pose_rate.{n}": v for n, v in zip(POSE, rates)})
        ik.step(ik.time, 1e-3)
        fk.set({f"actuator[{i}].position": p for i, p in
                zip(LEGS, ik.get([f"leg[{i}].position" for i in LEGS]))})
        fk.set({f"actuator[{i}].velocity": v for i, v in
                zip(LEGS, ik.get([f"leg[{i}].velocity" for i in LEGS]))})
        fk.set({"solver.cold_start": True})
        fk.step(fk.time, 1e-3)
        got = np.array(fk.get([f"pose_rate.{n}" for n in POSE]))
        assert np.max(np.abs(got - rates)) < 1e-6 * np.max(np.abs(rates))
    ik.close()
    fk.close()


@pytest.mark.parametrize("version", [2, 3])
def test_outputs_read_during_initialisation_follow_the_inputs_even_with_a_warning(version):
    """Regression: a recalculation on read that returned a warning (out of stroke) used to
    leave the value uncopied, so the first output read 0."""
    ik = Slave.load("InverseKinematics", version)
    ik.enter_initialization()
    ik.set({"pose.z": 0.5})
    first, second = ik.get(["leg[1].position", "leg[2].position"])
    assert first > 0.3 and first == pytest.approx(second, abs=1e-3)
    ik.close()


# ---- the per-step fast path of platform.c and the FMI layer's block get/set -------------

class _LegGradient(ctypes.Structure):
    _fields_ = [("Z", ctypes.c_double * 3), ("mz", ctypes.c_double * 3),
                ("a", ctypes.c_double * 3), ("ma", ctypes.c_double * 3)]


class _Rotation(ctypes.Structure):
    _fields_ = [("R", ctypes.c_double * 9), ("axis", ctypes.c_double * 9)]


@pytest.fixture(scope="module")
def fresh_platform_lib(tmp_path_factory):
    """platform.c compiled from the checkout (build/libplatform.so may predate it)."""
    import subprocess
    out = tmp_path_factory.mktemp("platform") / "libplatform.so"
    src = ROOT / "components" / "common" / "kinematics" / "platform.c"
    subprocess.run(["cc", "-O2", "-std=gnu99", "-shared", "-fPIC", "-Wall", "-Wextra", "-Werror",
                    "-o", str(out), str(src), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    lib.lu6.restype = ctypes.c_bool
    return _table_i_platform(lib)


def test_one_pass_gradients_match_the_directional_jacobian(fresh_platform_lib):
    """platform_gradients + platform_jacobian_rows (the FMUs' per-step path) give the
    Jacobian of platform_jacobian, and platform_legs_at the legs of platform_legs, to
    rounding; lu6 + lu6_solve solve as solve6 does."""
    lib, p = fresh_platform_lib
    c = 0.01 / (2 * np.pi)
    rng = np.random.default_rng(3)
    for pose in random_poses(200, seed=11):
        P = (ctypes.c_double * 6)(*pose)
        legs, lengths, psi = _legs_c(lib, p, pose)
        dl, dpsi = (ctypes.c_double * 36)(), (ctypes.c_double * 36)()
        lib.platform_jacobian(ctypes.byref(p), P, legs, dl, dpsi)
        rot = _Rotation()
        lib.rotation_frame(ctypes.byref(P, 3 * 8), ctypes.byref(rot))
        fast = (_Leg * 6)()
        assert lib.platform_legs_at(ctypes.byref(p), P, ctypes.byref(rot), fast, True) == 0
        assert np.allclose([g.length for g in fast], lengths, rtol=0, atol=1e-15)
        assert np.allclose([g.psi for g in fast], psi, rtol=0, atol=1e-14)
        grad = (_LegGradient * 6)()
        lib.platform_gradients(ctypes.byref(p), ctypes.byref(rot), fast, True, grad)
        J = (ctypes.c_double * 36)()
        lib.platform_jacobian_rows(ctypes.byref(rot), grad, ctypes.c_double(c), J)
        expected = np.array(dl).reshape(6, 6) - c * np.array(dpsi).reshape(6, 6)
        J = np.array(J).reshape(6, 6)
        assert np.max(np.abs(J - expected)) < 1e-14
        b = rng.uniform(-1, 1, 6)
        A = (ctypes.c_double * 36)(*J.ravel())
        piv, x = (ctypes.c_int * 6)(), (ctypes.c_double * 6)()
        assert lib.lu6(A, piv)
        lib.lu6_solve(A, piv, (ctypes.c_double * 6)(*b), x)
        assert np.allclose(np.array(x), np.linalg.solve(J, b), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("version", [2, 3])
def test_block_get_and_set_behave_as_one_value_at_a_time(version):
    """A run of consecutive references is copied as a block: the same values as single
    reads, a non-finite value in a run refused with its name, a run crossing into a
    variable that cannot be set refused, and references out of order or mixed still work."""
    fk = started("ForwardKinematics", version)
    inputs = fk.refs([f"actuator[{i}].position" for i in LEGS] +
                     [f"actuator[{i}].velocity" for i in LEGS])
    fk.set_float64(inputs, np.linspace(0.001, 0.012, 12))
    fk.step(0.0, 1e-3)
    outputs = sorted(v.vr for v in fk.variables.values() if v.type == "Float64")
    block = fk.get_float64(outputs)
    assert block == [fk.get_float64([r])[0] for r in outputs]
    assert fk.get_float64(outputs[::-1]) == block[::-1]
    assert fk.get_float64(inputs) == list(np.linspace(0.001, 0.012, 12))
    values = np.linspace(0.001, 0.012, 12)
    values[7] = np.nan
    with pytest.raises(SlaveError) as err:
        fk.set_float64(inputs, values)
    assert "actuator[2].velocity" in str(err.value) and "not finite" in str(err.value)
    fk.close()
    fk = started("ForwardKinematics", version)
    with pytest.raises(SlaveError) as err:  # an output after the inputs: not settable
        fk.set_float64(inputs[6:] + fk.refs(["pose.x"]), [0.0] * 7)
    assert "pose.x" in str(err.value)
    fk.close()


# ---- the mechanism's own errors: joint positions, leg-length offsets, per-screw lead ---------

def _legs_built(pose, errors):
    """Lengths and twists (atan2) of the Table I platform whose joints are moved by
    `errors` ({"base_radial", "base_height", "platform_radial", "platform_height"}: six
    values each, m), at `pose`: written from the geometry, independently of platform.c."""
    e = {k: np.asarray(errors.get(k, np.zeros(6)), float)
         for k in ("base_radial", "base_height", "platform_radial", "platform_height")}
    a, b = np.radians(BASE_DEG), np.radians(PLAT_DEG)
    A = np.stack([(RA + e["base_radial"]) * np.cos(a), (RA + e["base_radial"]) * np.sin(a),
                  e["base_height"]], 1)
    B = np.stack([(RB + e["platform_radial"]) * np.cos(b), (RB + e["platform_radial"]) * np.sin(b),
                  e["platform_height"]], 1)
    gn = np.stack([-np.sin(a), np.cos(a), 0 * a], 1)
    R = _rot(*pose[3:])
    gm = np.stack([-np.sin(b), np.cos(b), 0 * b], 1) @ R.T
    L = pose[:3] + [0, 0, H] + B @ R.T - A
    lengths = np.linalg.norm(L, axis=1)
    Z = L / lengths[:, None]
    xm, xn = np.cross(Z, gm), np.cross(Z, gn)
    psi = np.arctan2(np.sum(np.cross(xm, xn) * Z, 1), np.sum(xm * xn, 1))
    return lengths, psi


def python_built_pose(q, lead=0.0, lead_error=np.zeros(6), offset=np.zeros(6), errors=None):
    """The pose of the built mechanism at actuator travels q: legs homed to the nominal
    lengths (and twists), l_i = l_i,home + q_i + offset_i + (Da + lead_error_i) / 2pi
    (psi_i - psi_i,home), on the geometry with the joint errors."""
    home_l, home_psi = _legs_built(np.zeros(6), {})
    c = (lead + np.asarray(lead_error)) / (2 * np.pi)

    def residual(p):
        l, psi = _legs_built(p, errors or {})
        return l - c * (psi - home_psi) - home_l - offset - q

    return least_squares(residual, np.zeros(6), xtol=1e-15, ftol=1e-15, gtol=1e-15).x


def _fk_pose(version, q, parameters):
    fk = started("ForwardKinematics", version, **parameters)
    try:
        fk.set_float64(fk.refs([f"actuator[{i}].position" for i in LEGS]), q)
        fk.set({"solver.cold_start": True})
        fk.step(0.0, 1e-3)
        return np.array(fk.get_float64(fk.refs([f"pose.{n}" for n in POSE])))
    finally:
        fk.close()


def _joint(kind, joint, value):
    v = np.zeros(6)
    v[joint - 1] = value
    return {kind: v}


# (parameter, value, its kind in the Python model, the joint or leg)
MECHANISM_ERRORS = [
    ("geometry.base_joint[2].radial_error", 3e-3, "base_radial", 2),
    ("geometry.base_joint[5].height_error", -2e-3, "base_height", 5),
    ("geometry.platform_joint[3].radial_error", -3e-3, "platform_radial", 3),
    ("geometry.platform_joint[4].height_error", 2e-3, "platform_height", 4),
    ("leg[6].length_offset", 1e-3, "offset", 6),
    ("leg[1].screw_lead_error", 1e-3, "lead_error", 1),
]


def _python_case(kind, joint, value, q):
    v = _joint(kind, joint, value)
    if kind == "offset":
        return python_built_pose(q, 0.02, offset=v[kind])
    if kind == "lead_error":
        return python_built_pose(q, 0.02, lead_error=v[kind])
    return python_built_pose(q, 0.02, errors=v)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name, value, kind, joint", MECHANISM_ERRORS)
def test_mechanism_errors_move_the_pose_as_the_perturbed_geometry_says(version, name, value, kind, joint):
    """Each mechanism error of ForwardKinematics (with Da = 0.02 m) gives the pose an
    independent solve of the built mechanism gives, to 1e-9; the error moves the pose by
    far more than that, and the same error on the next joint or with the opposite sign
    would be told apart."""
    pose = np.array([0.03, -0.02, 0.04, np.radians(3), np.radians(-2), np.radians(10)])
    home_l, _ = _legs_built(np.zeros(6), {})
    q = _legs_built(pose, {})[0] - home_l
    got = _fk_pose(version, q, {"screw.lead": 0.02, name: value})
    nominal = _fk_pose(version, q, {"screw.lead": 0.02})
    expected = _python_case(kind, joint, value, q)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert np.max(np.abs(got - nominal)) > 2e-5
    wrong_joint = _python_case(kind, joint % 6 + 1, value, q)
    wrong_sign = _python_case(kind, joint, -value, q)
    assert np.max(np.abs(got - wrong_joint)) > 1e-6 and np.max(np.abs(got - wrong_sign)) > 1e-5


def test_a_raised_platform_joint_lowers_the_home_pose_by_its_leg_share():
    """At q = 0 a platform joint raised by dz lowers the platform: to first order its leg
    (axis Z_i) constrains Z_i . (dpose-point + dz e_z) = 0, i.e. the pose solves
    J dpose = -dz Z_i,z e_i with J = d|L|/dpose of the nominal platform at neutral."""
    dz, joint = 1e-5, 4
    got = _fk_pose(2, np.zeros(6), {f"geometry.platform_joint[{joint}].height_error": dz})
    eps = 1e-7
    J = np.array([(_legs_built(eps * np.eye(6)[k], {})[0] - _legs_built(-eps * np.eye(6)[k], {})[0])
                  / (2 * eps) for k in range(6)]).T
    L0 = _legs_built(np.zeros(6), {})[0]
    zz = H / L0[joint - 1]   # Z_i,z at neutral (the joint planes are H apart)
    rhs = np.zeros(6)
    rhs[joint - 1] = -dz * zz
    first_order = np.linalg.solve(J, rhs)
    assert got[2] < 0 and np.all(np.isfinite(got))
    # the rest is of second order in dz: a relative 1e-4 at dz = 1e-5 m
    np.testing.assert_allclose(got, first_order, rtol=0, atol=1e-4 * np.max(np.abs(first_order)))
