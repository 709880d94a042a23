"""The master's native kernel: an Execution's schedule run in C, many base steps per call.

The Python loop of :meth:`stewartsim.master.execution.Execution.do_step` makes about 18 ctypes
calls per communication step of the tank simulator (get, set and doStep through the
ports and steppers bound at setup), each costing about half a microsecond of Python on
top of the FMU's own work. The kernel (``stewartsim/master/kernel.c``, a shared library,
:func:`library_path`) runs the same calls from C: :func:`compile_execution` turns the
execution's public plan (:attr:`Execution.plan <stewartsim.master.plan.Plan>`, one list
of calls per tick of the schedule's period, the same one the Python loop runs) into a
flat list of operations

* ``GET`` / ``SET`` (fmi2GetReal / fmi2SetReal, fmi3GetFloat64 / fmi3SetFloat64) with the
  port's function, instance, value references and buffer: the very same C calls on the
  very same buffers as the Python path, so links keep sharing buffers without copies;
* ``DOSTEP`` (fmi2DoStep / fmi3DoStep) with the stepper's step size, at the
  communication point ``(start_ticks + n * step_ticks) / 1e9`` as the Python master
  computes it (bit-identical below 2^53 ns, about 104 days; beyond that a call runs in
  Python);
* ``SCEN``: a component's scenario inputs, read from the scenario sampled in advance
  (the table of :class:`~stewartsim.master.plan.ScenarioSamples` that ``run`` prepares;
  for a bare ``do_step`` the kernel samples the ticks of each chunk the same way), then
  set;
* after every step, per :class:`~stewartsim.master.observer.Recorder`: its Float64
  :attr:`~stewartsim.master.observer.Recorder.reads` of the components whose step ended,
  then ``RECORD`` (copy of its ``row_buffer`` into the arrays of
  :meth:`~stewartsim.master.observer.Recorder.storage`).

:meth:`Kernel.advance` runs ``steps`` in chunks of :data:`CHUNK` steps (one C call each),
so ``run``'s callbacks, Ctrl-C and growing recorders work as before. The C loop stops at
the first status above Warning and says which operation of which step failed; the
execution then raises the same :class:`~stewartsim.fmi.slave.SlaveError` as the Python loop
(component, call, time, the FMU's messages), with the tick and every recorder's rows up
to the last completed step. An FMI 3 step that asks to end the simulation
(``terminateSimulation``, ``earlyReturn``) stops the C loop as it stops the Python loop
(:meth:`~stewartsim.master.execution.Execution.requested`): the kernel hands the step's
flags to the stepper's ``out`` and the execution decides, as for its own loop, where the
run ends and raises :class:`~stewartsim.fmi.slave.SlaveTerminated`.

The kernel is used when the library exists (:func:`library_path`), ``STEWARTSIM_KERNEL``
is not ``0``, the execution's ``use_kernel`` is true at setup, every observer is a
:class:`Recorder` of Float64 variables and every link moves Float64 values; otherwise the
execution keeps its Python loop (the reference) and says why in ``kernel_reason``.

Call order (done by :class:`~stewartsim.master.execution.Execution`, not by users)::

    kernel, reason = attach(execution)     # at the end of setup: a Kernel, or None and why
    kernel.covers(steps)                   # in do_step: True when times stay exact
    kernel.advance(steps)                  # advances execution.tick and the recorders

Example
-------
>>> from stewartsim.master.execution import Execution
>>> from stewartsim.master.observer import Recorder
>>> from stewartsim.system.ssp import System
>>> with Execution(System.from_fmus("one", {"traj": "Trajectory"}, step_size=1e-3)) as ex:
...     rec = ex.add_observer(Recorder(["traj.pose.yaw"]))
...     _ = ex.run(0.01)
>>> len(rec), (ex.kernel is None) == (ex.kernel_reason is not None)
(11, True)
"""

from __future__ import annotations

import ctypes
import logging
import numbers
import os
from pathlib import Path

import numpy as np

from stewartsim.master.observer import Recorder

__all__ = ["LIBRARY_NAME", "CHUNK", "KernelUnsupported", "Kernel", "library_path",
           "load_library", "compile_execution", "attach"]

log = logging.getLogger(__name__)

#: file name of the kernel library (CMake target stewartsim_kernel)
LIBRARY_NAME = "libstewartsim_kernel.so"
#: base steps per C call
CHUNK = 1000
#: integer nanoseconds convert to double exactly below this
EXACT_TICKS = 2 ** 53

# operation codes, as in kernel.c
GET2, SET2, STEP2, SCEN2, GET3, SET3, STEP3, SCEN3, RECORD = range(1, 10)
_CODES = {(2, "get"): GET2, (2, "set"): SET2, (2, "step"): STEP2, (2, "scenario"): SCEN2,
          (3, "get"): GET3, (3, "set"): SET3, (3, "step"): STEP3, (3, "scenario"): SCEN3}
