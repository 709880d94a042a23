"""One FMU instance as the master sees it: load, parameterise, initialise, step, read.

A thin Pythonic layer over fmpy's ``FMU2Slave`` / ``FMU3Slave`` (which mirror the C API
one to one). Variables are addressed by name; hot loops resolve names once with
:meth:`Slave.refs` and then use :meth:`Slave.get_float64` / :meth:`Slave.set_float64`.
A co-simulation master that needs more speed binds a :class:`Port` (one C call moving a
fixed list of values through a preallocated buffer) and a :class:`Stepper` (one C call of
DoStep) once, then calls them without any Python-side conversion; they return the raw FMI
status, and :meth:`Slave.error` turns a failed status into a :class:`SlaveError`.

An FMU may ask to end the simulation: FMI 3 ``fmi3DoStep`` sets ``terminateSimulation``
(with OK, Warning or Discard) or returns early (``earlyReturn``, ``lastSuccessfulTime``);
an FMI 2 FMU returns Discard and then answers ``fmi2GetBooleanStatus(fmi2Terminated)``
with true. :meth:`Slave.termination` reads that request after a step (the stepper's flags
for FMI 3, the status calls for FMI 2) and :class:`SlaveTerminated` (a
:class:`SlaveError`) reports it: which instance asked, at which time the run ends.

Call order (stated once, checked by fmpy and by the FMU's own state machine)::

    slave = Slave.load("ActuatorServo", fmi_version=2, instance_name="servo")
    slave.set_parameters({"servo.wn": 60.0})   # before initialize
    slave.initialize(start_time=0.0)            # enter + exit initialisation mode
    slave.set({"command[1].position": 0.1})
    slave.step(0.0, 0.001)                      # raises SlaveError on error or discard
    slave.get(["actuator[1].position"])
    slave.reset()                               # optional: back to instantiated, again
    slave.close()                               # terminate + free

Example
-------
>>> from stewartsim.fmi.slave import Slave
>>> ik = Slave.load("InverseKinematics")
>>> ik.initialize()
>>> round(ik.get(["leg[1].length"])[0], 4)
1.4692
>>> ik.close()
"""

from __future__ import annotations

import ctypes
import difflib
import hashlib
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import extract
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from stewartsim.errors import RunFailed
from stewartsim.fmi.model_description import ModelDescription, Variable, model_description
from stewartsim.paths import fmu_path

__all__ = ["SlaveError", "SlaveTerminated", "Termination", "LogRecord", "Slave", "Port", "Stepper", "fmu_checksum",
           "native_handle"]

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class SlaveError(RunFailed):
    """An FMU call failed: names the instance, the simulation time and the FMU's messages."""

    def __init__(self, instance: str, time: float | None, call: str, status: str,
                 messages: list[str]):
        self.instance, self.time, self.call, self.status = instance, time, call, status
        self.messages = messages
        when = f" at t = {time:.9g} s" if time is not None else ""
        detail = "; ".join(messages[-5:]) or "the FMU logged no message"
        super().__init__(f"{instance}: {call} returned {status}{when}: {detail}")


@dataclass(frozen=True)
class Termination:
    """An FMU's request to end the simulation, read after one of its steps.

    Attributes
    ----------
    reason : {"terminateSimulation", "earlyReturn", "fmi2Terminated"}
        How it asked: FMI 3 ``terminateSimulation`` at the end of a completed step, an
        FMI 3 early return, or FMI 2 ``fmi2Terminated`` after a Discard.
    last_time : float or None
        ``lastSuccessfulTime`` (FMI 3 early return; FMI 2: ``fmi2LastSuccessfulTime`` when
        the FMU answers it), s.
    """

    reason: str
    last_time: float | None = None

    @property
    def step_completed(self) -> bool:
        """True when the step reached its end (terminateSimulation without early return)."""
        return self.reason == "terminateSimulation"


