"""Tank Simulator records with effects no FMU parameter expresses: a periodic encoder error, a raised base joint.

The data-driven step of the diagnosis (:mod:`stewartsim.diagnosis.terms`) is tested on these
effects because no candidate of any library can name them:

* :func:`periodic_encoder_error`: the logged encoder of one leg reads the actuator position
  plus ``amplitude sin(2 pi x / period + phase)`` (a scale grating or screw-pitch error of a
  measuring encoder the servo does not close its loop on: the loop and the tracker are
  unaffected, only the log is wrong);
* :func:`base_joint_height_error`: the base joint of one leg sits ``dh`` higher than the
  geometry says (the FMUs have one base radius and per-joint angles, no per-joint height).
  The servos still hold the commanded leg lengths, so the encoders see nothing; the
  platform, and so the tracker, sits where the true geometry puts it: the pose solving
  ``L_true(pose) = L`` for the legs' lengths ``L``, found by Newton's method from the
  model's pose (this module's own kinematics, written from components/common/kinematics,
  used only for the difference true - nominal).

:func:`hidden_record` draws both magnitudes from a seeded generator within ranges and
returns a :class:`~stewartsim.diagnosis.synthetic.SyntheticRecord` whose ``truth`` names
them (``"periodic_encoder_error"``: leg, period, amplitude, phase; ``"base_joint_height"``:
leg, dh).

SI inside; the files carry mm and deg as :data:`~stewartsim.studies.tank.synthetic.TANK_CHANNELS` say.
"""

from __future__ import annotations

import math

import numpy as np

from stewartsim.data.measurements import UNITS
from stewartsim.diagnosis.synthetic import SyntheticRecord
from stewartsim.studies.tank.synthetic import TANK_CHANNELS, tank_record

__all__ = ["PERIOD_RANGE", "AMPLITUDE_RANGE", "HEIGHT_RANGE", "leg_lengths", "periodic_encoder_error",
           "base_joint_height_error", "hidden_record"]

_POSE = ("x", "y", "z", "roll", "pitch", "yaw")
#: period of the encoder error drawn by :func:`hidden_record`, m
PERIOD_RANGE = (0.006, 0.015)
#: its amplitude, m
AMPLITUDE_RANGE = (15e-6, 40e-6)
#: the base joint's height error, m (either sign)
HEIGHT_RANGE = (1e-3, 3e-3)


def _rotation(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll) for arrays of angles, shape (n, 3, 3)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
                     np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
                     np.stack([-sp, cp * sr, cp * cr], -1)], -2)


def _geometry(values) -> dict:
    """Base and platform joints (6, 3) and the neutral height from the FK's parameter values."""
    a = np.array([values[f"geometry.base_joint[{i}].angle"] for i in range(1, 7)])
    b = np.array([values[f"geometry.platform_joint[{i}].angle"] for i in range(1, 7)])
    ra, rb = values["geometry.base_radius"], values["geometry.platform_radius"]
    return {"base": np.column_stack([ra * np.cos(a), ra * np.sin(a), np.zeros(6)]),
            "platform": np.column_stack([rb * np.cos(b), rb * np.sin(b), np.zeros(6)]),
            "height": float(values["geometry.neutral_height"])}


def leg_lengths(pose: np.ndarray, geometry: dict, base_shift: np.ndarray | None = None) -> np.ndarray:
    """Leg lengths (n, 6) of poses (n, 6) [x, y, z, roll, pitch, yaw]; `base_shift` (6, 3) moves the base joints."""
    pose = np.atleast_2d(pose)
    R = _rotation(pose[:, 3], pose[:, 4], pose[:, 5])
    origin = pose[:, :3] + np.array([0.0, 0.0, geometry["height"]])
    base = geometry["base"] + (0.0 if base_shift is None else base_shift)
    legs = origin[:, None, :] + np.einsum("nij,kj->nki", R, geometry["platform"]) - base[None]
    return np.linalg.norm(legs, axis=-1)


def _fk_values() -> dict:
    from stewartsim.diagnosis.simulator import FmuSimulator
    from stewartsim.paths import SYSTEMS

    sim = FmuSimulator(SYSTEMS / "tank_measured", {}, ["fk.pose.x"], time=1e-3 * np.arange(2))
    names = ["geometry.base_radius", "geometry.platform_radius", "geometry.neutral_height"]
    names += [f"geometry.{j}_joint[{i}].angle" for j in ("base", "platform") for i in range(1, 7)]
    return {n: sim.nominal(f"fk.{n}") for n in names}


