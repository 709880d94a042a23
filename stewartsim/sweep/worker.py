"""One worker's side of a sweep: run a batch of runs on reused FMU instances, one row each.

:func:`run_batch` is the task every runner executes (in-process for ``--workers 0``, on
Dask workers otherwise). Each worker thread keeps one
:class:`~stewartsim.master.execution.Execution` per :class:`Job` (the system with the
spec's fixed parameters, set up once) and runs every run on it:
:meth:`~stewartsim.master.execution.Execution.reset` with the run's parameters, ``run``
to the stop time, the metrics from the recorder. A reset execution gives the same bits
as a fresh one, so a row does not depend on which worker ran it or after what.

A run that fails is a row too: ``status`` ``invalid`` (a value the FMU's model
description refuses: type, range), ``discard`` / ``error`` / ``fatal`` (the FMU's status
during initialisation or a step; the metrics are NaN), ``terminated`` (an FMU asked to end
the simulation before the stop time), ``failed`` (any other exception);
``message`` says what happened. After a failed run the instances are reset as usual; when
even the reset fails they are freed and the next run loads them again.

Example
-------
>>> from stewartsim.sweep.metrics import metrics_from_dict
>>> from stewartsim.system.ssp import System
>>> traj = System.from_fmus("one", {"traj": "Trajectory"}, step_size=1e-3)
>>> job = Job(traj, stop_time=0.01, names=("traj.z.offset",), record=("traj.pose.z",),
...           metrics=tuple(metrics_from_dict({"name": "z", "signal": "traj.pose.z",
...                                            "statistic": "final"})))
>>> rows = run_batch(job, [(0, [0.01]), (1, [-5.0])])
>>> [(r["run"], r["status"], r["z"]) for r in rows][:1]
[(0, 'ok', 0.01)]
>>> forget()
"""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from stewartsim.errors import InputError
from stewartsim.fmi.slave import SlaveError
from stewartsim.master.execution import Execution
from stewartsim.master.observer import Recorder

__all__ = ["Job", "run_batch", "forget", "worker_name", "STATUSES"]

#: row statuses: ok, then the failures
STATUSES = ("ok", "invalid", "discard", "terminated", "error", "fatal", "failed")

_local = threading.local()


@dataclass(frozen=True)
class Job:
    """What every run of a sweep shares (picklable: it travels to the workers).

    Attributes
    ----------
    system : str, Path or System
        What :class:`~stewartsim.master.execution.Execution` loads.
    stop_time : float
        s, every run.
    names : tuple of str
        The varied parameters, in the order of each run's values.
    record : tuple of str
        Variables (patterns) the recorder keeps.
    metrics : tuple of MetricSpec
    parameters : dict
        Fixed overrides of every run.
    step_size, algorithm, fmi_version
        As for Execution.
    key : str
        Identifies the job (the spec's digest): a worker reuses instances per key.
    """

    system: Any
    stop_time: float
    names: tuple[str, ...]
    record: tuple[str, ...]
    metrics: tuple
    parameters: dict = field(default_factory=dict)
    step_size: float | None = None
    algorithm: str = "gauss-seidel"
    fmi_version: int | None = None
    key: str = ""


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def _open(job: Job) -> tuple[Execution, Recorder]:
    ex = Execution(job.system, step_size=job.step_size, algorithm=job.algorithm,
                   parameters=dict(job.parameters) or None, fmi_version=job.fmi_version)
    rec = ex.add_observer(Recorder(list(job.record)))
    ex.setup(stop_time=job.stop_time)
    return ex, rec


def _cached(job: Job) -> tuple[Execution, Recorder]:
    """This thread's execution of ``job`` (the same key: the same instances)."""
    key = job.key or id(job)          # no key: reuse within this Job object only
    entry = getattr(_local, "entry", None)
    if entry is not None and entry[0] == key:
        return entry[1], entry[2]
    forget()
    ex, rec = _open(job)
    _local.entry = (key, ex, rec)
    return ex, rec


def forget() -> None:
    """Free this thread's cached instances (the next run loads them again)."""
    entry = getattr(_local, "entry", None)
    _local.entry = None
    if entry is not None:
        entry[1].close()


def _reset(job: Job, overrides: dict) -> tuple[Execution, Recorder]:
    ex, rec = _cached(job)
    try:
        ex.reset(overrides, stop_time=job.stop_time)
    except SlaveError:
        forget()                       # the instances refuse a reset: load them again
        ex, rec = _cached(job)
        ex.reset(overrides, stop_time=job.stop_time)
    return ex, rec


def _one(job: Job, run: int, values) -> dict:
    t0 = time.perf_counter()
    overrides = {n: float(v) for n, v in zip(job.names, values)}
    row: dict[str, Any] = {"run": int(run), "status": "ok", "message": ""}
    row.update(overrides)
    metrics = {m.name: math.nan for m in job.metrics}
    try:
        ex, rec = _reset(job, overrides)
        ex.run(job.stop_time)
        data = rec.as_dict()
        metrics = {m.name: m.value(data) for m in job.metrics}
    except InputError as exc:          # a value the system refuses (validation)
        row["status"], row["message"] = "invalid", str(exc)
    except SlaveError as exc:
        status = str(exc.status).lower()
        row["status"] = status if status in STATUSES else "error"
        row["message"] = str(exc)
    except Exception as exc:  # a bug or a bad metric: the row says so, the sweep goes on
        row["status"], row["message"] = "failed", f"{type(exc).__name__}: {exc}"
        forget()
    row.update(metrics)
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = worker_name()
    return row


def run_batch(job: Job, batch) -> list[dict]:
    """Run ``batch`` (``[(run, values), ...]``, values in ``job.names`` order); one row each.

    A row: ``run``, ``status``, ``message``, the parameters, the metrics, ``wall_s``
    (reset + run + metrics, s) and ``worker``.
    """
    return [_one(job, run, values) for run, values in batch]
