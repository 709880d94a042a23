"""Benchmark: the master's cost per communication step against libcosim's, for one system.

Prints numbers, never pass/fail: for each algorithm of the master and for libcosimpy on
the same .ssp and step, the wall time per communication step (stepping only; loading and
initialisation are reported apart), the real-time factor (simulated time / wall time)
and the ratio libcosim / master (> 1: the master is faster). Each figure is the best of
``--repeat`` runs, since other processes on the machine only ever make a run slower.

Run as ``python -m stewartsim.bench [SYSTEM] [--stop-time T] [--step H] [--repeat N]``;
the default system is systems/tank_simulator when all its FMUs are built, else
systems/kinematics_loop.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Measurement", "measure_master", "measure_libcosim", "default_system", "main"]


@dataclass
class Measurement:
    """Best-of-N timing of one runner."""

    runner: str
    steps: int
    step_size: float
    setup_s: float
    wall_s: float

    @property
    def per_step_us(self) -> float:
        return self.wall_s / self.steps * 1e6

    @property
    def real_time_factor(self) -> float:
        return self.steps * self.step_size / self.wall_s


def measure_master(system, algorithm: str, step: float, stop: float, repeat: int,
                   record: list[str] | None = None) -> Measurement:
    """Time :class:`~stewartsim.execution.Execution` stepping ``system`` to ``stop``."""
    from .execution import Execution
    from .observer import Recorder
    best_wall, best_setup = float("inf"), float("inf")
    steps = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        with Execution(system, step_size=step, algorithm=algorithm) as ex:
            if record:
                ex.add_observer(Recorder(record))
            ex.setup(stop_time=stop)
            ex.initialize()
            t1 = time.perf_counter()
            ex.run(stop)
            t2 = time.perf_counter()
            steps = ex.tick
        best_setup, best_wall = min(best_setup, t1 - t0), min(best_wall, t2 - t1)
    label = f"stewartsim {algorithm}" + (f" + recorder ({len(record)} variables)" if record else "")
    return Measurement(label, steps, step, best_setup, best_wall)


def measure_libcosim(system, step: float, stop: float, repeat: int,
                     record: list[str] | None = None) -> Measurement:
    """Time libcosimpy's ``simulate_until`` on the same system."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.FATAL)
    step_ns, stop_ns = round(step * 1e9), round(stop * 1e9)
    best_wall, best_setup = float("inf"), float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        ex = CosimExecution.from_ssp_file(str(system), step_size=step_ns)
        if record:
            obs = CosimObserver.create_time_series(buffer_size=stop_ns // step_ns + 16)
            ex.add_observer(obs)
            for full in record:
                comp, var = full.split(".", 1)
                index = ex.slave_index_from_instance_name(comp)
                refs = {v.name.decode(): v.reference for v in ex.slave_variables(index)}
                obs.start_time_series(index, refs[var], CosimVariableType.REAL)
        t1 = time.perf_counter()
        if not ex.simulate_until(stop_ns):
            raise RuntimeError("libcosim failed")
        t2 = time.perf_counter()
        best_setup, best_wall = min(best_setup, t1 - t0), min(best_wall, t2 - t1)
        del ex
    label = "libcosimpy" + (f" + time series ({len(record)} variables)" if record else "")
    return Measurement(label, stop_ns // step_ns, step, best_setup, best_wall)


def default_system() -> Path:
    """systems/tank_simulator if every FMU it names exists, else systems/kinematics_loop."""
    from .fmubuild import ROOT
    from .ssp import load_system
    tank = ROOT / "systems" / "tank_simulator"
    try:
        if all(c.fmu.exists() for c in load_system(tank).components.values()):
            return tank
    except Exception:
        pass
    return ROOT / "systems" / "kinematics_loop"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stewartsim.bench",
        description="Cost per communication step of the stewartsim master and of libcosimpy "
                    "on the same system (numbers only).")
    parser.add_argument("system", nargs="?", type=Path, help="system folder (default: the "
                        "tank simulator when built, else the kinematics loop)")
    parser.add_argument("--stop-time", type=float, default=10.0, help="simulated s (default 10)")
    parser.add_argument("--step", type=float, default=1e-3, help="base step, s (default 0.001)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure; best is kept")
    parser.add_argument("--no-libcosim", action="store_true", help="time the master only")
    args = parser.parse_args(argv)
    from .libcosim import unavailable_reason
    from .ssp import load_system

    system = args.system or default_system()
    sys_ = load_system(system)
    record = [f"fk.pose.{d}" for d in ("x", "y", "z", "roll", "pitch", "yaw")] \
        if "fk" in sys_.components else None
    print(f"system {sys_.name} ({system}): {len(sys_.components)} components, "
          f"{len(sys_.connections)} connections; step {args.step:g} s, {args.stop_time:g} s "
          f"simulated, best of {args.repeat}")
    print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    rows = [measure_master(system, alg, args.step, args.stop_time, args.repeat, rec)
            for alg in ("gauss-seidel", "jacobi") for rec in (None, record) if rec or rec is None]
    lc_rows = []
    reason = "skipped (--no-libcosim)" if args.no_libcosim else unavailable_reason()
    if reason is None:
        lc_rows = [measure_libcosim(system, args.step, args.stop_time, args.repeat, rec)
                   for rec in ((None, record) if record else (None,))]
    print(f"\n{'runner':52s} {'us/step':>9s} {'x real time':>12s} {'setup s':>8s}")
    for m in rows + lc_rows:
        print(f"{m.runner:52s} {m.per_step_us:9.1f} {m.real_time_factor:12.1f} {m.setup_s:8.3f}")
    if lc_rows:
        print("\nratio libcosim / master per step (> 1: the master is faster)")
        base = {("record" if "recorder" in m.runner else "plain", m.runner.split()[1]): m
                for m in rows}
        for lc in lc_rows:
            kind = "record" if "time series" in lc.runner else "plain"
            for alg in ("gauss-seidel", "jacobi"):
                m = base.get((kind, alg))
                if m:
                    print(f"  {alg:13s} {'with recording' if kind == 'record' else 'no recording':15s}"
                          f" {lc.per_step_us / m.per_step_us:6.2f}")
    else:
        print(f"\nlibcosimpy: {reason}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
