"""Scenarios: inputs over time, from a Python function or a CSV of measured signals.

A :class:`Scenario` drives inputs that no connection feeds (``component.variable``,
Float64). The execution sets them before each step of their component, sampled like a
connection from an ideal upstream source: at the end of the step for Gauss-Seidel (so an
algebraic model fed a recording reproduces it exactly, sample for sample) and at its
start for Jacobi; at the start time during initialisation.

Call order::

    sc = Scenario.from_csv("measured.csv", interpolation="linear")
    execution.set_scenario(sc)          # before setup: the targets are checked then
    execution.run(stop_time)            # sample(times) once for the run's time grid

Example
-------
>>> import numpy as np
>>> from stewartsim.master.scenario import Scenario
>>> sc = Scenario.from_function(lambda t: {"fk.actuator[1].position": 0.01 * t},
...                             ["fk.actuator[1].position"])
>>> sc.sample(np.array([0.0, 1.0]))[:, 0]
array([0.  , 0.01])
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["Scenario", "SwappedScenario", "check_interpolation"]


def check_interpolation(kind: str) -> str:
    """``"linear"`` or ``"hold"`` (zero-order hold); ValueError quoting anything else."""
    if kind not in ("linear", "hold"):
        raise ValueError(f"interpolation must be 'linear' or 'hold', got {kind!r}")
    return kind


class Scenario:
    """Values of ``variables`` as a function of time.

    Build with :meth:`from_function` or :meth:`from_csv` (or :meth:`from_arrays`).

    Attributes
    ----------
    variables : list of str
        Driven inputs, ``component.variable``.
    end_time : float or None
        Last time with data, s (None for a function: defined everywhere).
    """

    def __init__(self, variables: Sequence[str], sampler: Callable[[np.ndarray], np.ndarray],
                 start_time: float | None = None, end_time: float | None = None,
                 description: str = ""):
        self.variables = list(variables)
        self._sampler = sampler
        self.start_time, self.end_time = start_time, end_time
        self.description = description

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_function(cls, fn: Callable[[float], Mapping[str, float] | Sequence[float]],
                      variables: Sequence[str]) -> "Scenario":
        """``fn(t)`` (t in s) returns ``{variable: value}`` or values in ``variables`` order."""
        variables = list(variables)

        def sample(times: np.ndarray) -> np.ndarray:
            out = np.empty((len(times), len(variables)))
            for k, t in enumerate(times):
                v = fn(float(t))
                if isinstance(v, Mapping):
                    missing = [n for n in variables if n not in v]
                    if missing:
                        raise KeyError(f"scenario function returned no value for {missing} at "
                                       f"t = {t:g} s")
                    out[k] = [v[n] for n in variables]
                else:
                    out[k] = v
            return out

        name = getattr(fn, "__qualname__", repr(fn))
        return cls(variables, sample, description=f"function {name}")

    @classmethod
    def from_arrays(cls, time: np.ndarray, values: np.ndarray, variables: Sequence[str],
                    interpolation: str = "linear", description: str = "arrays") -> "Scenario":
        """Samples ``values`` (shape (n, len(variables))) at increasing ``time`` (s)."""
        check_interpolation(interpolation)
        time = np.asarray(time, dtype=float)
        if len(time) == 0:
            raise ValueError("a scenario needs at least one sample")
        values = np.asarray(values, dtype=float).reshape(len(time), -1)
        if values.shape[1] != len(variables):
            raise ValueError(f"values have {values.shape[1]} columns for {len(variables)} "
                             "variables")
        if np.any(np.diff(time) <= 0):
            k = int(np.argmax(np.diff(time) <= 0))
            raise ValueError(f"scenario time must increase: t[{k + 1}] = {time[k + 1]} after "
                             f"t[{k}] = {time[k]}")
        if not np.all(np.isfinite(values)):
            r, c = np.argwhere(~np.isfinite(values))[0]
            raise ValueError(f"scenario value of {variables[c]} at t = {time[r]} is "
                             f"{values[r, c]}")

        def sample(times: np.ndarray) -> np.ndarray:
            times = np.asarray(times, dtype=float)
            if interpolation == "linear":
                return np.column_stack([np.interp(times, time, values[:, k])
                                        for k in range(values.shape[1])])
            idx = np.searchsorted(time, times + 1e-12 * np.maximum(1, np.abs(times)),
                                  side="right") - 1
            return values[np.clip(idx, 0, len(time) - 1)]

        return cls(variables, sample, float(time[0]), float(time[-1]),
                   f"{description} ({interpolation})")

    @classmethod
    def from_csv(cls, path: str | Path, interpolation: str = "linear",
                 columns: Mapping[str, str] | None = None,
                 time_column: str = "time") -> "Scenario":
        """Read measured signals from a CSV with a header.

        Parameters
        ----------
        path : str or Path
            Comma-separated, first row the header; ``time_column`` in s, the other
            columns SI values named ``component.variable`` (or renamed by ``columns``).
        interpolation : {"linear", "hold"}
        columns : mapping, optional
            ``{csv column: component.variable}``; when given only these columns are used.
        """
        path = Path(path)
        with open(path) as f:
            header = [h.strip() for h in f.readline().strip().split(",")]
        if time_column not in header:
            raise ValueError(f"{path}: no {time_column!r} column in the header {header}")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if data.shape[1] != len(header):
            raise ValueError(f"{path}: {data.shape[1]} columns of data for {len(header)} names")
        use = [h for h in header if h != time_column] if columns is None else list(columns)
        missing = [c for c in use if c not in header]
        if missing:
            raise ValueError(f"{path}: no column {missing}; the header has {header}")
        names = use if columns is None else [columns[c] for c in use]
        values = data[:, [header.index(c) for c in use]]
        return cls.from_arrays(data[:, header.index(time_column)], values, names,
                               interpolation, description=f"CSV {path}")

    # -- use -----------------------------------------------------------------------------
    def sample(self, times: np.ndarray) -> np.ndarray:
        """Values at ``times`` (s): ndarray, shape (len(times), len(variables))."""
        return self._sampler(np.asarray(times, dtype=float))

    def check_time_range(self, start: float, stop: float) -> None:
        """ValueError when [start, stop] runs outside the data (beyond half a microsecond)."""
        tol = 5e-7
        if self.start_time is not None and start < self.start_time - tol:
            raise ValueError(f"the scenario ({self.description}) starts at {self.start_time:g} s, "
                             f"after the run's start {start:g} s")
        if self.end_time is not None and stop > self.end_time + tol:
            raise ValueError(f"the scenario ({self.description}) ends at {self.end_time:g} s, "
                             f"before the run's stop {stop:g} s")


class SwappedScenario:
    """A scenario whose samples come from another one, swapped between runs.

    An execution takes its scenario before setup; an execution kept between runs
    (:meth:`~stewartsim.master.execution.Execution.reset`) needs each run's own inputs.
    Give it :attr:`scenario` once, then :meth:`use` the run's scenario before each reset:
    the samples are the bits that run's scenario gives a fresh execution.
    """

    def __init__(self, first: Scenario):
        self.current = first
        self.scenario = Scenario(first.variables, lambda times: self.current.sample(times),
                                 first.start_time, first.end_time, first.description)

    def use(self, scenario: Scenario) -> None:
        """Sample `scenario` from now on (its time range and description too)."""
        self.current = scenario
        sc = self.scenario
        sc.start_time, sc.end_time, sc.description = scenario.start_time, scenario.end_time, scenario.description
