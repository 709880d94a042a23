"""What the diagnosis runs: the Simulator protocol, the co-simulation simulator, and the failure of a run.

A :class:`Simulator` is anything with ``simulate(overrides, stop=None)`` returning the
compared outputs on the record's time grid, ``nominal(parameter)`` and
``supports(parameter)``. :class:`FmuSimulator` runs a system through the co-simulation
master driven by the measured inputs (one set of FMU instances per process, reset between
runs; solver failures raised as :class:`SimulationFailed`, which the engine scores as a
failed run). A study may bring simulators of its own (a fast reference model of its bench)
through its extension (:mod:`stewartsim.diagnosis.extension`).

SI inside.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from stewartsim.errors import InputError, RunFailed
from stewartsim.fmi.model_description import model_description

if TYPE_CHECKING:
    from stewartsim.master.scenario import Scenario

__all__ = ["SimulationFailed", "Simulator", "FmuSimulator"]


class SimulationFailed(RunFailed):
    """A run that did not complete (solver failure, a parameter the model refuses)."""


@runtime_checkable
class Simulator(Protocol):
    """What the engine needs of a model.

    Attributes
    ----------
    outputs : tuple of str
        Output variables ``instance.variable`` that :meth:`simulate` returns.
    n : int
        Samples of the record's time grid.

    Methods
    -------
    simulate(overrides, stop=None) -> dict of str -> ndarray, shape (stop or n,)
        Run with parameters ``{instance.parameter: value}`` changed from the nominal; raise
        :class:`SimulationFailed` when the run fails.
    nominal(parameter) -> float
        The system's value of a parameter (KeyError if the model has no such parameter).
    supports(parameter) -> bool
    """

    outputs: tuple[str, ...]
    n: int

    def simulate(self, overrides: Mapping[str, float], stop: int | None = None) -> dict[str, np.ndarray]: ...

    def nominal(self, parameter: str) -> float: ...

    def supports(self, parameter: str) -> bool: ...


class _Kept:
    """The execution a simulator keeps between runs: ``(Execution, Recorder, SwappedScenario or None)``.

    Closed by :meth:`FmuSimulator.close`, after a failed run, or by a finalizer when the
    simulator is collected or its process exits (a worker's FMU instances and unpacked
    FMUs are freed when the pool shuts down).
    """

    def __init__(self):
        self.value = None

    def close(self) -> None:
        value, self.value = self.value, None
        if value is not None:
            value[0].close()


class FmuSimulator:
    """A system run through the co-simulation master, driven by measured inputs.

    Each process keeps one :class:`~stewartsim.master.execution.Execution` (FMU
    instances, plan, kernel, recorder) and makes every :meth:`simulate` a
    :meth:`~stewartsim.master.execution.Execution.reset` of it with the run's overrides as
    parameters (``fmi2Reset`` / ``fmi3Reset``: the bits of fresh instances, without the
    cost of instantiating); after a failed run the execution is closed and the next run
    builds a new one. ``reuse=False`` builds a fresh execution per run. A pickled
    simulator (a worker process's copy) carries no execution: each process builds its own.
    The mapped inputs are driven from the record, the outputs recorded and returned on the
    record's grid: sample k is the value at ``t0 + k h``. Outputs of variability
    "discrete" (a controller's sampled command, held over ``[t_k, t_k+1)``) are the value
    computed at ``t_k``, read at the end of that step. The scenario is shifted by the
    algorithm's sampling offset so the controller sees the reference of its own instant.
    A SlaveError, a validation error or a non-finite output is raised as
    :class:`SimulationFailed`.

    Parameters
    ----------
    system : str or Path
        Folder with SystemStructure.ssd (or the .ssd).
    inputs : mapping of str -> ndarray, shape (n,)
        ``instance.variable`` -> measured values (SI) on the record's grid.
    outputs : sequence of str
        Variables to return.
    time : ndarray, shape (n,), s
        The record's time (regular; its mean interval must be the system's step).
    parameters : mapping, optional
        Always-applied overrides (e.g. the measured start position).
    algorithm : {"gauss-seidel", "jacobi"}
    fmi_version : {2, 3}, optional
        The FMI build of the system's FMUs (default the system's).
    reuse : bool
        Keep the FMU instances between runs (default); False: fresh ones per run.

    Attributes
    ----------
    default_workers : int
        Processes :func:`~stewartsim.diagnosis.run.run_diagnosis` uses by default (2: a run
        costs stepping, which parallelises well).
    metadata : dict
        The system, its FMUs and their checksums (from the master).
    instantiations : int
        Executions set up (FMUs instantiated) by this process's copy.
    runs : int
        :meth:`simulate` calls of this process's copy.

    When the environment variable ``STEWARTSIM_INSTANCE_LOG`` names a file, every set-up
    appends a line ``<pid> <system>`` to it (how ``benchmarks/bench_diagnose.py`` counts
    the instantiations of all processes).
    """

    default_workers = 2

    def __init__(self, system: str | Path, inputs: Mapping[str, np.ndarray], outputs: Sequence[str], *,
                 time: np.ndarray, parameters: Mapping[str, float] | None = None,
                 algorithm: str = "gauss-seidel", fmi_version: int | None = None, reuse: bool = True):
        from stewartsim.master.execution import Execution
        from stewartsim.system.ssp import load_system

        self.system_path = Path(system)
        self.inputs = {k: np.asarray(v, dtype=float) for k, v in inputs.items()}
        self.outputs = tuple(outputs)
        self.time = np.asarray(time, dtype=float)
        self.n = int(self.time.size)
        self.fixed = dict(parameters or {})
        self.algorithm, self.fmi_version, self.reuse = algorithm, fmi_version, bool(reuse)
        system_obj = load_system(self.system_path, fmi_version=fmi_version)
        probe = Execution(system_obj, algorithm=algorithm)
        self.step_size = probe.step_size
        dt = float((self.time[-1] - self.time[0]) / (self.n - 1))
        if abs(dt - self.step_size) > 1e-6 * self.step_size:
            raise InputError(f"the record is sampled every {dt:.9g} s but system {probe.system.name!r} steps "
                             f"every {self.step_size:.9g} s; resample the record to the system's step")
        self.system_name = probe.system.name
        probe.check_variables(list(self.inputs) + list(self.outputs), "mapped variable")
        if self.n < 2:
            raise InputError(f"a record needs at least 2 samples, got {self.n}")
        self._discrete = {o for o in self.outputs
                          if probe.checked.models[o.split(".", 1)[0]].variables[o.split(".", 1)[1]].variability
                          == "discrete"}
        self._offset = {name: probe.schedule.scenario_offset[i] for i, name in enumerate(probe.names)}
        names = list(self.inputs)
        shifts = {self._offset[v.split(".", 1)[0]] for v in names}
        if len(shifts) > 1:
            raise InputError(f"inputs {names} are sampled with different offsets {shifts}")
        self._shift = shifts.pop() if shifts else 0
        self._values: dict[str, float] = {}
        for comp, params in system_obj.parameters().items():
            for k, val in params.items():
                self._values[f"{comp}.{k}"] = val
        self._models = {c: probe.checked.models[c] for c in probe.names}
        self._fmus = {c: system_obj.components[c].fmu for c in probe.names}
        self.metadata = probe.metadata()
        self.start_time = float(round(self.time[0] / self.step_size) * self.step_size)
        self._start_counts()

    def _start_counts(self) -> None:
        import weakref

        self.instantiations = 0
        self.runs = 0
        self._kept = _Kept()
        weakref.finalize(self, self._kept.close)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_kept"]   # FMU instances stay in their process: a copy builds its own
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._start_counts()

    def supports(self, parameter: str) -> bool:
        comp, _, var = parameter.partition(".")
        m = self._models.get(comp)
        return m is not None and var in m.variables and m.variables[var].causality == "parameter"

    def nominal(self, parameter: str) -> float:
        if parameter in self.fixed:
            return float(self.fixed[parameter])
        if parameter in self._values:
            return float(self._values[parameter])
        comp, _, var = parameter.partition(".")
        if not self.supports(parameter):
            raise KeyError(f"system {self.system_name!r} has no parameter {parameter!r}")
        return float(model_description(self._fmus[comp]).start_values().get(var, 0.0))

    def _scenario(self, n: int):
        """The measured inputs of a run of `n` samples (None without inputs)."""
        from stewartsim.master.scenario import Scenario

        names = list(self.inputs)
        if not names:
            return None
        h = self.step_size
        vals = np.column_stack([self.inputs[v][:n] for v in names])
        t_rel = self.start_time + h * np.arange(n)
        if self._shift:
            # the step t_k -> t_k+1 samples the scenario at t_k + shift h: give it the value of t_k
            times = np.concatenate([[t_rel[0]], t_rel + self._shift * h])
            vals = np.vstack([vals[:1], vals])
        else:
            times = np.concatenate([t_rel, [t_rel[-1] + h]])
            vals = np.vstack([vals, vals[-1:]])
        return Scenario.from_arrays(times, vals, names, interpolation="linear", description="measured inputs")

    def _build(self, scenario, params: dict | None, stop_time: float):
        """A set-up execution and its recorder; with `params` None, kept: parameters come at reset."""
        import os

        from stewartsim.master.execution import Execution
        from stewartsim.master.observer import Recorder
        from stewartsim.master.scenario import SwappedScenario

        ex = Execution(self.system_path, parameters=params, algorithm=self.algorithm, fmi_version=self.fmi_version)
        try:
            inputs = None
            if scenario is not None:
                inputs = SwappedScenario(scenario) if params is None else None
                ex.set_scenario(scenario if inputs is None else inputs.scenario)
            rec = ex.add_observer(Recorder(list(self.outputs)))
            ex.setup(start_time=self.start_time, stop_time=stop_time)
        except BaseException:
            ex.close()
            raise
        self.instantiations += 1
        log = os.environ.get("STEWARTSIM_INSTANCE_LOG")
        if log:
            with open(log, "a") as f:
                f.write(f"{os.getpid()} {self.system_name}\n")
        return ex, rec, inputs

    def close(self) -> None:
        """Close the kept execution (free the FMU instances); the next run builds a new one."""
        self._kept.close()

    def __enter__(self) -> "FmuSimulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def simulate(self, overrides: Mapping[str, float], stop: int | None = None) -> dict[str, np.ndarray]:
        from stewartsim.fmi.slave import SlaveError
        from stewartsim.system.validation import SystemValidationError

        n = self.n if stop is None else int(stop)
        params = dict(self.fixed)
        params.update({k: float(v) for k, v in overrides.items()})
        stop_time = self.start_time + n * self.step_size
        self.runs += 1
        try:
            if self.reuse:
                return self._run_kept(self._scenario(n), params, stop_time, n)
            ex, rec, _ = self._build(self._scenario(n), params, stop_time)
            try:
                ex.run(stop_time)
                return self._outputs(rec, n)
            finally:
                ex.close()
        except (SlaveError, SystemValidationError) as exc:
            raise SimulationFailed(str(exc)) from None

    def _run_kept(self, scenario, params: dict, stop_time: float, n: int) -> dict[str, np.ndarray]:
        """A run of the kept execution, reset with `params`; closed after any failure but a refused override."""
        from stewartsim.system.validation import SystemValidationError

        if self._kept.value is None:
            self._kept.value = self._build(scenario, None, stop_time)
        ex, rec, inputs = self._kept.value
        if inputs is not None:
            inputs.use(scenario)
        try:
            ex.reset(params or None, stop_time=stop_time)
        except SystemValidationError:
            raise                   # refused before anything was reset: the execution is unchanged
        except BaseException:
            self.close()
            raise
        try:
            ex.run(stop_time)
            return self._outputs(rec, n)
        except BaseException:
            self.close()            # a failed run leaves nothing behind for the next one
            raise

    def _outputs(self, rec, n: int) -> dict[str, np.ndarray]:
        """The recorded outputs on the record's grid; SimulationFailed for a non-finite value."""
        out = {}
        for o in self.outputs:
            col = rec[o]
            out[o] = np.array(col[1:n + 1] if o in self._discrete else col[:n])
            if not np.all(np.isfinite(out[o])):
                k = int(np.argmax(~np.isfinite(out[o])))
                raise SimulationFailed(f"{o} is {out[o][k]} at sample {k} (t = {self.time[k]:.6g} s)")
        return out
