"""An execution compiled for its loops: per tick, the C calls to make and their buffers.

:func:`compile_plan` turns an execution's slaves, links, decimations and algorithm into a
:class:`Plan`: the ports and steppers bound once (:meth:`stewartsim.fmi.slave.Slave.port`,
:meth:`~stewartsim.fmi.slave.Slave.stepper`), the two buffer slots of every link, the
scenario inputs, and ``ticks[n % period]``, the :class:`Call` list of tick n in order.
Both loops consume the same plan: the Python loop of
:meth:`stewartsim.master.execution.Execution.do_step` calls ``call.fn(*call.args)`` for
each call (with the port's or stepper's ``prepared`` arguments, the same ones converted
once, when ``call.args`` are its ``args``); the native kernel
(:mod:`stewartsim.master.kernel`) copies each call's C function, instance, value
references and buffer into its own operation table and makes the same calls on the same
buffers, which is why the two record the same bits.

Links. The outputs a link moves are read by a get port into a buffer that the target's
set port reads (no copy). Each link keeps its two newest samples in two slots (sample k
in slot k mod 2; :mod:`stewartsim.master.algorithm`). The Float64 outputs a source sends
along all its links are read by one get per slot into one buffer, a segment per link:
only the first link's :class:`Transfer` of that get is ``primary``, so the plan calls it
once.

Time. Every stepper reads its communication point from :attr:`Plan.time` (one
``ctypes.c_double``), which the loop sets to ``(start_ticks + n * step_ticks) / 1e9``
before the calls of tick n.

Example
-------
>>> import numpy as np
>>> from stewartsim.master.plan import ScenarioSamples
>>> from stewartsim.master.scenario import Scenario
>>> sc = Scenario.from_function(lambda t: [2.0 * t], ["a.u"])
>>> samples = ScenarioSamples(sc, start_ticks=0, step_ticks=10**6)
>>> first, rows = samples.table(0, 3)
>>> first, rows[:, 0].tolist()
(0, [0.0, 0.002, 0.004, 0.006])
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from stewartsim.fmi.slave import Port, Slave, Stepper
from stewartsim.master.algorithm import Algorithm, Link, Schedule
from stewartsim.master.scenario import Scenario

__all__ = ["NS_PER_S", "Transfer", "ScenarioInput", "Call", "ScenarioSamples", "Plan",
           "compile_plan"]

#: ticks (ns) per second
NS_PER_S = 1_000_000_000


@dataclass(frozen=True, slots=True)
class Transfer:
    """A get port of a link's source and the set port of its target sharing one buffer.

    ``primary``: this entry's get is the one the plan calls (a source's Float64 outputs
    for all its links are read by one get, listed with each link's set).
    """

    get: Port
    put: Port
    primary: bool


@dataclass(frozen=True, slots=True)
class ScenarioInput:
    """The scenario inputs of one component: the scenario's ``columns``, a set port and a
    numpy view ``values`` of the port's buffer."""

    component: int
    columns: np.ndarray
    port: Port
    values: np.ndarray


@dataclass(frozen=True, slots=True)
class Call:
    """One call of a tick: ``fn(*args)`` returns the FMI status.

    Attributes
    ----------
    kind : {"step", "get", "set", "scenario"}
    component : int
        Index of the component called (in the execution's ``names``).
    label : str
        The call as error messages name it: ``doStep``, ``get [...]``, ``set [...]``,
        ``set (scenario)``.
    fn, args
        What the Python loop calls (``args``: a port's or stepper's own ``args``, which
        the loop passes as their ``prepared`` form).
    port : Port or None
        The port a get, set or scenario call moves values through.
    stepper : Stepper or None
        The stepper of a step call.
    scenario : ScenarioInput or None
        The inputs a scenario call sets, from the scenario sampled at tick n + ``offset``.
    offset : int
        Tick offset of a scenario call's sample (the algorithm's).
    """

    kind: str
    component: int
    label: str
    fn: Callable[..., int]
    args: tuple
    port: Port | None = None
    stepper: Stepper | None = None
    scenario: ScenarioInput | None = None
    offset: int = 0