class SlaveTerminated(SlaveError):
    """An FMU asked to end the simulation (see :class:`Termination`); the run ended at ``time``.

    ``step_status`` is the step's FMI status; ``status`` is that status when it is a
    failure (Discard), else ``"Terminated"`` (what a caller that sorts failures by status
    sees: the run did not reach its stop time, yet the step returned OK or Warning).
    ``step_time`` is the communication point of the step that asked, ``time`` where the
    run ended (the end of that step, or its start when the step did not complete: an
    early return or a Discard).
    """

    def __init__(self, instance: str, time: float, call: str, status: str,
                 messages: list[str], termination: Termination, step_time: float):
        self.termination, self.step_time, self.step_status = termination, step_time, status
        super().__init__(instance, time, call,
                         status if status not in ("OK", "Warning") else "Terminated", messages)
        how = {"terminateSimulation": "with terminateSimulation",
               "earlyReturn": "early (earlyReturn)",
               "fmi2Terminated": "and fmi2Terminated"}
        last = termination.last_time
        detail = "; ".join(messages[-5:])
        self.args = (
            f"{instance}: {call} returned {status} at t = {step_time:.9g} s "
            f"{how.get(termination.reason, termination.reason)}"
            + (f", lastSuccessfulTime = {last:.9g} s" if last is not None else "")
            + f": the FMU asked to terminate the simulation; the run ended at "
              f"t = {time:.9g} s" + (f": {detail}" if detail else ""),)

    def __str__(self) -> str:
        return self.args[0]


@dataclass
class LogRecord:
    """One message the FMU sent through its logger."""

    status: str
    category: str
    message: str


#: C type of one value, by FMI version and model-description type
_CTYPES = {2: {"Float64": ctypes.c_double, "Int32": ctypes.c_int, "Boolean": ctypes.c_int},
           3: {"Float64": ctypes.c_double, "Int32": ctypes.c_int32, "Boolean": ctypes.c_bool}}
#: C function names, by FMI version, type and direction
_FUNCTIONS = {2: {"Float64": ("fmi2GetReal", "fmi2SetReal"),
                  "Int32": ("fmi2GetInteger", "fmi2SetInteger"),
                  "Boolean": ("fmi2GetBoolean", "fmi2SetBoolean")},
              3: {"Float64": ("fmi3GetFloat64", "fmi3SetFloat64"),
                  "Int32": ("fmi3GetInt32", "fmi3SetInt32"),
                  "Boolean": ("fmi3GetBoolean", "fmi3SetBoolean")}}


class _RawFunction(ctypes._CFuncPtr):
    """The type of the raw C calls of ports and steppers: cdecl, returning the FMI status.

    What ``ctypes.PYFUNCTYPE(ctypes.c_int)`` makes, with two costs of every call less (a
    get of six values is some 3300 instructions of ctypes and libffi around 300 of the
    FMU's): the GIL stays held (as for a ``PyDLL`` function: the calls are short, and
    releasing and taking it back costs about a tenth of such a call), and no restype is
    set, so ctypes hands back the C ``int`` it returns as a Python int without looking up
    a type's format (the base ``_CFuncPtr`` is the one ctypes' own function types have).
    """

    _flags_ = ctypes._FUNCFLAG_CDECL | ctypes._FUNCFLAG_PYTHONAPI


def native_handle(fmu: FMU2Slave | FMU3Slave) -> tuple[ctypes.CDLL, int]:
    """The shared library and the instance pointer of an instantiated fmpy FMU object.

    The one place the project reaches below fmpy's call-by-call API: fmpy's
    ``FMU2Slave`` / ``FMU3Slave`` keep the ``ctypes.CDLL`` they loaded as ``dll`` and the
    ``fmi2Component`` / ``fmi3Instance`` from instantiate as ``component``; fmpy offers no
    accessor for either. :meth:`Slave.port` and :meth:`Slave.stepper` bind raw C calls
    through them. ``tests/fmi/test_slave.py`` fails when fmpy renames or changes them.

    Returns
    -------
    (dll, instance)
        The library and the instance pointer as an int.
    """
    dll, instance = getattr(fmu, "dll", None), getattr(fmu, "component", None)
    if not isinstance(dll, ctypes.CDLL) or not instance:
        raise RuntimeError(f"fmpy {type(fmu).__name__} has no loaded library ('dll') or no "
                           "instance ('component'): fmpy changed, or the FMU is not "
                           "instantiated")
    return dll, int(instance.value if isinstance(instance, ctypes.c_void_p) else instance)