def base_joint_height_error(pose: np.ndarray, leg: int, dh: float, geometry: dict, iterations: int = 6) -> np.ndarray:
    """The true pose (n, 6) of a mechanism whose base joint `leg` (1-6) sits `dh` higher, at the legs' lengths of `pose`.

    `pose` (n, 6) is where the nominal geometry puts the platform for the legs' lengths;
    the answer solves ``L_true(p) = L_nominal(pose)`` by Newton's method (a numerical
    Jacobian; a few iterations reach 1e-12 m for a joint error of millimetres).
    """
    shift = np.zeros((6, 3))
    shift[leg - 1, 2] = dh
    target = leg_lengths(pose, geometry)
    p = np.array(pose, dtype=float)
    eps = 1e-7
    for _ in range(iterations):
        f = leg_lengths(p, geometry, shift) - target
        J = np.empty((p.shape[0], 6, 6))
        for j in range(6):
            dp = p.copy()
            dp[:, j] += eps
            J[:, :, j] = (leg_lengths(dp, geometry, shift) - target - f) / eps
        p -= np.linalg.solve(J, f[..., None])[..., 0]
    return p


def periodic_encoder_error(position: np.ndarray, period: float, amplitude: float, phase: float) -> np.ndarray:
    """``amplitude sin(2 pi position / period + phase)``, the error a periodic encoder adds to its reading, m."""
    return amplitude * np.sin(2.0 * np.pi * np.asarray(position) / period + phase)


def _channel(variable: str):
    return next(c for c in TANK_CHANNELS["outputs"] if c.variable == variable)


def hidden_record(*, periodic: bool = True, geometric: bool = True, seed: int = 0, duration: float = 4.0,
                  excitation=None, periodic_leg: int | None = None, geometric_leg: int | None = None,
                  period: float | None = None, amplitude: float | None = None, dh: float | None = None,
                  noise: bool = True) -> SyntheticRecord:
    """A tank record (:func:`~stewartsim.studies.tank.synthetic.tank_record`, no library effect) with hidden effects.

    Magnitudes not given are drawn from ``numpy.random.default_rng(seed)`` within
    :data:`PERIOD_RANGE`, :data:`AMPLITUDE_RANGE` and :data:`HEIGHT_RANGE` (the sign of
    ``dh`` too), the legs uniformly (the geometric one differs from the periodic one).
    The sensor noise of :data:`TANK_CHANNELS` is applied after the hidden effects.
    """
    rng = np.random.default_rng(seed)
    rec = tank_record({}, duration=duration, seed=seed, noise=False, excitation=excitation)
    truth = {}
    legs = rng.permutation(6) + 1
    clean = {k: np.array(v) for k, v in rec.clean.items()}
    if periodic:
        leg = int(periodic_leg or legs[0])
        p = float(period if period is not None else rng.uniform(*PERIOD_RANGE))
        a = float(amplitude if amplitude is not None else rng.uniform(*AMPLITUDE_RANGE))
        ph = float(rng.uniform(0.0, 2.0 * math.pi))
        var = f"servo.actuator[{leg}].position"
        clean[var] = clean[var] + periodic_encoder_error(clean[var], p, a, ph)
        truth["periodic_encoder_error"] = (leg, p, a, ph)
    if geometric:
        leg = int(geometric_leg or (legs[1] if legs[1] != truth.get("periodic_encoder_error", (0,))[0] else legs[2]))
        h = float(dh if dh is not None else rng.choice([-1.0, 1.0]) * rng.uniform(*HEIGHT_RANGE))
        pose = np.column_stack([clean[f"fk.pose.{a}"] for a in _POSE])
        true = base_joint_height_error(pose, leg, h, _geometry(_fk_values()))
        for j, a in enumerate(_POSE):
            clean[f"fk.pose.{a}"] = true[:, j]
        truth["base_joint_height"] = (leg, h)
    noise_rng = np.random.default_rng(seed + 7919)
    columns = dict(rec.columns)
    for c in rec.outputs:
        y = clean[c.variable]
        if noise:
            y = _channel(c.variable).noise.apply(y, noise_rng)
        columns[c.column] = y / UNITS[c.unit][1]
    words = ", ".join(f"{k} = {list(np.round(v, 9))}" for k, v in truth.items()) or "no hidden effect"
    return SyntheticRecord(time=rec.time, columns=columns, inputs=rec.inputs, outputs=rec.outputs, truth=truth,
                           overrides={}, clean=clean, seed=seed,
                           description=f"synthetic Tank Simulator record with effects no FMU parameter "
                                       f"expresses ({words}), seed {seed}")