_INTERNAL = {-1: "unknown operation code", -2: "recorder rows exhausted",
             -3: "scenario sample missing"}
#: sk_run's return when an FMI 3 step asked to end the simulation (kernel.c SK_REQUEST)
REQUEST = -4


class _Op(ctypes.Structure):
    _fields_ = [("code", ctypes.c_int32), ("every", ctypes.c_int32),
                ("fn", ctypes.c_void_p), ("instance", ctypes.c_void_p),
                ("vr", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("values", ctypes.c_void_p), ("h", ctypes.c_double),
                ("table", ctypes.c_void_p), ("cols", ctypes.c_void_p),
                ("stride", ctypes.c_int64), ("offset", ctypes.c_int64),
                ("table_rows", ctypes.c_int64), ("data", ctypes.c_void_p),
                ("ticks", ctypes.c_void_p), ("count", ctypes.c_int64),
                ("capacity", ctypes.c_int64)]


class _Plan(ctypes.Structure):
    _fields_ = [("ops", ctypes.POINTER(_Op)), ("first", ctypes.POINTER(ctypes.c_int64)),
                ("period", ctypes.c_int64), ("observe", ctypes.POINTER(_Op)),
                ("n_observe", ctypes.c_int64), ("start_ticks", ctypes.c_int64),
                ("step_ticks", ctypes.c_int64)]


class _Result(ctypes.Structure):
    _fields_ = [("done", ctypes.c_int64), ("tick", ctypes.c_int64), ("op", ctypes.c_int64),
                ("status", ctypes.c_int32), ("observer", ctypes.c_int32),
                ("step_status", ctypes.c_int32), ("terminate", ctypes.c_int32),
                ("early", ctypes.c_int32), ("pad", ctypes.c_int32), ("last", ctypes.c_double)]


class KernelUnsupported(Exception):
    """The execution cannot run in the kernel (the message says why); Python runs it."""


def library_path() -> Path:
    """``$STEWARTSIM_KERNEL_LIBRARY``, else the library that ``pip install`` (setup.py) builds
    into this package, beside this module (``pip install -e .``: in the checkout)."""
    env = os.environ.get("STEWARTSIM_KERNEL_LIBRARY")
    return Path(env) if env else Path(__file__).with_name(LIBRARY_NAME)


_loaded: dict[str, ctypes.CDLL] = {}


def load_library(path: str | Path | None = None) -> tuple[ctypes.CDLL | None, str | None]:
    """(the loaded kernel library, None), or (None, why not) when missing or mismatched."""
    path = Path(path) if path is not None else library_path()
    key = str(path)
    if key in _loaded:
        return _loaded[key], None
    if not path.exists():
        return None, f"no kernel library {path} (build it with `stewartsim build`)"
    try:
        lib = ctypes.CDLL(key)
        lib.sk_layout.argtypes = [ctypes.c_int]
        lib.sk_layout.restype = ctypes.c_int64
        lib.sk_run.argtypes = [ctypes.POINTER(_Plan), ctypes.c_int64, ctypes.c_int64,
                               ctypes.POINTER(_Result)]
        lib.sk_run.restype = ctypes.c_int
    except (OSError, AttributeError) as exc:
        return None, f"kernel library {path} does not load: {exc}"
    layout = [lib.sk_layout(k) for k in range(4)]
    expected = [ctypes.sizeof(_Op), ctypes.sizeof(_Plan), ctypes.sizeof(_Result),
                _Op.count.offset]
    if layout != expected:
        return None, (f"kernel library {path} has another layout ({layout}, this module "
                      f"expects {expected}); rebuild it")
    _loaded[key] = lib
    return lib, None


def _address(obj) -> int:
    return ctypes.addressof(obj)


def _function(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


def _call_op(version: int, kind: str, fn, args) -> _Op:
    """The operation doing what ``fn(*args)`` does for a bound port or stepper."""
    op = _Op()
    op.code = _CODES[(version, kind)]
    op.every = 1
    op.fn = _function(fn)
    op.instance = args[0].value
    if kind == "step":                      # (instance, time, h, noSetFMUStatePrior...)
        op.h = args[2].value
    else:                                   # (instance, refs, n, values[, n])
        op.vr = _address(args[1])
        op.n = args[2].value
        op.values = _address(args[3])
    return op


def _port_op(port, kind: str) -> _Op:
    if port.type != "Float64":
        raise KernelUnsupported(f"{port.slave.name}: a {port.type} port {port.names} (the "
                                "kernel moves Float64 values only)")
    return _call_op(port.slave.fmi_version, kind, port.fn, port.args)


def _recorders(observers) -> list[Recorder]:
    """The observers as Recorders of Float64 variables; KernelUnsupported for any other."""
    recorders: list[Recorder] = []
    for obs in observers:
        if type(obs) is not Recorder:
            raise KernelUnsupported(f"observer {type(obs).__name__} is not a Recorder")
        if any(obs is r for r in recorders):
            raise KernelUnsupported("the same Recorder is added twice")
        if any(read.copy is not None for read in obs.reads):
            raise KernelUnsupported("a Recorder of Int32 or Boolean variables")
        recorders.append(obs)
    return recorders


class Kernel:
    """An execution's schedule compiled for the kernel library; see the module docstring.

    Build with :func:`compile_execution` (or :func:`attach`), after the execution's
    setup has bound its ports, steppers and observers.
    """

    def __init__(self, execution, lib: ctypes.CDLL):
        ex = self.execution = execution
        plan = self.plan = execution.plan
        self._lib = lib
        self._sk_run = lib.sk_run
        recorders = _recorders(ex.observers)
        ops: list[_Op] = []
        first = [0]
        #: the plan's calls in the order of the operations (for error messages)
        self._calls: list = []
        scenario: list[tuple[int, int]] = []     # (index in ops, tick offset)
        self._keep: list = []          # numpy arrays the operations point into
        for tick_calls in plan.ticks:
            for call in tick_calls:
                if call.kind == "scenario":
                    op = _port_op(call.port, "scenario")
                    cols64 = np.ascontiguousarray(call.scenario.columns, dtype=np.int64)
                    self._keep.append(cols64)
                    op.cols = cols64.ctypes.data
                    scenario.append((len(ops), call.offset))
                elif call.kind == "step":
                    st = call.stepper
                    op = _call_op(st.slave.fmi_version, "step", st.fn, st.args)
                else:
                    op = _port_op(call.port, call.kind)
                ops.append(op)
                self._calls.append(call)
            first.append(len(ops))
        observe: list[_Op] = []
        self._observe_slaves: list = []
        records: list[tuple[int, Recorder]] = []  # (index in observe, recorder)
        for rec in recorders:
            for read in rec.reads:
                op = _call_op(read.port.slave.fmi_version, "get", read.port.fn, read.port.args)
                op.every = int(read.every)
                observe.append(op)
                self._observe_slaves.append(read.port.slave)
            op = _Op()
            op.code = RECORD
            op.every = rec.interval
            op.n = len(rec.names)
            op.values = _address(rec.row_buffer)
            records.append((len(observe), rec))
            observe.append(op)
            self._observe_slaves.append(None)
        # contiguous arrays for C (the operations are copied in): scenario and record
        # operations are updated per chunk through views of these arrays
        self._ops = (_Op * max(1, len(ops)))(*ops)
        self._first = (ctypes.c_int64 * len(first))(*first)
        self._observe = (_Op * max(1, len(observe)))(*observe)
        self._scenario_ops = [(self._ops[k], off) for k, off in scenario]
        self._record_ops = [(self._observe[k], rec) for k, rec in records]
        self._plan = _Plan(ctypes.cast(self._ops, ctypes.POINTER(_Op)),
                           ctypes.cast(self._first, ctypes.POINTER(ctypes.c_int64)),
                           plan.period, ctypes.cast(self._observe, ctypes.POINTER(_Op)),
                           len(observe), plan.start_ticks, plan.step_ticks)
        self._plan_ref = ctypes.byref(self._plan)
        self._result = _Result()
        self._table_id: int | None = None
        self._table: np.ndarray | None = None
        self.n_ops = len(ops)
        self.n_observe = len(observe)

    def __repr__(self) -> str:
        return (f"<Kernel {self.execution.system.name}: {self.n_ops} operations over "
                f"{self.plan.period} ticks, {self.n_observe} observer operations>")

    # -- running -------------------------------------------------------------------------
    def covers(self, steps: int) -> bool:
        """True when the times of the next ``steps`` steps convert to double exactly.

        (False for a ``steps`` that is no integer: the Python loop raises as it did.)
        """
        if not isinstance(steps, numbers.Integral):
            return False
        steps = int(steps)
        ex = self.execution
        ends = (ex.start_ticks + ex.tick * ex.step_ticks,
                ex.start_ticks + (ex.tick + max(0, steps)) * ex.step_ticks)
        return max(abs(e) for e in ends) < EXACT_TICKS

    def _prepare(self, n0: int, k: int) -> None:
        """Scenario rows for steps n0 .. n0 + k - 1 and room for the recorders' rows."""
        samples = self.plan.scenario
        if self._scenario_ops:
            offsets = [off for _, off in self._scenario_ops]
            lo, hi = n0 + min(offsets), n0 + k - 1 + max(offsets)
            table = samples.table(lo, hi)
            if id(table[1]) != self._table_id or self._table is None:
                arr = np.ascontiguousarray(table[1], dtype=np.float64)
                n_vars = len(samples.scenario.variables)
                if arr.ndim != 2 or arr.shape[1] != n_vars:
                    raise ValueError(f"the scenario sampled {arr.shape} values for "
                                     f"{n_vars} variables")
                self._table, self._table_id, self._table_src = arr, id(table[1]), table[1]
            for op, off in self._scenario_ops:
                op.table = self._table.ctypes.data
                op.stride = self._table.shape[1]
                op.table_rows = self._table.shape[0]
                op.offset = off - table[0]
        for op, rec in self._record_ops:
            iv = rec.interval
            data, ticks, rows = rec.storage((n0 + k) // iv - n0 // iv)
            if not (data.flags.c_contiguous and data.dtype == np.float64
                    and data.shape[1:] == (len(rec.names),) and ticks.dtype == np.int64):
                raise KernelUnsupported("a Recorder whose arrays are not C float64/int64")
            op.data = data.ctypes.data
            op.ticks = ticks.ctypes.data
            op.count = rows
            op.capacity = len(data)

    def advance(self, steps: int) -> None:
        """Run ``steps`` base steps from the execution's tick, in chunks of :data:`CHUNK`.

        Advances ``execution.tick`` and the recorders' rows as the Python loop does; an
        FMU status above Warning raises the execution's :class:`SlaveError`.
        """
        ex = self.execution
        ex.tick = int(ex.tick)
        end = ex.tick + int(steps)
        res = self._result
        while ex.tick < end or (ex.stop_request is not None
                                and ex.tick >= ex.stop_request.tick):
            n0 = ex.tick
            k = min(CHUNK, end - n0)
            if ex.stop_request is not None:     # a step asked to end: stop at its end
                if n0 >= ex.stop_request.tick:
                    raise ex.stop_at_request()
                k = min(k, ex.stop_request.tick - n0)
            self._prepare(n0, k)
            res.done, res.status, res.observer = 0, 0, 0
            try:
                status = self._sk_run(self._plan_ref, n0, k, res)
            finally:
                done = res.done
                ex.tick = n0 + done
                for op, rec in self._record_ops:
                    rec.commit(op.count)
                last = res.tick if res.status and not res.observer else n0 + done - 1
                if last >= n0:
                    self.plan.time.value = (ex.start_ticks + last * ex.step_ticks) / 1e9
            if status == 0:
                continue
            if status == REQUEST or (status > 0 and not res.observer):
                self._flags_to_stepper(self._calls[res.op])
            if status == REQUEST:
                ex.requested(self._calls[res.op], res.step_status, res.tick)
                continue
            if status < 0:
                raise RuntimeError(f"stewartsim kernel: {_INTERNAL.get(status, status)} "
                                   f"(operation {res.op}, tick {res.tick})")
            if res.observer:
                slave = self._observe_slaves[res.op]
                raise slave.error("get (recorder)", status,
                                  (ex.start_ticks + res.tick * ex.step_ticks) / 1e9)
            raise ex.fail(self._calls[res.op], status, res.tick)

    def _flags_to_stepper(self, call) -> None:
        """Copy what the C loop's fmi3DoStep returned into the stepper's ``out``."""
        out = call.stepper.out if call.kind == "step" else None
        if out is not None:
            res = self._result
            out[1].value, out[2].value = bool(res.terminate), bool(res.early)
            out[3].value = res.last


def compile_execution(execution, lib: ctypes.CDLL | None = None) -> Kernel:
    """The :class:`Kernel` of a set-up execution; KernelUnsupported says why there is none."""
    if lib is None:
        lib, reason = load_library()
        if lib is None:
            raise KernelUnsupported(reason)
    return Kernel(execution, lib)


def attach(execution) -> tuple[Kernel | None, str | None]:
    """(Kernel, None) for a set-up execution, or (None, why the Python loop runs it).

    Never raises: an unexpected failure to compile is logged and the Python loop runs.
    """
    if os.environ.get("STEWARTSIM_KERNEL", "1").strip() in ("0", "off", "no", "false"):
        return None, "STEWARTSIM_KERNEL=0"
    lib, reason = load_library()
    if lib is None:
        log.debug("%s: Python loop: %s", execution.system.name, reason)
        return None, reason
    try:
        return compile_execution(execution, lib), None
    except KernelUnsupported as exc:
        log.debug("%s: Python loop: %s", execution.system.name, exc)
        return None, str(exc)
    except Exception as exc:  # pragma: no cover - a bug here must not stop a run
        log.warning("%s: the kernel could not compile the schedule (%r); running the "
                    "Python loop", execution.system.name, exc)
        return None, f"kernel compile failed: {exc!r}"
