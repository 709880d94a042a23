"""Observers of an execution: a recorder of chosen variables into numpy arrays, and the result writer.

A :class:`Recorder` reads its variables after initialisation and after every
communication step (or every ``interval`` steps) into a preallocated array. A component
that steps every d base steps is read when one of its steps has ended, so a row at time
t holds each component's newest output not later than t (held in between).

:func:`write_results` writes a recorder as CSV plus a JSON side file (system, parameters,
FMU SHA-256 checksums, whether the run completed), each through a temporary file in the
same folder and ``os.replace``: a crash while writing leaves the previous file or none,
never a truncated one.

A :class:`ResultStream` writes the same CSV *while* the run records: rows go to
``<stem>.partial.csv`` (beside it ``<stem>.partial.json`` says ``"state": "running"``,
``"complete": false``), written at least every ``flush_interval`` s of wall time (the
recorder polls it after every row it stores and every chunk the kernel commits). At the
end the partial file becomes the CSV and the side file is replaced after it; the side
file names the CSV's SHA-256, so :func:`results_state` tells a complete run, a run an
error stopped, a run whose process died and a CSV/JSON pair that does not belong together
apart. The bytes are those :func:`write_results` writes.

Call order (an observer's life in an :class:`~stewartsim.master.execution.Execution`)::

    rec = Recorder(["fk.pose.yaw", "trajectory.pose.yaw"])
    execution.add_observer(rec)        # before setup
    execution.run(10.0)                # setup -> bind(execution); initialize -> observe(0);
                                       # after step n -> observe(n + 1)
    rec.time, rec["fk.pose.yaw"]       # numpy arrays, s and SI
    execution.reset(); execution.run() # reset -> rewind(execution): rows start over
                                       # (rec[name] views are overwritten: copy first)
    write_results("run.csv", rec, execution.metadata())

Example
-------
>>> from stewartsim.master.execution import Execution
>>> from stewartsim.master.observer import Recorder
>>> from stewartsim.system.ssp import System
>>> with Execution(System.from_fmus("one", {"traj": "Trajectory"}, step_size=1e-3)) as ex:
...     rec = ex.add_observer(Recorder(["traj.pose.*"]))
...     _ = ex.run(0.01)
>>> rec.values.shape, rec.names[:2]
((11, 6), ['traj.pose.x', 'traj.pose.y'])
"""

from __future__ import annotations

import ctypes
import fnmatch
import hashlib
import io
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from stewartsim.errors import InputError
from stewartsim.files import atomic_write
from stewartsim.fmi.slave import Port

__all__ = ["Observer", "Read", "Recorder", "ResultStream", "expand_patterns",
           "write_results", "read_results", "results_state", "partial_path",
           "check_output"]


class Observer:
    """Base class: ``bind(execution)`` at setup, then ``observe(tick)`` after every step.

    ``tick`` is the number of base steps done (0 after initialisation).
    """

    def bind(self, execution) -> None:  # pragma: no cover - interface
        pass

    def observe(self, tick: int) -> None:  # pragma: no cover - interface
        pass

    def rewind(self, execution) -> None:
        """Start over for another run of the same instances (:meth:`Execution.reset`).

        The default binds again; an observer that keeps ports bound at setup overrides it.
        """
        self.bind(execution)


def expand_patterns(patterns: list[str], available: list[str]) -> list[str]:
    """Names matching ``patterns``: exact names, or shell patterns such as ``fk.pose.*``.

    Square brackets are literal (``leg[1].length``); ``*`` and ``?`` are wildcards. A
    pattern matching nothing is kept as is, so that validation reports it with close names.
    """
    out: list[str] = []
    for p in patterns:
        if p in available or not any(ch in p for ch in "*?"):
            hits = [p]
        else:
            escaped = "".join({"[": "[[]", "]": "[]]"}.get(ch, ch) for ch in p)
            hits = [a for a in available if fnmatch.fnmatchcase(a, escaped)] or [p]
        out += [h for h in hits if h not in out]
    return out


@dataclass(frozen=True, slots=True)
class Read:
    """One get port of a :class:`Recorder`: the variables of one component and type.

    Called when that component's step has ended (ticks divisible by ``every``, its
    decimation). A Float64 port reads straight into the recorder's ``row_buffer``;
    another type's values are copied into the columns ``copy`` of it.
    """

    every: int
    port: Port
    copy: slice | None = None