class ScenarioSamples:
    """A scenario sampled on the tick grid ``(start_ticks + n * step_ticks) / 1e9`` s.

    :meth:`prepare` samples a range of ticks once into a table (``run`` does it for the
    whole run, the kernel per chunk when the table does not cover it); :meth:`at` gives
    one tick's row, from the table when it holds the tick, else sampled alone.
    """

    def __init__(self, scenario: Scenario, start_ticks: int, step_ticks: int):
        self.scenario = scenario
        self.start_ticks, self.step_ticks = start_ticks, step_ticks
        #: ``(first tick, rows)`` of the table, or None before the first :meth:`prepare`
        self.rows: tuple[int, np.ndarray] | None = None

    def prepare(self, first: int, last: int) -> None:
        """Sample the scenario once on ticks ``first`` .. ``last`` (inclusive)."""
        ticks = np.arange(first, last + 1)
        times = (self.start_ticks + ticks * self.step_ticks) / NS_PER_S
        self.rows = (first, self.scenario.sample(times))

    def table(self, lo: int, hi: int) -> tuple[int, np.ndarray]:
        """``(first tick, rows)`` of a table holding ticks ``lo`` .. ``hi`` (sampled when
        the current table does not)."""
        rows = self.rows
        if rows is None or not (rows[0] <= lo and hi < rows[0] + len(rows[1])):
            self.prepare(lo, hi)
            rows = self.rows
        return rows

    def at(self, tick: int) -> np.ndarray:
        """The scenario's values at ``tick``, shape (len(variables),)."""
        rows = self.rows
        if rows is not None and rows[0] <= tick < rows[0] + len(rows[1]):
            return rows[1][tick - rows[0]]
        t = (self.start_ticks + tick * self.step_ticks) / NS_PER_S
        return self.scenario.sample(np.array([t]))[0]


@dataclass
class Plan:
    """An execution's schedule bound to its slaves (see the module docstring).

    Attributes
    ----------
    names : list of str
        The components, by index.
    decimations : list of int
        Base steps per step of each component.
    start_ticks, step_ticks : int
        Start time and base step, ns.
    time : ctypes.c_double
        The communication point every stepper reads, s.
    steppers : list of Stepper
        DoStep of each component, with its step ``decimation * step``.
    links : list of Link
    transfers : list of (list of Transfer, list of Transfer)
        Per link, its two slots.
    scenario_inputs : dict of int -> ScenarioInput
        Components with scenario-driven inputs.
    scenario : ScenarioSamples or None
    schedule : Schedule
        The algorithm's schedule the calls were made from.
    ticks : list of list of Call
        ``ticks[n % period]``: the calls of tick n, in order.
    """

    names: list[str]
    decimations: list[int]
    start_ticks: int
    step_ticks: int
    time: ctypes.c_double
    steppers: list[Stepper]
    links: list[Link]
    transfers: list[tuple[list[Transfer], list[Transfer]]]
    scenario_inputs: dict[int, ScenarioInput]
    scenario: ScenarioSamples | None
    schedule: Schedule
    ticks: list[list[Call]]

    @property
    def period(self) -> int:
        """Ticks after which the calls repeat."""
        return len(self.ticks)

    def calls(self) -> Iterator[Call]:
        """Every call of one period, tick by tick."""
        for tick_calls in self.ticks:
            yield from tick_calls

    def time_of(self, tick: int) -> float:
        """The time of ``tick``, s."""
        return (self.start_ticks + tick * self.step_ticks) / NS_PER_S


def _transfers(slaves: list[Slave], links: list[Link], connections: list[list]) \
        -> list[tuple[list[Transfer], list[Transfer]]]:
    """Two slots of transfers per link (Float64 outputs of a source: one get per slot)."""
    out: list[tuple[list[Transfer], list[Transfer]]] = [([], []) for _ in links]
    floats: dict[int, list[tuple[int, list[str], list[str]]]] = {}
    for k, (lk, conns) in enumerate(zip(links, connections)):
        src, dst = slaves[lk.source], slaves[lk.target]
        groups: dict[str, list] = {}
        for c in conns:
            groups.setdefault(src.variable(c.start_connector).type, []).append(c)
        for type_, conns_t in groups.items():
            outs = [c.start_connector for c in conns_t]
            ins = [c.end_connector for c in conns_t]
            if type_ == "Float64":
                floats.setdefault(lk.source, []).append((k, outs, ins))
                continue
            for slot in (0, 1):
                get = src.port(outs, "get")
                put = dst.port(ins, "set", values=get.values)
                out[k][slot].append(Transfer(get, put, True))
    for i, items in floats.items():
        total = sum(len(outs) for _, outs, _ in items)
        every = [name for _, outs, _ in items for name in outs]
        for slot in (0, 1):
            buffer = (ctypes.c_double * total)()
            get = slaves[i].port(every, "get", values=buffer)
            offset = 0
            for n, (k, outs, ins) in enumerate(items):
                view = (ctypes.c_double * len(outs)).from_buffer(buffer, 8 * offset)
                put = slaves[links[k].target].port(ins, "set", values=view)
                out[k][slot].insert(0, Transfer(get, put, n == 0))
                offset += len(outs)
    return out


