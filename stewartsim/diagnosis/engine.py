"""The diagnosis engine's core: the model being fitted, the runs (cache and worker pool), the weighted residuals.

An :class:`Engine` holds the state of one diagnosis: the simulator, the measured signals and
their weights, the library, the split into a train and a held-out part, and a cache of the
last runs (a fit asks for the same model more than once). A :class:`Model` is what is
being fitted: a calibration vector (relative changes of the library's calibrated
parameters) and the magnitudes of the effects in the model; a :class:`Slot` is one fitted
number of it. :meth:`Engine.run_many` runs the models not in the cache, side by side on a
process pool when there is one (sensitivity columns, screening runs); a run that fails is
scored as failed (None), never raised. A single run can take models a later call will
probably ask for along (``ahead``: a fit's Jacobian columns beside its trial point), kept aside
and counted only when asked for, so that results, counts and cache are those of one run at a time. The steps of the method live beside it:
:mod:`~stewartsim.diagnosis.screening`, :mod:`~stewartsim.diagnosis.fitting`,
:mod:`~stewartsim.diagnosis.acceptance`, tied together by
:func:`stewartsim.diagnosis.diagnose.diagnose`.

SI inside; residuals are weighted (divided by each signal's noise floor).
"""

from __future__ import annotations

import os
import pickle
import sys
import tempfile
import weakref
from collections import OrderedDict
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from stewartsim.diagnosis.config import DiagnosisConfig, check_config
from stewartsim.diagnosis.effects import EffectLibrary
from stewartsim.diagnosis.simulator import SimulationFailed, Simulator
from stewartsim.errors import InputError, RunFailed

if TYPE_CHECKING:
    from stewartsim.data.residuals import ResidualReport
    from stewartsim.diagnosis.staircase import Staircase

__all__ = ["Slot", "Model", "Evaluation", "Engine"]

#: cached runs kept (a fit revisits its last few models)
CACHE_SIZE = 64

_NO_MAIN_GUARD = ("diagnose(workers > 1) starts its worker processes with spawn, which re-imports the calling "
                  "script in each worker: a script that calls it at top level must do so under "
                  "`if __name__ == \"__main__\":` (or pass workers=1)")


class Slot:
    """One fitted number: a calibration (relative) or one component of an effect (SI).

    Attributes
    ----------
    kind : {"cal", "eff"}
    name : str
        The calibrated parameter or the effect.
    j : int
        Index in the calibration vector or the effect's components.
    scale : float
        Typical move (the perturbation step); the fit works on value / scale.
    lo, hi : float
        Bounds.
    resolution : float
        0 for a continuous number; else the fit searches whole multiples of it.
    """

    __slots__ = ("kind", "name", "j", "scale", "lo", "hi", "resolution")

    def __init__(self, kind, name, j, scale, lo, hi, resolution=0.0):
        self.kind, self.name, self.j = kind, name, j
        self.scale, self.lo, self.hi, self.resolution = float(scale), float(lo), float(hi), float(resolution)

    @property
    def key(self):
        """``(kind, name, j)``: the slot's identity across models."""
        return (self.kind, self.name, self.j)


class Model:
    """Calibration vector and accepted effects' magnitudes."""

    def __init__(self, calib: np.ndarray, effects: "OrderedDict[str, np.ndarray]"):
        self.calib = np.array(calib, dtype=float)
        self.effects = OrderedDict((k, np.array(v, dtype=float)) for k, v in effects.items())

    def copy(self) -> "Model":
        """An independent copy."""
        return Model(self.calib, self.effects)

    def with_effect(self, name: str, magnitudes) -> "Model":
        """A copy with effect `name` at `magnitudes` (SI)."""
        m = self.copy()
        m.effects[name] = np.array(magnitudes, dtype=float)
        return m

    def get(self, slot: Slot) -> float:
        """The value of `slot` in this model."""
        return float(self.calib[slot.j]) if slot.kind == "cal" else float(self.effects[slot.name][slot.j])

    def set(self, slot: Slot, value: float) -> None:
        """Set `slot` to `value` in place."""
        if slot.kind == "cal":
            self.calib[slot.j] = value
        else:
            self.effects[slot.name][slot.j] = value