class Recorder(Observer):
    """Time series of variables ``component.variable`` into numpy arrays.

    Parameters
    ----------
    variables : list of str
        Names ``component.variable``; shell patterns (``fk.pose.*``) are expanded at bind.
    interval : int
        Record every ``interval`` base steps (and after initialisation).

    Attributes
    ----------
    names : list of str
    ticks : ndarray of int64, shape (n,)
        Time of each row in ns.
    time : ndarray, shape (n,), s
    values : ndarray, shape (n, len(names)), SI units of the FMUs
    reads : list of Read
        The get ports bound at setup, slowest component last.
    row_buffer : ctypes array of c_double
        The row the reads fill before it is stored, columns in binding order (``values``
        puts them back in ``names`` order).

    Writers other than :meth:`observe` (the native kernel) ask for room with
    :meth:`storage`, write rows into the arrays it returns and then :meth:`commit` the
    new row count.
    """

    def __init__(self, variables: list[str], interval: int = 1):
        if interval < 1:
            raise ValueError(f"interval must be >= 1, got {interval}")
        self.patterns = list(variables)
        self.names: list[str] = list(variables)
        self.interval = int(interval)
        self._rows = 0
        self._data = np.zeros((0, len(variables)))
        self._ticks = np.zeros(0, dtype=np.int64)
        self._inverse = np.arange(len(variables))
        self.reads: list[Read] = []
        self.row_buffer = (ctypes.c_double * max(len(variables), 1))()
        self._groups: list[tuple] = []   # the reads as tuples, for the Python loop
        self.stream: ResultStream | None = None   # polled after every stored row / commit

    # -- binding -------------------------------------------------------------------------
    def bind(self, execution) -> None:
        """Resolve the names against ``execution`` and bind one get port per slave and type.

        The Float64 ports of all slaves read straight into one buffer (one segment per
        slave), so storing a row is a single copy; columns are put back in ``names``
        order when read.
        """
        self.names = expand_patterns(self.patterns, execution.variable_names())
        execution.check_variables(self.names, "recorded variable")
        self._start_ns, self._step_ns = execution.start_ticks, execution.step_ticks
        by_slave: dict[tuple[str, str], list[tuple[int, str]]] = {}
        for col, full in enumerate(self.names):
            comp, var = full.split(".", 1)
            by_slave.setdefault((comp, execution.variable_type(comp, var)), []).append((col, var))
        m = len(self.names)
        self.row_buffer = big = (ctypes.c_double * max(m, 1))()
        self._buffer = np.ctypeslib.as_array(big)[:m]
        reads: list[Read] = []
        order: list[int] = []
        for (comp, type_), items in by_slave.items():
            slave, k, off = execution.slaves[comp], len(items), len(order)
            names = [v for _, v in items]
            if type_ == "Float64":
                port = slave.port(names, "get",
                                  values=(ctypes.c_double * k).from_buffer(big, 8 * off))
                copy = None
            else:
                port = slave.port(names, "get")
                copy = slice(off, off + k)
            order += [c for c, _ in items]
            reads.append(Read(execution.decimations[comp], port, copy))
        reads.sort(key=lambda r: r.every)
        self.reads = reads
        self._groups = [(r.every, r.port.fn, r.port.prepared,
                         None if r.copy is None else (r.copy, r.port.array), r.port.slave)
                        for r in reads]
        self._inverse = np.argsort(np.array(order, dtype=int)) if order else np.zeros(0, int)
        self._rows = 0
        self._data = np.zeros((0, m))
        self._ticks = np.zeros(0, dtype=np.int64)
        n_rows = execution.expected_steps
        self._reserve(1 + (n_rows // self.interval if n_rows else 1024))

    def rewind(self, execution) -> None:
        """Drop the rows recorded so far and keep the ports (the instances are reused).

        A :class:`ResultStream` attached to the previous run is detached (not finished).
        """
        self._rows = 0
        self.stream = None
        n_rows = execution.expected_steps
        self._reserve(1 + (n_rows // self.interval if n_rows else 1024))

    def _reserve(self, rows: int) -> None:
        if rows > len(self._data):
            data = np.empty((rows, len(self.names)))
            data[:self._rows] = self._data[:self._rows]
            ticks = np.empty(rows, dtype=np.int64)
            ticks[:self._rows] = self._ticks[:self._rows]
            self._data, self._ticks = data, ticks

    def storage(self, extra: int) -> tuple[np.ndarray, np.ndarray, int]:
        """The row arrays with room for ``extra`` more rows, and the rows stored so far.

        Returns
        -------
        (data, ticks, rows)
            ``data``: float64, shape (capacity, len(names)), C order, columns in binding
            order (see ``row_buffer``); ``ticks``: int64, shape (capacity,), ns; rows
            ``0 .. rows - 1`` are stored. Valid until the next call that grows them.
        """
        need = self._rows + int(extra)
        if need > len(self._data):
            self._reserve(max(need, 2 * len(self._data) + 16))
        return self._data, self._ticks, self._rows

    def commit(self, rows: int) -> None:
        """Say that rows ``0 .. rows - 1`` of :meth:`storage`'s arrays are stored."""
        if not 0 <= rows <= len(self._data):
            raise ValueError(f"{rows} rows do not fit the recorder's {len(self._data)}")
        self._rows = int(rows)
        if self.stream is not None:
            self.stream.poll()

    # -- recording -----------------------------------------------------------------------
    def observe(self, tick: int) -> None:
        for d, fn, args, copy, slave in self._groups:
            if tick % d == 0:
                status = fn(*args)
                if status > 1:
                    raise slave.error("get (recorder)", status,
                                      (self._start_ns + tick * self._step_ns) / 1e9)
                if copy is not None:
                    self._buffer[copy[0]] = copy[1]
        if tick % self.interval == 0:
            rows = self._rows
            if rows == len(self._data):
                self._reserve(2 * rows + 16)
            self._data[rows] = self._buffer
            self._ticks[rows] = self._start_ns + tick * self._step_ns
            self._rows = rows + 1
            if self.stream is not None:
                self.stream.poll()

    # -- results -------------------------------------------------------------------------
    @property
    def ticks(self) -> np.ndarray:
        return self._ticks[:self._rows]

    @property
    def time(self) -> np.ndarray:
        return self.ticks / 1e9

    @property
    def values(self) -> np.ndarray:
        """Recorded rows, columns in ``names`` order (a copy)."""
        return self._data[:self._rows][:, self._inverse]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self._data[:self._rows, self._inverse[self.names.index(name)]]
        except ValueError:
            raise KeyError(f"{name!r} is not recorded; the recorder has {self.names}") from None

    def __len__(self) -> int:
        return self._rows

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{"time": ..., name: column, ...}``."""
        out = {"time": self.time}
        values = self.values
        out.update({n: values[:, k] for k, n in enumerate(self.names)})
        return out


def _header(rec: Recorder) -> str:
    return ",".join(["time"] + rec.names) + "\n"


def _rows_text(rec: Recorder, a: int, b: int, f) -> None:
    """Rows ``a .. b - 1`` of ``rec`` as CSV text into ``f`` (blocks of 20,000 rows)."""
    fmt = ["%.15g"] + ["%.17g"] * len(rec.names)
    block = 20_000
    for lo in range(a, b, block):
        hi = min(b, lo + block)
        chunk = np.column_stack([rec._ticks[lo:hi] / 1e9,
                                 rec._data[lo:hi][:, rec._inverse]])
        np.savetxt(f, chunk, delimiter=",", fmt=fmt)


def _csv_writer(rec: Recorder, rows: int) -> Callable[[io.TextIOBase], None]:
    def write(f):
        f.write(_header(rec))
        _rows_text(rec, 0, rows, f)
    return write


def _side(metadata, name: str, sha256: str | None, rec: Recorder, rows: int,
          complete: bool, error: str | None) -> dict[str, Any]:
    side = dict(metadata or {})
    side.update({
        "results": name,
        "results_sha256": sha256,
        "columns": ["time"] + rec.names,
        "rows": rows,
        "time_range": [float(rec._ticks[0] / 1e9), float(rec._ticks[rows - 1] / 1e9)]
        if rows else None,
        "complete": bool(complete),
        "error": error,
    })
    return side


def _dump(side: dict[str, Any]) -> Callable[[io.TextIOBase], None]:
    return lambda f: json.dump(side, f, indent=2, default=str)


def partial_path(path: str | Path) -> Path:
    """Where a :class:`ResultStream` for ``path`` writes while the run goes on:
    ``run.csv`` -> ``run.partial.csv`` (side file ``run.partial.json``)."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix or '.csv'}")


def check_output(path: str | Path, what: str = "--output") -> Path:
    """``path`` as a results CSV that can be written, else :class:`InputError` naming it.

    Refuses a folder, a folder that cannot be created and one that cannot be written
    (checked by creating and removing a file in it), before anything is simulated.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} {path} is a folder; give a file name such as "
                         f"{path / 'run.csv'}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = path.parent / f".{path.name}.{os.getpid()}.probe"
        probe.open("w").close()
        probe.unlink()
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be written: {exc.strerror or exc}") from None
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError(f"{what} {path} cannot be written: permission denied")
    return path


class ResultStream:
    """The CSV of a bound :class:`Recorder`, written while it records.

    Parameters
    ----------
    path : str or Path
        The CSV the run ends as (its side file: suffix .json).
    recorder : Recorder
        Bound (after :meth:`Execution.setup`); the stream attaches itself as
        ``recorder.stream``.
    metadata : dict, optional
        :meth:`Execution.metadata`, written into the partial side file at once.
    flush_interval : float
        s of wall time: pending rows are written at least this often while the
        recorder stores rows (kernel chunks are 1000 steps, so a step slower than
        ``flush_interval / 1000`` s stretches it to one chunk).
    block : int
        Rows formatted and flushed at a time (formatting costs about as much as a
        tank step, so a sample reaches the file within ``flush_interval`` plus one
        block's formatting).

    Notes
    -----
    While running, ``partial_path(path)`` holds the header and every row flushed so far
    (whole lines; a reader drops a torn last line) and its side file says
    ``"state": "running", "complete": false``. :meth:`finish` writes the remaining rows,
    fsyncs, replaces ``path`` with it and then the side file; :meth:`abort` removes
    both partial files. Only a killed process leaves them behind, which is what they
    are for. The bytes of the CSV equal :func:`write_results`'.
    """

    def __init__(self, path: str | Path, recorder: Recorder,
                 metadata: dict[str, Any] | None = None, flush_interval: float = 0.25,
                 block: int = 1000):
        self.path = check_output(path)
        self.partial = partial_path(self.path)
        self.partial_side = self.partial.with_suffix(".json")
        self.recorder = recorder
        self.flush_interval = float(flush_interval)
        self.block = max(1, int(block))
        self.written = 0
        self._sha = hashlib.sha256()
        try:
            self._file = open(self.partial, "wb")
        except OSError as exc:
            raise InputError(f"--output {self.path} cannot be written: {exc}") from None
        try:
            self._emit(_header(recorder))
            side = _side(metadata, self.partial.name, None, recorder, 0, False, None)
            side.update({"state": "running", "final": self.path.name, "rows": None,
                         "time_range": None})
            atomic_write(self.partial_side, _dump(side))
            self._last = time.monotonic()
        except BaseException:
            self.abort()
            raise
        recorder.stream = self

    def _emit(self, text: str) -> None:
        data = text.encode()
        self._sha.update(data)
        self._file.write(data)

    def write_pending(self) -> None:
        """Write the rows recorded since the last write and flush them to the OS."""
        rows = len(self.recorder)
        while rows > self.written:       # blocks, each flushed: rows reach the file early
            b = min(rows, self.written + self.block)
            buf = io.StringIO()
            _rows_text(self.recorder, self.written, b, buf)
            self._emit(buf.getvalue())
            self._file.flush()
            self.written = b
        self._file.flush()
        self._last = time.monotonic()

    def poll(self) -> None:
        """Write pending rows when ``flush_interval`` s have passed since the last write."""
        if time.monotonic() - self._last >= self.flush_interval:
            self.write_pending()

    def finish(self, metadata: dict[str, Any] | None = None, complete: bool = True,
               error: str | None = None) -> tuple[Path, Path]:
        """Write the rest, move the CSV into place, then its side file; returns both paths."""
        try:
            self.write_pending()
            os.fsync(self._file.fileno())
            self._file.close()
            rows = self.written
            side = _side(metadata, self.path.name, self._sha.hexdigest(), self.recorder,
                         rows, complete, error)
            os.replace(self.partial, self.path)
            json_path = self.path.with_suffix(".json")
            atomic_write(json_path, _dump(side))
        except BaseException:
            self.abort()
            raise
        self.partial_side.unlink(missing_ok=True)
        self.recorder.stream = None
        return self.path, json_path

    def abort(self) -> None:
        """Close and remove the partial CSV and its side file (idempotent)."""
        if self.recorder.stream is self:
            self.recorder.stream = None
        self._file.close()
        self.partial.unlink(missing_ok=True)
        self.partial_side.unlink(missing_ok=True)

    def __enter__(self) -> "ResultStream":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if not self._file.closed:
            self.abort()


def write_results(path: str | Path, recorder: Recorder, metadata: dict[str, Any] | None = None,
                  complete: bool = True, error: str | None = None) -> tuple[Path, Path]:
    """Write ``recorder`` as CSV at ``path`` and its side file ``path`` with suffix .json.

    Parameters
    ----------
    path : str or Path
        The CSV (header ``time,component.variable,...``; time in s to 15 significant
        digits, which keeps every nanosecond up to 10^6 s; values SI, 17 digits, so they
        read back bit for bit).
    recorder : Recorder
    metadata : dict, optional
        What :meth:`Execution.metadata` returns: system, parameters, FMU checksums.
    complete : bool
        False for the part of a run that stopped on an error.
    error : str, optional
        The error that stopped the run.

    Returns
    -------
    (csv_path, json_path)
    """
    path = Path(path)
    rows = len(recorder)
    atomic_write(path, _csv_writer(recorder, rows))
    side = _side(metadata, path.name, hashlib.sha256(path.read_bytes()).hexdigest(),
                 recorder, rows, complete, error)
    json_path = path.with_suffix(".json")
    atomic_write(json_path, _dump(side))
    return path, json_path


def _whole_lines(path: Path) -> list[str] | Path:
    """``path``, or its lines without a torn last line when it does not end in a newline."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() == 0:
            return []
        f.seek(-1, os.SEEK_END)
        if f.read(1) == b"\n":
            return path
        f.seek(0)
        return f.read().decode().splitlines()[:-1]


def read_results(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a CSV written by :func:`write_results` or a :class:`ResultStream` (also a
    partial one: a torn last line is dropped) and its side file (empty dict if none)."""
    path = Path(path)
    with open(path) as f:
        header = f.readline().strip().split(",")
    source = _whole_lines(path)
    data = np.loadtxt(source if isinstance(source, Path) else source[1:],
                      delimiter=",", skiprows=1 if isinstance(source, Path) else 0, ndmin=2)
    data = data.reshape(-1, len(header))
    cols = {name: data[:, k] for k, name in enumerate(header)}
    side = path.with_suffix(".json")
    meta = json.loads(side.read_text()) if side.exists() else {}
    return cols, meta


def results_state(path: str | Path) -> str:
    """What the results at ``path`` (the CSV a run was told to write) are.

    Returns
    -------
    str
        ``"complete"``: CSV and side file belong together and the run completed;
        ``"stopped"``: they belong together and an error stopped the run (the rows up to
        it); ``"interrupted"``: the process died while running (the rows flushed so far
        are in :func:`partial_path`); ``"mismatch"``: the side file names another CSV
        (a crash between the two replacements); ``"missing"``: no CSV or no side file.
    """
    path = Path(path)
    part = partial_path(path)
    side_path = path.with_suffix(".json")
    if part.exists() and part.with_suffix(".json").exists():
        return "interrupted"
    if not (path.exists() and side_path.exists()):
        return "missing"
    side = json.loads(side_path.read_text())
    sha = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            sha.update(block)
    if side.get("results_sha256") != sha.hexdigest():
        return "mismatch"
    return "complete" if side.get("complete") else "stopped"
