"""The co-simulation master: an Execution owns the slaves of a system and runs an algorithm.

Time is kept in integer nanoseconds (ticks); the time handed to an FMU is
``ticks / 1e9``, so communication points never drift. Each component steps at its own
multiple of the base step (its decimation, from ``osp:StepSizeHint``); which value each
input gets before each step is the algorithm's business (:mod:`stewartsim.master.algorithm`).
At setup the schedule is compiled into a public :class:`~stewartsim.master.plan.Plan`
(:attr:`Execution.plan`): the FMUs' C functions bound once as ports and steppers
(:meth:`stewartsim.fmi.slave.Slave.port`), moving values between FMUs without Python
copies, and the calls of every tick in order. Two loops run that plan:

* the native kernel (:mod:`stewartsim.master.kernel`, a C library), making the same
  calls on the same buffers for up to 1000 steps per Python call, when at setup the
  library is built, ``use_kernel`` is true (and ``STEWARTSIM_KERNEL`` is not ``0``),
  every observer is a :class:`~stewartsim.master.observer.Recorder` of Float64 variables
  and every connection is Float64; scenarios are sampled in advance for it;
* otherwise the Python loop of :meth:`Execution.do_step` (the reference; the results
  are bit-identical). After setup, ``kernel`` is the compiled kernel or None, and
  ``kernel_reason`` says why not.

Call order::

    ex = Execution("systems/<name>", step_size=1e-3,
                   algorithm="gauss-seidel")  # reads and validates the system
    rec = ex.add_observer(Recorder([...]))    # observers and scenario before setup
    ex.set_scenario(scenario)
    ex.setup(start_time=0.0, stop_time=10.0)  # instantiate, parameters, bind, compile
                                               # (and the kernel, unless use_kernel = False)
    ex.initialize()                            # exchange initial values; observers see tick 0
    ex.do_step()                               # one base step ... or ex.run(10.0)
    ex.reset(parameters={...})                 # optional: the same instances, reset
                                               # (fmi2Reset / fmi3Reset), re-parameterised,
                                               # back to "setup": initialize / run again
    ex.close()                                 # terminate and free (also via ``with``)

``run`` does setup and initialize when they have not been done. :meth:`Execution.reset`
makes a batch of runs cheap: it keeps the instances, the bound plan, the kernel and the
observers' buffers, resets the FMUs to their instantiated state, sets the system's
parameters with the run's overrides and starts again from the start time; a reset
execution gives the same bits as a fresh one (``tests/master/test_reset.py``). An FMU error raises
:class:`~stewartsim.fmi.slave.SlaveError` naming the component, the time and the FMU's
messages; the execution is then failed, and what the observers recorded up to the last
completed step stays with them.

An FMU that asks to end the simulation (FMI 3 ``terminateSimulation`` or ``earlyReturn``
from ``fmi3DoStep``, FMI 2 ``fmi2Terminated`` after a Discard) ends the run, in both loops
alike (:meth:`Execution.requested`): a step that completed with terminateSimulation ends
the run at the end of that step (the other components make their calls up to there, and
the observers see it); an early return or a Discard ends it at the start of that step
(the last communication point every component reached). Then
:class:`~stewartsim.fmi.slave.SlaveTerminated` (a SlaveError, so a run failure: the run
did not reach its stop time) names the component, how it asked and the time the run
ended; the execution is failed, as after an FMU error, and its ``error`` is that
exception.

Example
-------
>>> from stewartsim.master.execution import Execution
>>> from stewartsim.master.observer import Recorder
>>> from stewartsim.system.ssp import System
>>> chain = System.from_fmus("chain", {"traj": "Trajectory", "ik": "InverseKinematics"},
...                          ["traj.pose.z -> ik.pose.z"], step_size=1e-3)
>>> with Execution(chain, parameters={"traj.z.offset": 0.01}) as ex:
...     rec = ex.add_observer(Recorder(["traj.pose.z", "ik.pose.z"]))
...     ex.run(0.1)
0.1
>>> ex.order, len(ex.plan.ticks), rec.values[-1].tolist()
(['traj', 'ik'], 2, [0.01, 0.01])

Reusing the instances for a second run with another parameter value:

>>> with Execution(chain, parameters={"traj.z.offset": 0.01}) as ex:
...     rec = ex.add_observer(Recorder(["ik.pose.z"]))
...     ex.run(0.1)
...     ex.reset(parameters={"traj.z.offset": 0.02})
...     ex.run(0.1)
0.1
0.1
>>> len(rec), rec.values[-1].tolist()
(101, [0.02])
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import logging
import math
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from stewartsim.fmi.slave import Slave, SlaveError, SlaveTerminated, Termination, fmu_checksum
from stewartsim.master import kernel as _kernel
from stewartsim.master.algorithm import Algorithm, Link, Schedule, algorithm_from_name
from stewartsim.master.observer import Observer
from stewartsim.master.plan import NS_PER_S, Call, Plan, compile_plan
from stewartsim.master.scenario import Scenario
from stewartsim.system.ssp import System, load_system, read_ssv
from stewartsim.system.validation import SystemValidationError, check_system, check_variable

__all__ = ["Execution", "StopRequest", "ticks_from_seconds"]

log = logging.getLogger(__name__)


def ticks_from_seconds(seconds: float, what: str = "time") -> int:
    """Whole nanoseconds of ``seconds``; ValueError when it is not one (to 1e-3 ns)."""
    if not math.isfinite(seconds):
        raise ValueError(f"{what} = {seconds} s is not finite")
    ticks = round(seconds * NS_PER_S)
    if abs(seconds * NS_PER_S - ticks) > 1e-3 * max(1.0, abs(seconds * NS_PER_S) * 1e-9):
        raise ValueError(f"{what} = {seconds!r} s is not a whole number of nanoseconds")
    return ticks


def _version() -> str:
    try:
        from importlib.metadata import version
        return version("stewartsim")
    except Exception:  # pragma: no cover - not installed
        return "unknown"


@dataclasses.dataclass(frozen=True)
class StopRequest:
    """A completed step's request to end the simulation: the run stops at ``tick``."""

    tick: int
    component: int
    call: str
    status: int
    termination: Termination
    step_tick: int


