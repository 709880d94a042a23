"""Co-simulation runs of a tuned leg: steps, sines and the system's own trajectory, at the loop's samples.

Each run is an :class:`~stewartsim.master.execution.Execution` of the whole system with a
gain set (and, for "limits off", the system's limits opened): a fresh one, or within
:func:`reuse_executions` (what :func:`~stewartsim.tuning.pipeline.tune_system` runs in)
one kept per system, recorded variables and scenario inputs and
:meth:`~stewartsim.master.execution.Execution.reset` with the run's parameters and stop
time (the bits of fresh FMU instances, without instantiating them again). It drives the
leg's setpoint and records it at the controller's samples as a :class:`Run`. The setpoint
is driven by a :class:`~stewartsim.master.scenario.Scenario` when no connection feeds it,
else through the system's Trajectory as a heave (``z``) offset or sine scaled so that the
leg's setpoint moves by the wanted amplitude (:func:`heave_map`); the whole chain (inverse
kinematics, screw-coupling compensation, mechanism) runs as the system has it.

Under Gauss-Seidel the controller's sample at ``t_k`` receives the setpoint at ``t_(k+1)``
(its upstream is stepped first and sampled at the end of the step), so the setpoint of
sample k is the one recorded at ``t_(k+1)``; every run uses that alignment, which is the
one of the linear model (``r_k`` acts on ``[t_k, t_(k+1))``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from stewartsim.errors import InputError
from stewartsim.master.execution import Execution
from stewartsim.master.observer import Recorder
from stewartsim.master.scenario import Scenario, SwappedScenario
from stewartsim.system.ssp import load_system
from stewartsim.tuning.loops import LoopModel
from stewartsim.tuning.system import LoopSetup

__all__ = ["Run", "reuse_executions", "simulate_step", "simulate_sine", "simulate_trajectory", "heave_map",
           "discrete_position", "command_as_position"]

_DOFS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class Run:
    """One co-simulation run of the leg, at the loop's samples (time 0: the signal enters the loop).

    Attributes
    ----------
    signal : str
        "step", "large step", "sine" or "trajectory".
    limits : {"on", "off"}
    time : ndarray, shape (n,), s
    setpoint : ndarray, shape (n,) or (n, 6), m
        The setpoint the controller's sample k used (recorded at ``t_(k+1)``).
    position, velocity : ndarray, m and m/s
        The servo's output at ``t_k``.
    command : ndarray, shape (n,)
        The command applied over ``[t_k, t_(k+1))`` (V or m).
    limited : ndarray of bool, shape (n,)
        A limit acted at sample k: the shaper limited, the drive saturated, or the servo's
        velocity reference exceeded its limit (checked at the samples).
    setpoint_before : float or ndarray, shape (6,), m
        The setpoint at initialisation (the system's state before time 0).
    command_before : float
        The command at initialisation.
    metadata : dict
        :meth:`Execution.metadata` of the run (parameters, FMU checksums).
    """

    signal: str
    limits: str
    time: np.ndarray
    setpoint: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    command: np.ndarray
    limited: np.ndarray
    setpoint_before: Any = 0.0
    command_before: float = 0.0
    metadata: dict = field(default_factory=dict, repr=False)

    def predicted_position(self, design) -> np.ndarray:
        """The linear model's position driven by this run's setpoint, from this run's initial state, m."""
        r = self.setpoint - self.setpoint_before
        return self.position[0] + discrete_position(design.discrete(1), r)


def discrete_position(model: LoopModel, u: np.ndarray) -> np.ndarray:
    """Position of a discrete loop model from rest for setpoint samples ``u``, shape (n,) or (n, m), m."""
    a, b = np.asarray(model.closed.A), np.asarray(model.closed.B)[:, 0]
    c, d = np.asarray(model.closed.C)[0], float(np.asarray(model.closed.D)[0, 0])
    u2 = u.reshape(len(u), -1)
    x = np.zeros((a.shape[0], u2.shape[1]))
    y = np.empty_like(u2, dtype=float)
    for k in range(len(u2)):
        y[k] = c @ x + d * u2[k]
        x = a @ x + np.outer(b, u2[k])
    return y.reshape(u.shape)


def command_as_position(run: Run) -> Run:
    """The run with the position command as the position: the command applied over
    ``[t_k, t_(k+1))`` is the position at ``t_(k+1)``, an ideal servo one hold late."""
    y = np.concatenate([[run.command_before], run.command[:-1]])
    return dataclasses.replace(run, position=y, velocity=np.zeros_like(y))


def _smoothstep(t: np.ndarray, duration: float) -> np.ndarray:
    tau = np.clip(t / duration, 0.0, 1.0) if duration > 0 else np.ones_like(t)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


#: the kept executions while :func:`reuse_executions` is on: key -> (Execution, Recorder, SwappedScenario)
_KEPT: dict | None = None


@contextlib.contextmanager
def reuse_executions():
    """Within it, runs of the same system, recorded variables and scenario inputs reuse one execution.

    The execution is set up by the first such run and reset (``fmi2Reset`` / ``fmi3Reset``,
    the system's parameters with the run's overrides, the run's stop time and scenario) for
    each later one: the same results as fresh instances without instantiating the FMUs
    again. A run that fails closes its execution (the next one builds a new one); every
    kept execution is closed on leaving. Nested uses share the outer one's.

    Example
    -------
    >>> with reuse_executions():                     # doctest: +SKIP
    ...     a = simulate_step(setup, design, 1e-3, "on", 0.5)
    ...     b = simulate_step(setup, design, 2e-3, "on", 0.5)   # the same FMU instances
    """
    global _KEPT
    if _KEPT is not None:
        yield
        return
    _KEPT = {}
    try:
        yield
    finally:
        kept, _KEPT = _KEPT, None
        for ex, _, _ in kept.values():
            ex.close()


def _kept_execution(setup: LoopSetup, stop: float, record: list[str], scenario: Scenario | None):
    """``(key, execution, recorder)`` kept for this system, record and scenario inputs, set up and
    with `scenario`'s samples (the caller resets it with the run's parameters)."""
    key = (str(setup.origin), tuple(record), None if scenario is None else tuple(scenario.variables))
    if key not in _KEPT:
        ex = Execution(load_system(setup.origin))
        swapped = SwappedScenario(scenario) if scenario is not None else None
        try:
            if swapped is not None:
                ex.set_scenario(swapped.scenario)
            rec = ex.add_observer(Recorder(record))
            ex.setup(stop_time=stop)
        except BaseException:
            ex.close()
            raise
        _KEPT[key] = (ex, rec, swapped)
    ex, rec, swapped = _KEPT[key]
    if swapped is not None:
        swapped.use(scenario)
    return key, ex, rec


def _execute(setup: LoopSetup, parameters: Mapping[str, Any], stop: float, record: list[str],
             scenario: Scenario | None = None) -> tuple[dict[str, np.ndarray], dict]:
    if _KEPT is None:
        system = load_system(setup.origin)
        ex = Execution(system, parameters=dict(parameters))
        try:
            if scenario is not None:
                ex.set_scenario(scenario)
            rec = ex.add_observer(Recorder(record))
            ex.setup(stop_time=stop)
            ex.run(stop)
            meta = ex.metadata()
        finally:
            ex.close()
        return {n: np.array(rec[n]) for n in rec.names}, meta
    key, ex, rec = _kept_execution(setup, stop, record, scenario)
    try:
        ex.reset(dict(parameters), stop_time=stop)
        ex.run(stop)
        meta = ex.metadata()
    except BaseException:
        ex.close()
        del _KEPT[key]
        raise
    return {n: np.array(rec[n]) for n in rec.names}, meta


def _grid_stop(setup: LoopSetup, duration: float) -> float:
    return math.ceil(duration / setup.step_size - 1e-9) * setup.step_size


def _trajectory_zero(setup: LoopSetup) -> dict[str, float]:
    t = setup.trajectory
    out = {f"{t}.{dof}.{p}": 0.0 for dof in _DOFS for p in ("offset", "amplitude", "frequency", "phase")}
    out[f"{t}.ramp.duration"] = 0.0
    return out


def heave_map(setup: LoopSetup, largest: float, samples: int = 400) -> Callable[[float], float]:
    """``amplitude -> heave`` (m): the heave offset of the Trajectory that moves the leg's setpoint
    by ``amplitude`` (up to ``largest``, m), from one run that ramps the heave in over ``samples`` steps.

    Raises
    ------
    InputError
        The leg's setpoint does not grow steadily with the heave.
    """
    tr, z = setup.trajectory, f"{setup.trajectory}.pose.z"
    top = 2.0 * largest
    for _ in range(6):
        p = _trajectory_zero(setup)
        p.update({f"{tr}.z.offset": top, f"{tr}.ramp.duration": samples * setup.step_size})
        rec, _ = _execute(setup, p, samples * setup.step_size, [setup.setpoint, z])
        leg, heave = rec[setup.setpoint] - rec[setup.setpoint][0], rec[z]
        if leg[-1] < 0:  # the leg shortens as the platform rises: heave down
            top, leg = -top, -leg
            continue
        if leg[-1] >= largest:
            break
        top *= 2.0
    if not (leg[-1] >= largest and np.all(np.diff(leg) >= 0)):
        raise InputError(f"{setup.setpoint} does not grow steadily with the heave of {tr} up to "
                         f"{largest:g} m; drive the leg through a Scenario instead")
    return lambda amplitude: float(np.interp(amplitude, leg, heave))


def _limited_flags(setup: LoopSetup, rec: dict, command: np.ndarray, position: np.ndarray,
                   parameters: Mapping[str, Any], design) -> np.ndarray:
    i, ctrl = setup.leg, setup.controller
    flags = (rec[f"{ctrl}.command[{i}].limited"][1:] != 0) | (rec[f"{ctrl}.command[{i}].saturated"][1:] != 0)
    if setup.kind == "position servo":
        key = f"{setup.servo}.servo.velocity_limit"
        vmax = float(parameters.get(key, setup.limits[key]))
        if vmax > 0:
            flags = flags | (np.abs(design.wn / (2 * design.zeta) * (command - position)) > vmax)
    return flags


def _leg_run(setup: LoopSetup, design, signal: str, limits: str, parameters: dict, stop: float,
             scenario: Scenario | None) -> Run:
    i, ctrl = setup.leg, setup.controller
    record = [setup.setpoint, setup.position, setup.velocity, setup.command,
              f"{ctrl}.command[{i}].limited", f"{ctrl}.command[{i}].saturated"]
    rec, meta = _execute(setup, parameters, stop, record, scenario)
    r, q = rec[setup.setpoint][1:], rec[setup.position][:-1]
    c = rec[setup.command][1:]
    n = len(r)
    return Run(signal, limits, np.arange(n) * setup.step_size, r, q, rec[setup.velocity][:-1], c,
               _limited_flags(setup, rec, c, q, parameters, design), float(rec[setup.setpoint][0]),
               float(rec[setup.command][0]), meta)


def _base_parameters(setup: LoopSetup, design, limits: str) -> dict[str, Any]:
    p = dict(setup.gains(design))
    if limits == "off":
        p.update(setup.limits_off)
    return p


def simulate_step(setup: LoopSetup, design, amplitude: float, limits: str, duration: float,
                  signal: str = "step", heave=None) -> Run:
    """Step of ``amplitude`` (m) on the leg's setpoint, entering the loop at time 0.

    Parameters
    ----------
    setup : LoopSetup
    design : PositionServoLeg or CascadeAxisLoop
        The gains run.
    amplitude : float
        Step height, m.
    limits : {"on", "off"}
        The system's limits as they are, or opened.
    duration : float
        Record length after the step, s.
    signal : str, optional
        The run's name.
    heave : callable, optional
        :func:`heave_map` of a setpoint driven through the Trajectory.
    """
    p = _base_parameters(setup, design, limits)
    stop = _grid_stop(setup, duration)
    h = setup.step_size
    if setup.drive == "scenario":
        sc = Scenario.from_arrays(np.array([0.0, h, stop + h]), np.array([0.0, amplitude, amplitude]),
                                  [setup.setpoint], interpolation="hold", description=f"{signal}")
        return _leg_run(setup, design, signal, limits, p, stop + h, sc)
    p.update(_trajectory_zero(setup))
    p.update({f"{setup.trajectory}.z.offset": heave(amplitude), f"{setup.trajectory}.ramp.duration": h})
    return _leg_run(setup, design, signal, limits, p, stop + h, None)


def simulate_sine(setup: LoopSetup, design, amplitude: float, frequency_hz: float, ramp: float,
                  limits: str, duration: float, heave=None) -> Run:
    """Sine of ``amplitude`` (m) and ``frequency_hz`` (Hz) on the leg's setpoint, ramped in over
    ``ramp`` s by a quintic smoothstep; see :func:`simulate_step` for the other parameters."""
    p = _base_parameters(setup, design, limits)
    stop = _grid_stop(setup, duration)
    h = setup.step_size
    if setup.drive == "scenario":
        t = np.arange(round(stop / h) + 2) * h
        values = _smoothstep(t, ramp) * amplitude * np.sin(2 * math.pi * frequency_hz * t)
        sc = Scenario.from_arrays(t, values, [setup.setpoint], "linear", description="sine")
        return _leg_run(setup, design, "sine", limits, p, stop + h, sc)
    tr = setup.trajectory
    p.update(_trajectory_zero(setup))
    p.update({f"{tr}.z.amplitude": heave(amplitude), f"{tr}.z.frequency": frequency_hz,
              f"{tr}.ramp.duration": ramp})
    return _leg_run(setup, design, "sine", limits, p, stop + h, None)


def simulate_trajectory(setup: LoopSetup, design, limits: str, duration: float) -> Run:
    """The system's own trajectory for ``duration`` s, every leg: setpoint and position shape (n, 6)."""
    p = _base_parameters(setup, design, limits)
    ctrl, servo = setup.controller, setup.servo
    legs = range(1, 7)
    flag_names = [f"{ctrl}.command[{j}].{flag}" for j in legs for flag in ("limited", "saturated")]
    record = ([f"{ctrl}.setpoint[{j}]" for j in legs] + [f"{servo}.actuator[{j}].position" for j in legs]
              + flag_names)
    stop = _grid_stop(setup, duration)
    rec, meta = _execute(setup, p, stop + setup.step_size, record)
    r = np.column_stack([rec[f"{ctrl}.setpoint[{j}]"][1:] for j in legs])
    q = np.column_stack([rec[f"{servo}.actuator[{j}].position"][:-1] for j in legs])
    flags = np.zeros(len(r), dtype=bool)
    for name in flag_names:
        flags |= rec[name][1:] != 0
    n = len(r)
    before = np.array([rec[f"{ctrl}.setpoint[{j}]"][0] for j in legs])
    return Run("trajectory", limits, np.arange(n) * setup.step_size, r, q, np.zeros_like(q),
               np.zeros(n), flags, before, 0.0, meta)
