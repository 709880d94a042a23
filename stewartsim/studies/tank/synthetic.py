"""Synthetic Tank Simulator records: the closed loop of paper 000 with undeclared effects, recorded like a test rig.

:func:`tank_record` takes the command from systems/tank_simulator's trajectory (the paper's
yaw sine, or a richer :data:`MULTI_AXIS` motion), replays it through systems/tank_measured
(the same loop fed the command from outside) with effects of its library on, and records
what a rig measures (:data:`TANK_CHANNELS`): the commanded pose, the six actuator encoders
and the platform pose from an external tracker. The generic maker is
:func:`stewartsim.diagnosis.synthetic.generate`.

SI inside; the files carry mm and deg, said in the header.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from stewartsim.diagnosis.effects import EffectLibrary, library_for_system
from stewartsim.diagnosis.simulator import FmuSimulator
from stewartsim.diagnosis.synthetic import Channel, Excitation, SensorNoise, SyntheticRecord, generate
from stewartsim.paths import SYSTEMS

__all__ = ["TANK_CHANNELS", "MULTI_AXIS", "tank_record"]


_POSE = ("x", "y", "z", "roll", "pitch", "yaw")

#: What a Tank Simulator test rig records: the commanded pose (the trajectory generator's own
#: numbers), the six actuator encoders (1 um counts) and the platform pose from an external
#: optical tracker (0.05 mm and 0.01 deg of noise, 0.01 mm / 0.001 deg resolution).
TANK_CHANNELS = {
    "inputs": tuple(Channel(f"cmd_{a}", f"ik.pose.{a}", "mm" if a in "xyz" else "deg",
                            drives=(f"compensator.pose.{a}",)) for a in _POSE),
    "outputs": tuple(Channel(f"enc{i}", f"servo.actuator[{i}].position", "mm",
                             SensorNoise(sigma=0.0, resolution=1e-6)) for i in range(1, 7))
    + tuple(Channel(f"tracker_{a}", f"fk.pose.{a}", "mm" if a in "xyz" else "deg",
                    SensorNoise(sigma=5e-5, resolution=1e-5) if a in "xyz"
                    else SensorNoise(sigma=math.radians(0.01), resolution=math.radians(0.001)))
            for a in _POSE),
}



#: a multi-axis excitation for tank_record: the paper's yaw sine plus heave, roll and pitch at
#: other frequencies, so that pose-dependent effects (joint position errors) separate
MULTI_AXIS = {"trajectory.z.amplitude": 0.05, "trajectory.z.frequency": 0.37,
              "trajectory.roll.amplitude": 0.12, "trajectory.roll.frequency": 0.23,
              "trajectory.pitch.amplitude": 0.12, "trajectory.pitch.frequency": 0.31,
              "trajectory.pitch.phase": 1.0}


def tank_record(effects: Mapping[str, object], *, duration: float = 4.0, seed: int = 0, noise: bool = True,
                base: Mapping[str, float] | None = None, library: EffectLibrary | None = None,
                system: str | Path | None = None,
                excitation: Mapping[str, float] | None = None,
                excitations: Sequence[Excitation] = ()) -> SyntheticRecord:
    """A synthetic Tank Simulator record with `effects` on, through the co-simulation master.

    The command is the trajectory of `system` (systems/tank_simulator: the yaw sine of paper
    000); the rig is systems/tank_measured, the same loop fed that command from outside, with
    `effects` on; recorded are the commanded pose (the trajectory FMU's outputs), the six encoders and
    the tracker pose (:data:`TANK_CHANNELS`). The MAP binds the commanded pose to the
    inputs of the kinematics (``ik.pose.*`` and ``compensator.pose.*``) of
    systems/tank_measured, the same loop without its trajectory component.

    Parameters
    ----------
    effects : mapping of str -> float or sequence
        Effects of the tank library and their magnitudes (e.g. ``{"screw_lead": 0.02}``).
    duration : float, s
    base : mapping, optional
        Truth before the effects, as overrides of systems/tank_measured (default none: its
        nominal model knows no screw coupling, Da = 0, so ``screw_lead`` puts it into the
        mechanism, the paper's own story).
    library : EffectLibrary, optional
        Default :func:`stewartsim.diagnosis.effects.library_for_system` of the system.
    system : str or Path, optional
        Where the command comes from; default systems/tank_simulator.
    excitation : mapping, optional
        Parameter overrides of the command source (e.g. ``{"trajectory.roll.amplitude": 0.1}``)
        for a richer motion than the paper's yaw sine: effects that only a multi-axis motion
        tells apart (the joint position errors) need one. Use :data:`MULTI_AXIS`.
    excitations : sequence of Excitation
        Recorded columns the MAP does not name that also enter the loop at an additive input
        (e.g. ``servo.disturbance[3].force``, N, a force on leg 3): input paths.
    """
    # the command: the paper's yaw sine as systems/tank_simulator's trajectory gives it
    ins, outs = TANK_CHANNELS["inputs"], TANK_CHANNELS["outputs"]
    h = 1e-3
    time = h * np.arange(int(round(duration / h)))
    cmd_vars = [f"trajectory.pose.{a}" for a in _POSE]
    source = Path(system) if system else SYSTEMS / "tank_simulator"
    command = FmuSimulator(source, {}, cmd_vars, time=time,
                           parameters=dict(excitation or {})).simulate({})
    # the rig: the same loop fed that command from outside (systems/tank_measured), so the
    # record is replayed by the diagnosis exactly as it was made
    rig = SYSTEMS / "tank_measured"
    lib = library or library_for_system(rig)
    drive = {}
    for c, var in zip(ins, cmd_vars):
        for target in (c.variable, *c.drives):
            drive[target] = np.asarray(command[var], dtype=float)

    def make(inp):
        return FmuSimulator(rig, inp, [c.variable for c in outs], time=time)

    base = {} if base is None else dict(base)
    rec = generate(make, lib, effects, time=time, inputs=drive, input_channels=ins, output_channels=outs,
                   seed=seed, noise=noise, base=base, excitations=excitations,
                   description=f"synthetic Tank Simulator record, effects "
                               f"{', '.join(f'{k} = {v}' for k, v in effects.items()) or 'none'}, seed {seed}")
    return rec