@dataclass
class Evaluation:
    """A model run on the full record and its residuals.

    Attributes
    ----------
    model : Model
    outputs : dict of str -> ndarray
        Simulated outputs, full length, SI.
    r : dict of str -> ndarray
        Weighted residual per compared signal, full length.
    train_cost : float
        Weighted mean squared error on the train part.
    fit_info : dict
        What the fit that made it knew (Jacobian, slots, grid profiles).
    """

    model: Model
    outputs: dict
    r: dict
    train_cost: float
    fit_info: dict = field(default_factory=dict)


def _simulate_checked(sim: Simulator, overrides: dict, stop: int | None, signals) -> tuple[dict | None, str | None]:
    try:
        out = sim.simulate(overrides, stop)
        for s in signals:
            if not np.all(np.isfinite(out[s])):
                k = int(np.argmax(~np.isfinite(out[s])))
                raise SimulationFailed(f"{s} is {out[s][k]} at sample {k}")
        return out, None
    except SimulationFailed as exc:
        return None, str(exc)


_WORKER_SIMULATOR = None


def _pool_init(simulator) -> None:
    global _WORKER_SIMULATOR
    _WORKER_SIMULATOR = simulator


def _pool_init_file(path: str) -> None:
    with open(path, "rb") as f:
        _pool_init(pickle.load(f))