def _scenario_inputs(slaves: list[Slave], names: list[str],
                     scenario: Scenario | None) -> dict[int, ScenarioInput]:
    inputs: dict[int, ScenarioInput] = {}
    if scenario is None:
        return inputs
    for i, name in enumerate(names):
        cols = [k for k, full in enumerate(scenario.variables) if full.split(".", 1)[0] == name]
        if cols:
            port = slaves[i].port([scenario.variables[k].split(".", 1)[1] for k in cols], "set")
            inputs[i] = ScenarioInput(i, np.array(cols), port, port.array)
    return inputs


def _calls(op: tuple, plan: Plan, apply_scenario: Callable[[int], int]) -> list[Call]:
    """The calls of one schedule operation."""
    kind = op[0]
    if kind == "step":
        st = plan.steppers[op[1]]
        return [Call("step", op[1], "doStep", st.fn, st.args, stepper=st)]
    if kind == "get":
        source = plan.links[op[1]].source
        return [Call("get", source, f"get {t.get.names}", t.get.fn, t.get.args, port=t.get)
                for t in plan.transfers[op[1]][op[2]] if t.primary]
    if kind == "set":
        target = plan.links[op[1]].target
        return [Call("set", target, f"set {t.put.names}", t.put.fn, t.put.args, port=t.put)
                for t in plan.transfers[op[1]][op[2]]]
    inputs = plan.scenario_inputs[op[1]]
    return [Call("scenario", op[1], "set (scenario)", apply_scenario, (op[1],),
                 port=inputs.port, scenario=inputs,
                 offset=plan.schedule.scenario_offset[op[1]])]


def compile_plan(slaves: list[Slave], decimations: list[int], links: list[Link],
                 connections: list[list], algorithm: Algorithm, start_ticks: int,
                 step_ticks: int, scenario: Scenario | None,
                 apply_scenario: Callable[[int], int]) -> Plan:
    """Bind ports and steppers for ``slaves`` and compile the algorithm's schedule.

    Parameters
    ----------
    slaves : list of Slave
        Instantiated components, by index; their ``name`` is the component's.
    decimations : list of int
        Base steps per step of each component.
    links : list of Link
        Component pairs with connections; ``connections[k]`` are link k's
        :class:`~stewartsim.system.ssp.Connection` objects.
    algorithm : Algorithm
    start_ticks, step_ticks : int
        Start time and base step, ns.
    scenario : Scenario or None
        Drives the inputs it names (already checked to be unconnected Float64 inputs).
    apply_scenario : callable
        ``apply_scenario(i) -> status``: what the Python loop calls to set component i's
        scenario inputs (the execution knows the current tick).
    """
    names = [s.name for s in slaves]
    time = ctypes.c_double(start_ticks / NS_PER_S)
    steppers = [s.stepper(d * step_ticks / NS_PER_S, time) for s, d in zip(slaves, decimations)]
    transfers = _transfers(slaves, links, connections)
    inputs = _scenario_inputs(slaves, names, scenario)
    schedule = algorithm.schedule(names, list(decimations), links, set(inputs))
    plan = Plan(names, list(decimations), start_ticks, step_ticks, time, steppers, list(links),
                transfers, inputs,
                None if scenario is None else ScenarioSamples(scenario, start_ticks, step_ticks),
                schedule, [])
    for ops in schedule.ops:
        plan.ticks.append([call for op in ops for call in _calls(op, plan, apply_scenario)])
    return plan
