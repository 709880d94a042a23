"""Synthetic EMPS bench records: the force-driven axis with undeclared effects, recorded like the bench.

:func:`emps_record` runs the axis of systems/emps under the cascade law, driven by a
reference of smooth point-to-point moves with rests (:func:`reference_trajectory`), with
effects of its library on, and records it like the bench: the reference ``qg``, the motor
encoder ``qm`` and the control voltage ``vir`` (:data:`EMPS_CHANNELS`). It runs on the
numpy EMPS simulator (fast) or through the co-simulation master (every ActuatorServo
effect, backlash and dead zone included). The generic maker is
:func:`stewartsim.diagnosis.synthetic.generate`.

SI inside; the files carry the units a user would see.

Example
-------
>>> rec = emps_record({"coulomb": 20.0}, duration=3.0, seed=1)
>>> sorted(rec.columns), rec.truth
(['qg', 'qm', 'vir'], {'coulomb': (20.0,)})
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from stewartsim.diagnosis.effects import EffectLibrary, library_for_system
from stewartsim.diagnosis.simulator import FmuSimulator
from stewartsim.diagnosis.synthetic import Channel, Excitation, SensorNoise, SyntheticRecord, generate
from stewartsim.errors import InputError
from stewartsim.paths import SYSTEMS
from stewartsim.studies.emps.diagnosis import EmpsNumpySimulator
from stewartsim.studies.emps.model import GTAU, KP, KV, V_MAX, EmpsParameters

__all__ = ["EMPS_NOMINAL", "EMPS_INPUTS", "EMPS_CHANNELS", "reference_trajectory", "emps_record"]


#: The nominal EMPS axis of the synthetic records: M and Fv of the symmetric IDIM-LS fit.
EMPS_NOMINAL = EmpsParameters.symmetric(M=95.1163, Fv=203.3735)

#: The reference, as the bench logs it (no noise: it is the controller's own number).
EMPS_INPUTS = (Channel("qg", "controller.setpoint[1]", "m"),)

#: What the EMPS bench records: the motor encoder (0.05 um counts, as in DATA_EMPS) and the
#: control voltage (3 mV of noise, the level the logged vir shows at sample scale).
EMPS_CHANNELS = (
    Channel("qm", "servo.actuator[1].position", "m", SensorNoise(sigma=2e-8, resolution=5e-8)),
    Channel("vir", "controller.command[1].drive", "V", SensorNoise(sigma=3e-3, resolution=1e-4)),
)


def reference_trajectory(duration: float = 8.0, dt: float = 1e-3, *, seed: int = 0, stroke: float = 0.2,
                         speed: tuple[float, float] = (0.03, 0.15), rest_time: tuple[float, float] = (0.1, 0.3),
                         move_time: tuple[float, float] = (0.4, 1.0), start: float = 0.04) -> np.ndarray:
    """A reference like the EMPS excitation: smooth point-to-point moves and rests, both directions.

    Each move goes from the present position to a random target along
    ``x0 + (x1 - x0) (1 - cos(pi s)) / 2`` (continuous velocity) at a random mean speed,
    then rests; targets alternate between ``[0.2, 0.45] stroke`` and ``[0.55, 0.8] stroke``
    so every move reverses the direction, and a few seconds of record hold fast and slow
    moves alike (a time split leaves both parts informative). With the defaults the EMPS
    axis needs at most about 4 V of its 10 V (the bench record peaks at 4.3 V).

    Parameters
    ----------
    duration : float, s
    dt : float, s
    seed : int
    stroke : float, m
    speed : (float, float), m/s
        Range of the mean speed of a move (its peak is pi/2 times more).
    rest_time : (float, float), s
    move_time : (float, float), s
        Shortest and longest move (they bound the speed drawn).
    start : float, m

    Returns
    -------
    ndarray, shape (round(duration / dt),), m
    """
    if not duration > 0 or not dt > 0:
        raise InputError(f"duration and dt must be > 0, got duration = {duration!r}, dt = {dt!r}")
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    q = np.empty(n)
    x, side = float(start), 1
    k = min(n, int(round(rng.uniform(*rest_time) / dt)))
    q[:k] = x
    while k < n:
        lo, hi = (0.55 * stroke, 0.8 * stroke) if side > 0 else (0.2 * stroke, 0.45 * stroke)
        target = float(rng.uniform(lo, hi))
        side = -side
        t_move = float(np.clip(abs(target - x) / rng.uniform(*speed), *move_time))
        m = max(2, int(round(t_move / dt)))
        s = np.arange(1, m + 1) / m
        seg = x + (target - x) * 0.5 * (1.0 - np.cos(np.pi * s))
        take = min(m, n - k)
        q[k:k + take] = seg[:take]
        k += take
        x = target
        take = min(int(round(rng.uniform(*rest_time) / dt)), n - k)
        q[k:k + take] = x
        k += take
    return q



def emps_record(effects: Mapping[str, object], *, duration: float = 8.0, dt: float = 1e-3, seed: int = 0,
                noise: bool = True, nominal: EmpsParameters = EMPS_NOMINAL, backend: str = "numpy",
                library: EffectLibrary | None = None, disturbance=None, reference: np.ndarray | None = None,
                delay_samples: int = 0, excitations: Sequence[Excitation] = ()) -> SyntheticRecord:
    """A synthetic EMPS bench record with `effects` on (see the module docstring).

    Parameters
    ----------
    effects : mapping of str -> float
        Effects of the EMPS library (``systems/emps/effects.toml``) and their magnitudes, SI.
    duration, dt : float, s
    seed : int
        Of the reference and of the noise.
    noise : bool
    nominal : EmpsParameters
        The axis without the effects (for the numpy backend; the FMU backend uses the
        system's parameters with ``servo.axis.mass`` and ``servo.axis.viscous`` set from it).
    backend : {"numpy", "fmu"}
        "fmu" runs systems/emps through the co-simulation master (every ActuatorServo
        effect); "numpy" the exact EMPS simulator (no backlash, no dead zone).
    library : EffectLibrary, optional
        Default the EMPS system's.
    disturbance : callable, optional
        See :func:`generate`; :func:`reference_ripple` is one.
    reference : ndarray, optional
        The reference qg, m; default :func:`reference_trajectory`.
    delay_samples : int
        Base output delay of the numpy simulator (0: as the master does).
    excitations : sequence of Excitation
        Recorded columns the MAP does not name that also enter the loop at an additive input
        (``controller.disturbance[1].drive``, V, or ``servo.disturbance[1].force``, N): input
        paths (fmu backend only).
    """
    lib = library or library_for_system(SYSTEMS / "emps")
    qg = reference_trajectory(duration, dt, seed=seed) if reference is None else np.asarray(reference, dtype=float)
    time = dt * np.arange(qg.size)
    q0 = float(qg[0])
    if excitations and backend != "fmu":
        raise InputError(f"excitations need the fmu backend (the additive inputs are the FMUs'), got {backend!r}")
    if backend == "numpy":
        def make(inp):
            return EmpsNumpySimulator(inp["controller.setpoint[1]"], nominal, dt=dt, kp=KP, kv=KV, gtau=GTAU,
                                      v_max=V_MAX, delay_samples=delay_samples, q0=q0)
        base = None
    elif backend == "fmu":
        outs = [c.variable for c in EMPS_CHANNELS] + ["servo.actuator[1].velocity"]

        def make(inp):
            return FmuSimulator(SYSTEMS / "emps", inp, outs, time=time,
                                parameters={"servo.axis[1].start_position": q0})
        base = {"servo.axis.mass": nominal.M, "servo.axis.viscous": 0.5 * (nominal.Fv_pos + nominal.Fv_neg)}
        if nominal.Fc_pos or nominal.Fc_neg or nominal.offset:
            base.update({"servo.coulomb[1].positive": nominal.Fc_pos, "servo.coulomb[1].negative": nominal.Fc_neg,
                         "servo.offset[1].force": nominal.offset})
    else:
        raise InputError(f"backend must be 'numpy' or 'fmu', got {backend!r}")
    return generate(make, lib, effects, time=time, inputs={"controller.setpoint[1]": qg},
                    input_channels=EMPS_INPUTS, output_channels=EMPS_CHANNELS, seed=seed, noise=noise, base=base,
                    disturbance=disturbance, excitations=excitations,
                    description=f"synthetic EMPS record, {backend} backend, effects "
                                f"{', '.join(f'{k} = {v}' for k, v in effects.items()) or 'none'}, seed {seed}")