def _remove(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _pool_run(args) -> tuple[dict | None, str | None]:
    overrides, stop, signals = args
    return _simulate_checked(_WORKER_SIMULATOR, overrides, stop, signals)


def _pool_ready() -> bool:
    return _WORKER_SIMULATOR is not None


#: engines with a worker pool alive, and the limiter of this process's BLAS threads while there are any
_BLAS_LIMIT = {"engines": 0, "limiter": None}


def _one_blas_thread(on: bool) -> None:
    """One BLAS (OpenBLAS) thread in this process while an engine has a worker pool (`on`: one more engine, else one less).

    With a worker pool on every core, a second BLAS thread gains little on the diagnosis's
    tall, narrow matrices (a record's samples by tens of columns) and, after each call,
    spins on a core a simulation worker needs: seconds of CPU over a diagnosis on two
    cores. The numbers agree with a threaded BLAS to rounding (a threaded dot product sums
    in another order). The limit is set by the first such engine and lifted by the last
    one's :meth:`Engine.close`; nothing is done without threadpoolctl (a dependency of
    scikit-learn).
    """
    state = _BLAS_LIMIT
    state["engines"] += 1 if on else -1
    if on and state["limiter"] is None:
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:
            return
        state["limiter"] = threadpool_limits(limits=1, user_api="blas")
    elif not on and state["engines"] == 0 and state["limiter"] is not None:
        state["limiter"].restore_original_limits()
        state["limiter"] = None


def _warm_pool(pool, workers: int) -> None:
    """Start the `workers` processes of `pool` (one task each; their failures are the real runs' to report)."""
    try:
        for f in [pool.submit(_pool_ready) for _ in range(workers)]:
            f.result()
    except Exception:       # a broken or shut-down pool: the runs that use it raise
        pass


class Engine:
    """State of one diagnosis (see :func:`stewartsim.diagnosis.diagnose.diagnose`).

    Call order: construct (checks the signals against the simulator, splits the record,
    computes the noise floors, starts the worker pool), then any number of
    :meth:`run_many` / :meth:`evaluate` through the diagnosis steps, then :meth:`close`.

    Parameters
    ----------
    simulator : Simulator
    measured : mapping of str -> ndarray, shape (n,)
        Compared output -> measured values, SI.
    library : EffectLibrary
    config : DiagnosisConfig
    time : ndarray, shape (n,), s
    inputs : mapping of str -> ndarray
        Measured inputs for the cross-correlation (their rates are added).
    progress : bool
        A tqdm counter of the runs on stderr.
    workers : int
        Processes for side-by-side runs; 1 runs everything in this process. With more,
        this process's BLAS runs on one thread until :meth:`close` (:func:`_one_blas_thread`).
    """

    def __init__(self, simulator: Simulator, measured: Mapping[str, np.ndarray], library: EffectLibrary,
                 config: DiagnosisConfig, time: np.ndarray, inputs: Mapping[str, np.ndarray], progress: bool,
                 workers: int = 1):
        from tqdm import tqdm

        self.sim, self.lib, self.cfg = simulator, library, check_config(config)
        self.signals = tuple(measured)
        if not self.signals:
            raise InputError("no compared signal: the MAP's [outputs] bind none")
        missing = [s for s in self.signals if s not in simulator.outputs]
        if missing:
            raise InputError(f"the simulator does not return {missing}; it returns {list(simulator.outputs)}")
        self.n = int(simulator.n)
        self.time = np.asarray(time, dtype=float)
        if self.time.size != self.n:
            raise InputError(f"time has {self.time.size} samples, the simulator's grid {self.n}")
        self.y = {}
        for s in self.signals:
            y = np.asarray(measured[s], dtype=float).ravel()
            if y.size != self.n:
                raise InputError(f"measured {s!r} has {y.size} samples, the record {self.n}")
            self.y[s] = y
        self.dt = float((self.time[-1] - self.time[0]) / (self.n - 1))
        self.ntr = int(round(self.cfg.train_fraction * self.n))
        self.nsel = int(round((1.0 - self.cfg.test_fraction) * self.n))
        self.skip = int(self.cfg.skip)
        if self.ntr - self.skip < 50 or self.nsel - self.ntr < 50 or (self.cfg.test_fraction > 0 and self.n - self.nsel < 50):
            raise InputError(f"record too short to split: {self.n} samples give {self.ntr - self.skip} to fit, "
                             f"{self.nsel - self.ntr} to select and {self.n - self.nsel} to test (at least 50 each); "
                             f"train_fraction = {self.cfg.train_fraction!r}, test_fraction = "
                             f"{self.cfg.test_fraction!r}, skip = {self.skip} samples")
        self.inputs = {}
        for k, v in (inputs or {}).items():
            v = np.asarray(v, dtype=float).ravel()
            if v.size == self.n:
                self.inputs[k] = v
                self.inputs[f"d({k})/dt"] = np.gradient(v, self.dt)
        self.notes: list[str] = []
        self.units: dict[str, str] = {}
        self.cals = []
        for c in library.calibrations:
            if simulator.supports(c.parameter):
                self.cals.append(c)
            else:
                self.notes.append(f"calibration parameter {c.parameter} is not in the model; not calibrated")
        self.nom: dict[str, float] = {}
        for p in library.parameters:
            if simulator.supports(p):
                self.nom[p] = simulator.nominal(p)
        self.available = {e.name: [p for p in e.parameters if not simulator.supports(p)] for e in library}
        settings = library.settings
        self.position_var = settings.get("position") if settings.get("position") in simulator.outputs else None
        self.velocity_var = settings.get("velocity") if settings.get("velocity") in simulator.outputs else None
        from stewartsim.diagnosis.acceptance import noise_floor

        self.noise = {s: noise_floor(self.y[s]) for s in self.signals}
        self.current_model: Model | None = None
        self.start_moves: dict[str, dict] = {}
        self.sparse_support: list[tuple[str, float]] = []   # the last sparse screening's picks (selection.select)
        self.searched: dict[str, Staircase] = {}   # staircase effect -> what its search found (staircase.search)
        self.cache: OrderedDict = OrderedDict()
        self.ahead: OrderedDict = OrderedDict()   # runs made ahead of being asked for, not counted yet (run_many)
        self.n_sims = 0
        self.n_failed = 0
        self.n_ahead = self.n_ahead_used = 0   # runs made ahead, and those a later call took (the rest is spent)
        self.fail_level = 10.0
        self.w = {s: 1.0 for s in self.signals}
        self.bar = tqdm(total=None, desc="diagnose", unit="run", file=sys.stderr, disable=not progress,
                        dynamic_ncols=True, leave=False)
        self.phase, self.phase_runs = "nominal", {}
        self.pool = None
        self._warm = None
        self._remove_init = None
        self._blas = False
        self.workers = max(int(workers), 1)
        if workers > 1:
            import multiprocessing

            if getattr(multiprocessing.current_process(), "_inheriting", False):
                raise RunFailed(_NO_MAIN_GUARD)
            from concurrent.futures import ProcessPoolExecutor

            # the simulator goes to the workers through a file: a spawn blocks its caller until the
            # child has read its arguments, and a child reads them only after its imports (seconds)
            fd, path = tempfile.mkstemp(prefix="stewartsim-diagnose-", suffix=".pickle")
            with os.fdopen(fd, "wb") as f:
                pickle.dump(simulator, f, protocol=pickle.HIGHEST_PROTOCOL)
            self._remove_init = weakref.finalize(self, _remove, path)
            self.pool = ProcessPoolExecutor(max_workers=int(workers), mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_pool_init_file, initargs=(path,))
            # start the workers now, beside the first runs
            import threading

            self._warm = threading.Thread(target=_warm_pool, args=(self.pool, int(workers)), daemon=True,
                                          name="diagnose-pool-start")
            self._warm.start()
            self._blas = True
            _one_blas_thread(True)   # until close: the workers have the cores

    def set_phase(self, phase: str) -> None:
        """Name what the following runs are for (counted per phase, shown on the progress bar)."""
        self.phase = phase
        self.bar.set_description(f"diagnose: {phase}")

    def close(self) -> None:
        """Stop the progress bar and the worker pool (and give this process's BLAS its threads back)."""
        self.bar.close()
        if self._warm is not None:
            self._warm.join()
            self._warm = None
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
            self.pool = None
        if self._remove_init is not None:
            self._remove_init()
        if self._blas:
            self._blas = False
            _one_blas_thread(False)

    # -- runs ------------------------------------------------------------------
    def overrides(self, model: Model) -> dict[str, float]:
        """The parameter values `model` sets differently from the system (SI)."""
        vals: dict[str, float] = {}
        for c, m in zip(self.cals, model.calib):
            vals[c.parameter] = self.nom[c.parameter] * (1.0 + float(m))
        for name, mags in model.effects.items():
            self.lib[name].apply(mags, vals, self.nom)
        return vals

    def _key(self, model: Model, stop: int | None):
        if stop is not None and stop >= self.n:
            stop = None
        ov = self.overrides(model)
        return (stop, tuple(sorted(ov.items()))), ov, stop

    def _store(self, key, out, error: str | None) -> None:
        if error is not None:
            self.n_failed += 1
            if self.n_failed <= 3:
                self.notes.append(f"a run failed and was scored as failed: {error}")
        self.n_sims += 1
        self.phase_runs[self.phase] = self.phase_runs.get(self.phase, 0) + 1
        self.bar.update(1)
        self.cache[key] = out
        while len(self.cache) > CACHE_SIZE:
            self.cache.popitem(last=False)

    def run(self, model: Model, stop: int | None = None) -> dict | None:
        """Outputs of `model` (train part only with ``stop``), None when the run failed; cached."""
        return self.run_many([model], stop)[0]

    def run_many(self, models: Sequence[Model], stop: int | None = None, *,
                 ahead: Sequence = ()) -> list[dict | None]:
        """Outputs of several models; the ones not in the cache run on the worker pool if there is one.

        `ahead`: models (with the same `stop`, or ``(model, stop)``) a later call will probably ask for, run in
        the same batch when there is a pool (so a single run does not leave a worker idle).
        Their outputs are kept aside and not counted: a later call that asks for one takes
        it as if it ran then (counted, cached, a failure noted, in the same order), so the
        counts, the cache and every result are the same as without `ahead`.
        """
        keys = [self._key(m, stop) for m in models]
        todo: dict = {}
        got: dict = {}  # this call's outputs (a batch larger than the cache must not lose its own)
        for key, ov, st in keys:
            if key in self.cache:
                self.cache.move_to_end(key)
                got[key] = self.cache[key]
            elif key not in todo:
                todo[key] = (ov, st)
        need = {k: v for k, v in todo.items() if k not in self.ahead}
        extra: dict = {}
        if self.pool is not None and need and ahead:
            for key, ov, st in (self._key(*(a if isinstance(a, tuple) else (a, stop))) for a in ahead):
                if key not in self.cache and key not in todo and key not in self.ahead:
                    extra[key] = (ov, st)
        results = dict(zip(list(need) + list(extra), self._simulate_all(list(need.values()) + list(extra.values()))))
        self.n_ahead += len(extra)
        for key in extra:
            self.ahead[key] = results[key]
        while len(self.ahead) > CACHE_SIZE:
            self.ahead.popitem(last=False)
        self.n_ahead_used += len(todo) - len(need)
        for key in todo:
            out, err = results[key] if key in need else self.ahead.pop(key)
            self._store(key, out, err)
            got[key] = out
        return [got[key] for key, _, _ in keys]

    def _simulate_all(self, jobs: list) -> list[tuple[dict | None, str | None]]:
        """``(outputs or None, error or None)`` of each ``(overrides, stop)``; on the pool for more than one."""
        if self.pool is not None and len(jobs) > 1:
            try:
                return list(self.pool.map(_pool_run, [(ov, st, self.signals) for ov, st in jobs]))
            except BrokenProcessPool as exc:
                self.close()
                raise RunFailed(f"the worker pool broke ({exc}). {_NO_MAIN_GUARD}") from None
        return [_simulate_checked(self.sim, ov, st, self.signals) for ov, st in jobs]

    def residuals(self, out: dict) -> dict[str, np.ndarray]:
        """Weighted residual ``(y - yhat) / w`` per signal over the length of `out`."""
        return {s: (self.y[s][:len(out[s])] - out[s]) / self.w[s] for s in self.signals}

    def train_vec(self, out: dict) -> np.ndarray:
        """The weighted train residuals of every signal, end to end."""
        return np.concatenate([(self.y[s][self.skip:self.ntr] - out[s][self.skip:self.ntr]) / self.w[s]
                               for s in self.signals])

    def evaluate(self, model: Model) -> Evaluation | None:
        """`model` run on the full record, or None when the run failed."""
        out = self.run(model)
        if out is None:
            return None
        r = self.residuals(out)
        cost = float(np.mean(np.concatenate([r[s][self.skip:self.ntr] for s in self.signals]) ** 2))
        return Evaluation(model=model, outputs=out, r=r, train_cost=cost)

    # -- slots ------------------------------------------------------------------
    def cal_slots(self) -> list[Slot]:
        """One slot per calibrated parameter."""
        return [Slot("cal", c.parameter, j, c.step, c.relative_bounds[0], c.relative_bounds[1])
                for j, c in enumerate(self.cals)]

    def effect_slots(self, name: str, fixed_discrete: bool) -> list[Slot]:
        """The slots of effect `name`; none for an effect with a resolution when `fixed_discrete`, nor for a
        staircase (its quantum is searched, :mod:`~stewartsim.diagnosis.staircase`, and held)."""
        e = self.lib[name]
        if (fixed_discrete and e.resolution > 0) or e.evidence == "staircase":
            return []
        return [Slot("eff", name, j, e.step, e.bounds[0], e.bounds[1], e.resolution) for j in range(e.size)]

    def slots_of(self, model: Model, free: str | None = None) -> list[Slot]:
        """Calibrations and the effects of `model`; discrete ones only for the effect `free`, or for
        every effect when `free` is discrete itself (a second delay beside one fitted: the two
        whole-period lags are searched together, not the first held where the second cannot
        correct it)."""
        slots = self.cal_slots()
        every = free is not None and free in self.lib and self.lib[free].resolution > 0
        for nm in model.effects:
            slots += self.effect_slots(nm, fixed_discrete=(nm != free and not every))
        return slots

    def present(self, name: str, model: Model) -> bool:
        """True when effect `name` is in `model` or on in the nominal system, or an effect of `model` moves its parameters.

        The last case: a shared candidate (``coulomb``, every leg) is in the model, and the
        one-leg refinement ``coulomb_asymmetry_3`` requires ``coulomb_3``.
        """
        if name in model.effects or any(self.nom.get(p, 0.0) != 0.0 for p in self.lib[name].parameters):
            return True
        own = set(self.lib[name].parameters)
        return any(own & set(self.lib[n].parameters) for n in model.effects if n in self.lib)

    # -- results ------------------------------------------------------------------------------
    def motion(self, out: dict) -> tuple[np.ndarray, np.ndarray]:
        """(velocity, position) to bin residuals by: the library's simulated ones, else the first signal."""
        q = out.get(self.position_var) if self.position_var else None
        v = out.get(self.velocity_var) if self.velocity_var else None
        if q is None:
            q = self.y[self.signals[0]]
        if v is None:
            v = np.gradient(q, self.dt)
        return v, q

    def report(self, ev: Evaluation) -> dict[str, ResidualReport]:
        """Full-record residual diagnostics of every compared signal."""
        from stewartsim.data.residuals import diagnose_residual

        v, q = self.motion(ev.outputs)
        return {s: diagnose_residual(self.y[s], ev.outputs[s], name=s, inputs=self.inputs, velocity=v, position=q,
                                     lags=self.cfg.lags, max_lag=self.cfg.max_lag, dt=self.dt)
                for s in self.signals}