def _prepared(args: tuple, keep=None) -> tuple:
    """``args`` of a raw call as ctypes converts them, made once (same call, less work).

    ctypes turns every ctypes object passed to a function without argtypes into a
    parameter object, per call (an allocation, and for a number a lookup of its format);
    a parameter object passed instead is used as it is. Arrays become ``byref`` (the
    address of their buffer, which is how an array is passed: later writes to the buffer
    are seen), numbers their ``from_param`` (their value now: for arguments that never
    change, which every one but ``keep``, the shared communication point, is);
    parameter objects (``byref``) and Python ints stay.
    """
    out = []
    for a in args:
        if a is keep:
            out.append(a)
        elif isinstance(a, ctypes.Array):
            out.append(ctypes.byref(a))
        elif isinstance(a, _NUMBERS):
            out.append(type(a).from_param(a.value))
        else:
            out.append(a)
    return tuple(out)


#: the ctypes number types of raw calls' arguments (instance, counts, step size, flags)
_NUMBERS = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double, ctypes.c_bool, ctypes.c_int)


class Port:
    """A fixed list of variables of one slave moved by one C call: ``port()`` -> FMI status.

    ``values`` is the ctypes buffer read or written; pass the same buffer to a get port of
    one slave and a set port of another to move values between them without copying.
    Bind with :meth:`Slave.port`. ``fn(*args)`` is the call with ctypes objects
    (``(instance, refs, n, values[, n])``, what the native kernel reads);
    ``fn(*prepared)`` is the same call with each argument already as ctypes converts it
    (:func:`_prepared`), which hot loops use.
    """

    __slots__ = ("slave", "names", "type", "direction", "values", "fn", "args", "prepared")

    def __init__(self, slave: "Slave", names: list[str], type_: str, direction: str, fn,
                 args: tuple, values):
        self.slave, self.names, self.type, self.direction = slave, names, type_, direction
        self.values, self.fn, self.args = values, fn, args
        self.prepared = _prepared(args)

    def __call__(self) -> int:
        return self.fn(*self.prepared)

    @property
    def array(self) -> np.ndarray:
        """A numpy view of the buffer (no copy)."""
        return np.ctypeslib.as_array(self.values)


class Stepper:
    """DoStep of one slave with a fixed step size as one C call: ``stepper()`` -> FMI status.

    The communication point is read from ``time`` (a ``ctypes.c_double`` shared by every
    stepper of a master, set once per communication step). Bind with :meth:`Slave.stepper`.
    ``out`` (FMI 3; None for FMI 2) holds what fmi3DoStep returned through its pointers:
    ``eventHandlingNeeded``, ``terminateSimulation``, ``earlyReturn``,
    ``lastSuccessfulTime``; :attr:`requested` is true when the FMU asked to stop.
    ``args`` and ``prepared`` as for :class:`Port` (``time`` stays itself in both).
    """

    __slots__ = ("slave", "step_size", "time", "fn", "args", "out", "prepared")

    def __init__(self, slave: "Slave", step_size: float, time: ctypes.c_double, fn, args,
                 out=None):
        self.slave, self.step_size, self.time, self.fn, self.args = \
            slave, step_size, time, fn, args
        self.out = out
        self.prepared = _prepared(args, keep=time)

    def __call__(self) -> int:
        return self.fn(*self.prepared)

    @property
    def requested(self) -> bool:
        """FMI 3: the last step set ``terminateSimulation`` or ``earlyReturn``."""
        out = self.out
        return out is not None and (out[1].value or out[2].value)