class Execution:
    """A system's slaves, an algorithm, observers and a scenario (see the module docstring).

    Parameters
    ----------
    system : System, str or Path
        A loaded system or a path for :func:`stewartsim.system.ssp.load_system`.
    step_size : float, optional
        Base communication step, s (default: the system's osp:FixedStepAlgorithm).
    algorithm : {"gauss-seidel", "jacobi"} or Algorithm
    parameters : mapping or .ssv path, optional
        Parameter overrides (see :meth:`stewartsim.system.ssp.System.override`).
    fmi_version : {2, 3}, optional
        Load the FMI 3 (or 2) build of the repository's FMUs (only with a path).
    logging_on : bool
        Ask the FMUs for debug messages.
    """

    def __init__(self, system: System | str | Path, step_size: float | None = None,
                 algorithm: str | Algorithm = "gauss-seidel", parameters=None,
                 fmi_version: int | None = None, logging_on: bool = False):
        if not isinstance(system, System):
            system = load_system(system, fmi_version=fmi_version)
        if parameters is not None:
            if isinstance(parameters, (str, Path)):
                for v in read_ssv(parameters):
                    system.override({v.name: v}, origin=str(parameters))
            else:
                system.override(parameters)
        self.system = system
        h = step_size if step_size is not None else system.step_size
        if h is None:
            raise ValueError(f"system {system.name!r}: no step size; pass step_size or add "
                             "osp:FixedStepAlgorithm baseStepSize to its ssd:DefaultExperiment")
        if not h > 0:
            raise ValueError(f"step size must be > 0, got {h!r}")
        self.step_ticks = ticks_from_seconds(h, "step size")
        self.step_size = self.step_ticks / NS_PER_S
        self.algorithm = algorithm_from_name(algorithm)
        self.checked = check_system(system, self.step_size)
        self.names = list(system.components)
        self.decimations = dict(self.checked.decimations)
        self.logging_on = logging_on
        self.observers: list[Observer] = []
        self.scenario: Scenario | None = None
        self.slaves: dict[str, Slave] = {}
        self.state = "created"
        self.start_ticks = ticks_from_seconds(system.start_time, "start time")
        self.stop_time: float | None = None
        self.tick = 0
        self.expected_steps: int | None = None
        self.error: SlaveError | None = None
        #: a completed step asked to end the simulation: where the run stops (or None)
        self.stop_request: StopRequest | None = None
        #: run the steps in the native kernel when possible (set before setup)
        self.use_kernel = True
        self.kernel: _kernel.Kernel | None = None
        self.kernel_reason: str | None = "not set up"
        #: the compiled schedule both loops run (after setup)
        self.plan: Plan | None = None
        self._loop: tuple[list, list] | None = None   # (plan.ticks, its loop table)
        #: the system's parameters as checked at construction (what :meth:`reset` adds to)
        self.base_checked = self.checked
        #: the overrides of the last :meth:`reset` (``{component.variable: value}``)
        self.run_parameters: dict[str, Any] = {}
        idx = {n: i for i, n in enumerate(self.names)}
        pairs: dict[tuple[int, int], list] = {}
        for c in system.connections:
            pairs.setdefault((idx[c.start_element], idx[c.end_element]), []).append(c)
        self.links = [Link(s, t) for (s, t) in pairs]
        #: per link, its connections
        self.link_connections = list(pairs.values())
        self.connected_inputs = {c.end: c.start for c in system.connections}
        self.schedule: Schedule = self.algorithm.schedule(
            self.names, [self.decimations[n] for n in self.names], self.links)
        self.order = [self.names[i] for i in self.schedule.order]
        self.feedback = [f"{self.names[lk.source]} -> {self.names[lk.target]}"
                         for lk in self.schedule.feedback]
        if self.feedback:
            log.info("%s: feedback connections (one step of delay): %s", system.name,
                     ", ".join(self.feedback))

    # -- names and checks ----------------------------------------------------------------
    def variable_names(self) -> list[str]:
        """Every ``component.variable`` of the system's FMUs."""
        return [f"{c}.{v}" for c in self.names for v in self.checked.models[c].variables]

    def output_names(self) -> list[str]:
        """Every output ``component.variable``, in component and value-reference order."""
        return [f"{c}.{v.name}" for c in self.names
                for v in self.checked.models[c].variables.values() if v.causality == "output"]

    def variable_type(self, component: str, variable: str) -> str:
        return self.checked.models[component].variables[variable].type

    def check_variables(self, names: list[str], what: str) -> None:
        """SystemValidationError listing names that are not ``component.variable`` of the system."""
        problems = []
        for full in names:
            comp, _, var = full.partition(".")
            if comp not in self.checked.models:
                close = difflib.get_close_matches(comp, self.names, n=3)
                hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
                problems.append(f"{what} {full!r}: the system has no component {comp!r}{hint}")
                continue
            msg = check_variable(comp, self.checked.models[comp], var, f"{what} {full!r}")
            if msg:
                problems.append(msg)
        if problems:
            raise SystemValidationError(f"{self.system.name!r}", problems)

    # -- configuration -------------------------------------------------------------------
    def add_observer(self, observer: Observer) -> Observer:
        """Add an observer (before setup); returns it."""
        if self.state != "created":
            raise RuntimeError("add observers before setup()")
        self.observers.append(observer)
        return observer

    def set_scenario(self, scenario: Scenario) -> None:
        """Drive unconnected Float64 inputs from ``scenario`` (before setup)."""
        if self.state != "created":
            raise RuntimeError("set the scenario before setup()")
        self.check_variables(scenario.variables, "scenario input")
        problems = []
        for full in scenario.variables:
            comp, var = full.split(".", 1)
            v = self.checked.models[comp].variables[var]
            if v.causality != "input":
                problems.append(f"scenario input {full!r} is {v.causality}, not an input")
            elif v.type != "Float64":
                problems.append(f"scenario input {full!r} is {v.type}; scenarios drive Float64")
            elif full in self.connected_inputs:
                problems.append(f"scenario input {full!r} is already fed by the connection "
                                f"from {self.connected_inputs[full]}; a scenario drives "
                                "unconnected inputs only")
        if problems:
            raise SystemValidationError(f"{self.system.name!r}", problems)
        self.scenario = scenario

    # -- lifecycle -----------------------------------------------------------------------
    def setup(self, start_time: float | None = None, stop_time: float | None = None) -> None:
        """Instantiate the FMUs, apply parameters, bind ports and compile the schedule."""
        if self.state != "created":
            raise RuntimeError(f"setup() in state {self.state}")
        if start_time is not None:
            self.start_ticks = ticks_from_seconds(start_time, "start time")
        if stop_time is not None:
            self._set_stop_time(stop_time)
        if self.scenario is not None and self.stop_time is not None:
            self.scenario.check_time_range(self.start_time, self.stop_time)
        try:
            for name in self.names:
                comp = self.system.components[name]
                slave = Slave(comp.fmu, instance_name=name, logging_on=self.logging_on)
                self.slaves[name] = slave
                self._set_parameters(name)
            self.plan = compile_plan(
                [self.slaves[n] for n in self.names], [self.decimations[n] for n in self.names],
                self.links, self.link_connections, self.algorithm, self.start_ticks,
                self.step_ticks, self.scenario, self._apply_scenario)
            self.schedule = self.plan.schedule
            for obs in self.observers:
                obs.bind(self)
            self.kernel, self.kernel_reason = (_kernel.attach(self) if self.use_kernel
                                               else (None, "use_kernel is False"))
        except BaseException:
            self.close()
            raise
        self.state = "setup"

    def _set_stop_time(self, stop_time: float) -> None:
        stop_ticks = ticks_from_seconds(stop_time, "stop time")
        steps = (stop_ticks - self.start_ticks) / self.step_ticks
        if steps < 0:
            raise ValueError(f"stop time {stop_time} s is before the start time "
                             f"{self.start_time} s")
        if 0 < steps < 1:
            raise ValueError(self._longer_than_run(stop_ticks))
        if steps != int(steps):
            raise ValueError(f"stop time {stop_time} s is not a whole number of steps of "
                             f"{self.step_size} s after the start {self.start_time} s")
        self.expected_steps = int(steps)
        self.stop_time = stop_ticks / NS_PER_S

    def _longer_than_run(self, stop_ticks: int) -> str:
        return (f"the communication step {self.step_size:g} s is longer than the run from "
                f"{self.start_time:g} s to {stop_ticks / NS_PER_S:g} s: give a step of at "
                f"most {(stop_ticks - self.start_ticks) / NS_PER_S:g} s or a later stop time")

    def _set_parameters(self, name: str) -> None:
        """Set component ``name``'s checked parameters on its (instantiated) slave."""
        values = self.checked.parameters[name]
        try:
            self.slaves[name].set_parameters(values)
        except SlaveError as exc:
            raise SlaveError(name, None, f"set parameters {sorted(values)}",
                             exc.status, exc.messages) from None

    def check_parameters(self, parameters) -> Any:
        """The system's checked parameters with ``parameters`` overriding them.

        ``parameters``: ``{"component.variable": value}`` (or ``{component: {variable:
        value}}``), checked exactly as the constructor checks its ``parameters`` (names,
        causality, type, range); raises :class:`SystemValidationError` listing every
        problem. Returns the :class:`~stewartsim.system.validation.Checked` system.
        """
        if not parameters:
            return self.base_checked
        base = self.base_checked
        touched = {key if isinstance(value, Mapping) else key.partition(".")[0]
                   for key, value in parameters.items()}
        if not touched <= set(self.system.components):
            touched = set(self.system.components)   # override names the unknown one
        # only the components overridden are checked again (their parameters are
        # independent of the rest), without connections: a reset costs no full check
        system = copy.copy(self.system)
        system.components = {n: dataclasses.replace(c, parameters=dict(c.parameters))
                             for n, c in self.system.components.items() if n in touched}
        system.connections = []
        system.override(parameters, origin="reset")
        sub = check_system(system, self.step_size)
        return dataclasses.replace(base, parameters={**base.parameters, **sub.parameters})

    def reset(self, parameters=None, stop_time: float | None = None) -> None:
        """Make the instances ready for another run from the start time, without reloading.

        Every FMU is reset (``fmi2Reset`` / ``fmi3Reset``: back to its instantiated
        state and start values), the system's parameters are set with ``parameters``
        overriding them (overrides do not accumulate: each reset starts from the
        system's), the observers rewind (:meth:`Observer.rewind`) and the execution is
        back in state ``"setup"`` with the plan, the kernel and the observers' ports
        kept. Then :meth:`initialize` / :meth:`run` as after :meth:`setup`.

        Parameters
        ----------
        parameters : mapping, optional
            ``{"component.variable": value}`` for this run (see :meth:`check_parameters`).
        stop_time : float, optional
            The next run's stop time, s (default: the one set up before).

        Raises
        ------
        SystemValidationError
            A bad override; the execution is unchanged.
        SlaveError
            An FMU refused the reset or a parameter; the execution is failed (close it
            and make a new one).
        RuntimeError
            Before setup or after close.
        """
        if self.state in ("created", "closed") or self.plan is None:
            raise RuntimeError(f"reset() in state {self.state}: set up first")
        if any(s.closed for s in self.slaves.values()):
            raise RuntimeError("reset() after close()")
        checked = self.check_parameters(parameters)
        if stop_time is not None:
            self._set_stop_time(stop_time)
        self.checked = checked
        self.run_parameters = dict(parameters or {})
        self.state, self.error, self.tick = "failed", None, 0
        self.stop_request = None
        for name in self.names:
            slave = self.slaves[name]
            slave.reset()
            self._set_parameters(name)
        self.plan.time.value = self.start_time
        if self.scenario is not None and self.stop_time is not None:
            self.scenario.check_time_range(self.start_time, self.stop_time)
        for obs in self.observers:
            obs.rewind(self)
        self.state = "setup"

    @property
    def start_time(self) -> float:
        return self.start_ticks / NS_PER_S

    @property
    def time(self) -> float:
        """Time reached, s."""
        return (self.start_ticks + self.tick * self.step_ticks) / NS_PER_S

    def _apply_scenario(self, i: int) -> int:
        """Set component i's scenario inputs for the step from ``self.tick`` (Python loop)."""
        inputs = self.plan.scenario_inputs[i]
        inputs.values[:] = self.plan.scenario.at(
            self.tick + self.schedule.scenario_offset[i])[inputs.columns]
        return inputs.port.fn(*inputs.port.prepared)

    def initialize(self) -> None:
        """Enter initialisation, exchange initial values in data-flow order, exit; observe tick 0.

        Inputs are set from the outputs of their sources (read in initialisation mode, so
        each FMU recomputes them) in the algorithm's order, repeated while a feedback
        loop changes them (at most once per component), then every link's initial sample
        is stored.
        """
        if self.state == "created":
            self.setup()
        if self.state != "setup":
            raise RuntimeError(f"initialize() in state {self.state}")
        slaves = [self.slaves[n] for n in self.names]
        self.tick = 0
        try:
            for s in slaves:
                s.enter_initialization(self.start_time)
            if self.scenario is not None:
                values = self.scenario.sample(np.array([self.start_time]))[0]
                for i, inputs in self.plan.scenario_inputs.items():
                    inputs.values[:] = values[inputs.columns]
                    self._check(inputs.port.fn(*inputs.port.args), i, "set (scenario)")
            order = self.schedule.order
            passes = 1 + (len(order) if self.schedule.feedback else 0)
            previous = None
            for _ in range(passes):
                snapshot = []
                for i in order:
                    for k, lk in enumerate(self.links):
                        if lk.target != i:
                            continue
                        for tr in self.plan.transfers[k][1]:
                            self._check(tr.get.fn(*tr.get.args), lk.source, f"get {tr.get.names}")
                            self._check(tr.put.fn(*tr.put.args), i, f"set {tr.put.names}")
                            snapshot += list(tr.put.values)
                if snapshot == previous:
                    break
                previous = snapshot
            for s in slaves:
                s.exit_initialization()
            for k, lk in enumerate(self.links):
                for tr in self.plan.transfers[k][1]:
                    self._check(tr.get.fn(*tr.get.args), lk.source, f"get {tr.get.names}")
                    self._check(tr.put.fn(*tr.put.args), lk.target, f"set {tr.put.names}")
            for obs in self.observers:
                obs.observe(0)
        except SlaveError as exc:
            self.state = "failed"
            self.error = exc
            raise
        self.state = "initialized"

    def _check(self, status: int, i: int, call: str) -> None:
        if status > 1:
            raise self.slaves[self.names[i]].error(call, status, self.time)

    def fail(self, call: Call, status: int, tick: int) -> SlaveError:
        """Mark the execution failed: ``call`` of the step from ``tick`` returned ``status``.

        Returns the :class:`SlaveError` to raise (component, call, time, the FMU's
        messages); both loops report a failed call through it.
        """
        t = (self.start_ticks + tick * self.step_ticks) / NS_PER_S
        slave = self.slaves[self.names[call.component]]
        request = slave.termination(status, call.stepper) if call.kind == "step" else None
        if request is not None:     # a Discard with terminateSimulation / fmi2Terminated
            err = slave.terminated(call.label, status, request, t, t)
            self.state, self.error = "failed", err
            return err
        err = slave.error(call.label, status, t)
        self.state = "failed"
        self.error = err
        return err

    def requested(self, call: Call, status: int, tick: int) -> None:
        """Step ``call`` of tick ``tick`` returned ``status`` (OK or Warning) asking to stop.

        Both loops call this when a step's flags ask to end the simulation. An early
        return raises :class:`SlaveTerminated` at once (the run ends at tick ``tick``);
        terminateSimulation sets :attr:`stop_request` to the end of that step (the
        earliest of several), where the loop raises :meth:`stop_at_request`.
        """
        slave = self.slaves[self.names[call.component]]
        request = slave.termination(status, call.stepper)
        if request is None:
            return
        if not request.step_completed:
            t = self.plan.time_of(tick)
            self.tick = tick
            err = slave.terminated(call.label, status, request, t, t)
            self.state, self.error = "failed", err
            raise err
        stop = tick + self.decimations[slave.name]
        if self.stop_request is None or stop < self.stop_request.tick:
            self.stop_request = StopRequest(stop, call.component, call.label, status, request,
                                            tick)

    def stop_at_request(self) -> SlaveTerminated:
        """The :class:`SlaveTerminated` of :attr:`stop_request`, reached; the execution ends."""
        r = self.stop_request
        slave = self.slaves[self.names[r.component]]
        err = slave.terminated(r.call, r.status, r.termination, self.plan.time_of(r.step_tick),
                               self.plan.time_of(r.tick))
        self.state, self.error = "failed", err
        return err

    def _loop_table(self) -> list[tuple]:
        """The plan's ticks as the Python loop runs them: ``(fn, args, call, watch)`` tuples.

        ``args``: a port's or stepper's ``prepared`` arguments when the call's are its
        ``args`` (the same call, converted once); ``watch``: a step whose stepper can ask
        to end the simulation (FMI 3; an FMI 2 FMU asks through a Discard, which the
        status check sees). Made again when ``plan.ticks`` is replaced.
        """
        ticks = self.plan.ticks
        if self._loop is None or self._loop[0] is not ticks:
            table = []
            for calls in ticks:
                row = []
                for c in calls:
                    bound = c.stepper if c.kind == "step" else c.port
                    args = bound.prepared if bound is not None and c.args is bound.args \
                        else c.args
                    row.append((c.fn, args, c, c.kind == "step" and c.stepper.out is not None))
                table.append(row)
            self._loop = (ticks, table)
        return self._loop[1]

    def do_step(self, steps: int = 1) -> float:
        """Advance ``steps`` base steps; returns the time reached, s (in the kernel if any)."""
        if self.state == "setup":
            self.initialize()
        if self.state != "initialized":
            raise RuntimeError(f"do_step() in state {self.state}"
                               + (f" (after: {self.error})" if self.error else ""))
        t, start, step = self.plan.time, self.start_ticks, self.step_ticks
        try:
            if self.kernel is not None and self.kernel.covers(steps):
                self.kernel.advance(steps)
                return self.time
            table = self._loop_table()
            period = len(table)
            observers = [obs.observe for obs in self.observers]
            for n in range(self.tick, self.tick + steps):    # self.tick is n at its start
                t.value = (start + n * step) / NS_PER_S
                for fn, args, call, watch in table[n % period]:
                    status = fn(*args)
                    if status > 1:
                        raise self.fail(call, status, n)
                    if watch and call.stepper.requested:
                        self.requested(call, status, n)
                self.tick = n + 1
                for observe in observers:
                    observe(n + 1)
                if self.stop_request is not None and n + 1 >= self.stop_request.tick:
                    raise self.stop_at_request()
        except SlaveError as exc:
            self.state, self.error = "failed", exc
            raise
        except BaseException:
            self.state = "failed"
            raise
        return self.time

    def run(self, stop_time: float | None = None,
            callback: Callable[["Execution"], None] | None = None,
            callback_every: int = 1000) -> float:
        """Run to ``stop_time`` (default: the setup's or the system's stop time); returns it.

        ``callback(execution)`` is called every ``callback_every`` steps and at the end
        (progress bars, checkpoints).
        """
        if stop_time is None:
            stop_time = self.stop_time if self.stop_time is not None else self.system.stop_time
        if stop_time is None:
            raise ValueError(f"system {self.system.name!r} has no stopTime; pass stop_time")
        if self.state == "created":
            self.setup(stop_time=stop_time)
        stop_ticks = ticks_from_seconds(stop_time, "stop time")
        total = (stop_ticks - self.start_ticks) / self.step_ticks
        if total < 0:
            raise ValueError(f"stop time {stop_time} s is before the start time "
                             f"{self.start_time} s")
        if 0 < total < 1:
            raise ValueError(self._longer_than_run(stop_ticks))
        if total != int(total):
            raise ValueError(f"stop time {stop_time} s is not a whole number of steps of "
                             f"{self.step_size} s after the start {self.start_time} s")
        total = int(total)
        if self.state == "setup":
            self.initialize()
        if total < self.tick:
            raise ValueError(f"stop time {stop_time} s is before the time reached {self.time} s")
        if self.plan.scenario is not None:
            offset = max(self.schedule.scenario_offset or [0])
            self.plan.scenario.prepare(self.tick, max(self.tick, total - 1 + offset))
        every = max(1, int(callback_every))
        while self.tick < total:
            self.do_step(min(every, total - self.tick) if callback else total - self.tick)
            if callback:
                callback(self)
        if callback and total == 0:
            callback(self)
        return self.time

    def close(self) -> None:
        """Terminate and free every instance (idempotent)."""
        for s in self.slaves.values():
            s.close()
        if self.state != "failed":
            self.state = "closed"

    def __enter__(self) -> "Execution":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- description -----------------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        """What a result side file says about this run: system, parameters, FMU checksums."""
        comps = {}
        for name in self.names:
            comp = self.system.components[name]
            comps[name] = {
                "fmu": str(comp.fmu),
                "source": comp.source,
                "sha256": fmu_checksum(comp.fmu),
                "fmi_version": self.checked.models[name].fmi_version,
                "decimation": self.decimations[name],
                "parameters": self.checked.parameters[name],
                "parameters_effective": {
                    v.name: self.checked.parameters[name].get(v.name, v.start)
                    for v in self.checked.models[name].variables.values()
                    if v.causality == "parameter"},
            }
        return {
            "stewartsim": _version(),
            "system": {"name": self.system.name, "path": str(self.system.path),
                       "origin": str(self.system.origin),
                       "sha256": hashlib.sha256(self.system.path.read_bytes()).hexdigest()
                       if self.system.path.is_file() else None},
            "algorithm": self.algorithm.name,
            "step_size": self.step_size,
            "start_time": self.start_time,
            "stop_time": self.stop_time,
            "time_reached": self.time,
            "order": self.order,
            "feedback": self.feedback,
            "components": comps,
            "connections": [str(c) for c in self.system.connections],
            **({"terminated": {"component": self.error.instance,
                               "reason": self.error.termination.reason,
                               "step_time": self.error.step_time,
                               "time": self.error.time,
                               "last_successful_time": self.error.termination.last_time}}
               if isinstance(self.error, SlaveTerminated) else {}),
            "scenario": None if self.scenario is None else {
                "description": self.scenario.description,
                "variables": self.scenario.variables},
        }