def fmu_checksum(path: str | Path) -> str:
    """SHA-256 of an FMU file, for result side files."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class Slave:
    """A loaded and instantiated co-simulation FMU (FMI 2.0 or 3.0).

    Use :meth:`load`; then ``set_parameters`` -> ``initialize`` -> ``set``/``step``/``get``
    -> ``close``.
    """

    def __init__(self, path: str | Path, instance_name: str | None = None,
                 logging_on: bool = False):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"FMU {self.path} does not exist (run `stewartsim build`)")
        self.model_description: ModelDescription = model_description(self.path)
        md = self.model_description
        self.fmi_version = md.fmi_version
        self.name = instance_name or md.model_identifier
        #: the model description's variables by name
        self.variables: dict[str, Variable] = md.variables
        self.log: list[LogRecord] = []
        self.time: float | None = None
        self._unzip = extract(str(self.path), unzipdir=tempfile.mkdtemp(prefix="stewartsim-"))
        cls = FMU2Slave if self.fmi_version == 2 else FMU3Slave
        self._fmu = cls(guid=md.token, unzipDirectory=self._unzip,
                        modelIdentifier=md.model_identifier, instanceName=self.name)
        try:
            if self.fmi_version == 3:
                self._fmu.instantiate(loggingOn=logging_on, logMessage=self._on_log)
            else:
                self._instantiate2(logging_on)
        except Exception as exc:  # fmpy says only "Failed to instantiate model"
            shutil.rmtree(self._unzip, ignore_errors=True)
            msgs = [r.message for r in self.log] or [str(exc)]
            raise SlaveError(self.name, None, f"instantiate {self.path.name}", "Error",
                             msgs) from None
        if self.fmi_version == 2:
            self._getf, self._setf = self._fmu.getReal, self._fmu.setReal
            self._geti, self._seti = self._fmu.getInteger, self._fmu.setInteger
        else:
            self._getf, self._setf = self._fmu.getFloat64, self._fmu.setFloat64
            self._geti, self._seti = self._fmu.getInt32, self._fmu.setInt32
        self._getb, self._setb = self._fmu.getBoolean, self._fmu.setBoolean
        self._closed = False

    # -- construction ------------------------------------------------------------------
    @classmethod
    def load(cls, name_or_path: str | Path, fmi_version: int = 2,
             instance_name: str | None = None, logging_on: bool = False) -> "Slave":
        """Load a built component by name (from fmus/fmiN/) or an FMU by path."""
        p = Path(name_or_path)
        if p.suffix != ".fmu":
            p = fmu_path(str(name_or_path), fmi_version)
        return cls(p, instance_name=instance_name, logging_on=logging_on)

    def _instantiate2(self, logging_on: bool) -> None:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, \
            fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free
        self._logger2 = fmi2CallbackLoggerTYPE(
            lambda env, inst, status, cat, msg: self._on_log(None, status, cat, msg))
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger2
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks2 = callbacks
        self._fmu.instantiate(loggingOn=logging_on, callbacks=callbacks)

    def _on_log(self, env, status, category, message) -> None:
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        cat = category.decode(errors="replace") if isinstance(category, bytes) else str(category)
        self.log.append(LogRecord(_STATUS.get(int(status), str(status)), cat, text))

    # -- helpers -----------------------------------------------------------------------
    def _call(self, call: str, fn, *args):
        """Run one FMU call; turn fmpy's exception into a SlaveError with the FMU's messages."""
        n_before = len(self.log)
        try:
            return fn(*args)
        except Exception as exc:  # fmpy raises FMICallException (status > warning)
            status = _STATUS.get(getattr(exc, "status", 3), "Error")
            msgs = [r.message for r in self.log[n_before:]] or [str(exc)]
            raise SlaveError(self.name, self.time, call, status, msgs) from None

    def variable(self, name: str) -> Variable:
        """The variable called ``name``; KeyError lists close names when there is none."""
        try:
            return self.variables[name]
        except KeyError:
            close = difflib.get_close_matches(name, self.variables, n=4)
            hint = f"; did you mean {close}?" if close else ""
            raise KeyError(f"{self.name} ({self.path.name}) has no variable {name!r}{hint}") \
                from None

    def refs(self, names: list[str]) -> list[int]:
        """Value references of ``names`` (Float64 variables for get/set_float64)."""
        return [self.variable(n).vr for n in names]

    # -- values ------------------------------------------------------------------------
    def get_float64(self, refs: list[int]) -> list[float]:
        return self._call("get", self._getf, refs)

    def set_float64(self, refs: list[int], values) -> None:
        self._call("set", self._setf, refs, [float(v) for v in values])

    def get(self, names: list[str]) -> list:
        """Values of ``names`` of any type, in order."""
        out = []
        for n in names:
            v = self.variable(n)
            getter = {"Float64": self._getf, "Int32": self._geti, "Boolean": self._getb}[v.type]
            out.append(self._call(f"get {n}", getter, [v.vr])[0])
        return out

    def set(self, values: dict) -> None:
        """Set variables by name; type follows the model description."""
        for n, value in values.items():
            v = self.variable(n)
            if v.type == "Float64":
                value = float(value)
                if not np.isfinite(value):
                    raise ValueError(f"{self.name}: value {value} for {n} is not finite")
                self._call(f"set {n}", self._setf, [v.vr], [value])
            elif v.type == "Int32":
                if float(value) != int(value):
                    raise ValueError(f"{self.name}: value {value!r} for {n} is not an integer")
                self._call(f"set {n}", self._seti, [v.vr], [int(value)])
            elif v.type == "Boolean":
                self._call(f"set {n}", self._setb, [v.vr], [bool(value)])
            else:
                raise TypeError(f"{self.name}: {n} has unsupported type {v.type}")

    # -- raw fast path ---------------------------------------------------------------
    def _raw(self, name: str):
        """The FMU's C function ``name`` and the instance pointer (see :func:`native_handle`).

        A fresh :class:`_RawFunction` (no argtypes: callers pass ctypes objects), so
        fmpy's own bindings of the same function keep theirs.
        """
        dll, instance = native_handle(self._fmu)
        fn = _RawFunction(ctypes.cast(dll[name], ctypes.c_void_p).value)
        return fn, ctypes.c_void_p(instance)

    def port(self, names: list[str], direction: str, values=None) -> Port:
        """Bind a get or set of ``names`` (all of one type) to one C call.

        Parameters
        ----------
        names : list of str
            Variables, all Float64, all Int32 or all Boolean.
        direction : {"get", "set"}
        values : ctypes array, optional
            Buffer to read into or write from (default: a new one); its element type must
            be the C type of the variables for this FMI version.
        """
        if direction not in ("get", "set"):
            raise ValueError(f"direction must be 'get' or 'set', got {direction!r}")
        types = {self.variable(n).type for n in names}
        if len(types) != 1:
            raise TypeError(f"{self.name}: a port moves one type, got {sorted(types)} for {names}")
        type_ = types.pop()
        ctype = _CTYPES[self.fmi_version][type_]
        n = len(names)
        if values is None:
            values = (ctype * n)()
        elif len(values) != n or values._type_ is not ctype:
            raise TypeError(f"{self.name}: buffer of {len(values)} {values._type_.__name__} "
                            f"does not fit {n} {type_} values ({ctype.__name__})")
        refs = (ctypes.c_uint * n)(*self.refs(names))
        fn, handle = self._raw(_FUNCTIONS[self.fmi_version][type_][direction == "set"])
        if self.fmi_version == 2:
            args = (handle, refs, ctypes.c_size_t(n), values)
        else:
            args = (handle, refs, ctypes.c_size_t(n), values, ctypes.c_size_t(n))
        return Port(self, list(names), type_, direction, fn, args, values)

    def stepper(self, step_size: float, time: ctypes.c_double) -> Stepper:
        """Bind DoStep(``time.value``, ``step_size``) to one C call (see :class:`Stepper`)."""
        h = ctypes.c_double(step_size)
        if self.fmi_version == 2:
            fn, handle = self._raw("fmi2DoStep")
            args = (handle, time, h, 1)     # fmi2Boolean is a C int: a Python int is one
        else:
            fn, handle = self._raw("fmi3DoStep")
            out = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
            args = (handle, time, h, ctypes.c_bool(True)) + tuple(ctypes.byref(o) for o in out)
            return Stepper(self, step_size, time, fn, args, out)
        return Stepper(self, step_size, time, fn, args)

    def termination(self, status: int, stepper: Stepper | None = None) -> Termination | None:
        """The FMU's request to end the simulation after a step that returned ``status``.

        FMI 3: from ``stepper.out`` (what fmi3DoStep returned), which is cleared.
        FMI 2: after a Discard, ``fmi2GetBooleanStatus(fmi2Terminated)`` (and
        ``fmi2GetRealStatus(fmi2LastSuccessfulTime)``); an FMU that does not answer
        them (a status other than OK) does not ask. None when it does not ask.
        """
        if self.fmi_version == 3:
            if stepper is None or stepper.out is None or not stepper.requested:
                return None
            _, terminate, early, last = stepper.out
            result = Termination("earlyReturn" if early.value else "terminateSimulation",
                                 last.value if early.value else None)
            terminate.value = early.value = False
            return result
        if int(status) != 2:
            return None
        flag, real = ctypes.c_int(0), ctypes.c_double(float("nan"))
        fn, handle = self._raw("fmi2GetBooleanStatus")
        if fn(handle, ctypes.c_int(3), ctypes.byref(flag)) != 0 or not flag.value:  # fmi2Terminated
            return None
        fn, handle = self._raw("fmi2GetRealStatus")
        ok = fn(handle, ctypes.c_int(2), ctypes.byref(real)) == 0   # fmi2LastSuccessfulTime
        return Termination("fmi2Terminated", real.value if ok and np.isfinite(real.value) else None)

    def terminated(self, call: str, status: int, termination: Termination, step_time: float,
                   time: float) -> SlaveTerminated:
        """The :class:`SlaveTerminated` for ``termination`` of the step from ``step_time``."""
        self.time = time
        msgs = [r.message for r in self.log[-8:] if r.status != "OK"]
        return SlaveTerminated(self.name, time, call, _STATUS.get(int(status), str(status)),
                               msgs, termination, step_time)

    def error(self, call: str, status: int, time: float | None) -> SlaveError:
        """The :class:`SlaveError` for a raw call that returned ``status`` at ``time``."""
        self.time = time
        bad = [r.message for r in self.log[-8:] if r.status in ("Discard", "Error", "Fatal")]
        msgs = bad or [r.message for r in self.log[-1:]]
        return SlaveError(self.name, time, call, _STATUS.get(int(status), str(status)), msgs)

    def set_parameters(self, values: dict) -> None:
        """Set parameters (before :meth:`initialize`), checking causality and min/max."""
        for n, value in values.items():
            v = self.variable(n)
            if v.causality not in ("parameter", "input"):
                raise ValueError(f"{self.name}: {n} is an {v.causality}, not a parameter")
            for bound, ok in ((v.min, lambda b: float(value) >= float(b)),
                              (v.max, lambda b: float(value) <= float(b))):
                if bound is not None and not ok(bound):
                    raise ValueError(f"{self.name}: parameter {n} = {value} is outside "
                                     f"[{v.min}, {v.max}]")
        self.set(values)

    # -- lifecycle ---------------------------------------------------------------------
    def initialize(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Enter and exit initialisation mode."""
        self.time = start_time
        if self.fmi_version == 2:
            self._call("setupExperiment", self._fmu.setupExperiment, None, start_time, stop_time)
            self._call("enterInitializationMode", self._fmu.enterInitializationMode)
        else:
            self._call("enterInitializationMode", self._fmu.enterInitializationMode,
                       None, start_time, stop_time)
        self._call("exitInitializationMode", self._fmu.exitInitializationMode)

    def enter_initialization(self, start_time: float = 0.0) -> None:
        """Enter initialisation mode only (for masters that exchange initial values)."""
        self.time = start_time
        if self.fmi_version == 2:
            self._call("setupExperiment", self._fmu.setupExperiment, None, start_time, None)
            self._call("enterInitializationMode", self._fmu.enterInitializationMode)
        else:
            self._call("enterInitializationMode", self._fmu.enterInitializationMode,
                       None, start_time, None)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self._fmu.exitInitializationMode)

    def step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h``; raises :class:`SlaveError` on discard or error.

        :class:`SlaveTerminated` (a SlaveError) when the FMU asks to end the simulation.
        """
        self.time = t
        try:
            out = self._call("doStep", self._fmu.doStep, t, h)
        except SlaveError as exc:
            request = self.termination(2) if exc.status == "Discard" else None
            if request is None:
                raise
            raise self.terminated("doStep", 2, request, t, t) from None
        if self.fmi_version == 3 and (out[1] or out[2]):
            request = Termination("earlyReturn" if out[2] else "terminateSimulation",
                                  out[3] if out[2] else None)
            end = t + h if request.step_completed else t
            raise self.terminated("doStep", 0, request, t, end)
        self.time = t + h

    def reset(self) -> None:
        """Back to the instantiated state and start values (fmi2Reset / fmi3Reset).

        The instance, its library and every port and stepper bound to it stay valid;
        the log of the previous run is dropped.
        """
        self._call("reset", self._fmu.reset)
        self.log.clear()
        self.time = None

    def close(self) -> None:
        """Terminate (when possible) and free the instance; remove the unpacked FMU."""
        if self._closed:
            return
        self._closed = True
        try:
            self._fmu.terminate()
        except Exception:
            pass
        try:
            self._fmu.freeInstance()
        except Exception:
            pass
        try:
            self._fmu.fmi2FreeInstance = None
        except Exception:
            pass
        shutil.rmtree(self._unzip, ignore_errors=True)

    @property
    def closed(self) -> bool:
        """True after :meth:`close` (the instance is freed)."""
        return self._closed

    def __enter__(self) -> "Slave":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
