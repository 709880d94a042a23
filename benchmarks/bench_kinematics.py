"""Benchmark: native cost of one step of each FMU (set inputs + doStep), and from fmpy.

Measured natively (benchmarks/fmu_bench.c steps the FMU's own binary, unpacked from
fmus/fmi2/<name>.fmu, in a tight loop from C) and, for the kinematics, from fmpy (set
inputs + doStep through stewartsim.fmi.slave.Slave), so the per-call overhead of the Python
importer is the difference. A native step is one fmi2SetReal of the driven inputs and one
fmi2DoStep; ``--get`` adds one fmi2GetReal of every Real output (what a master reading all
outputs pays), ``--set NAME=VALUE`` sets a parameter of every FMU that has it (e.g.
``--set screw.lead=0.02``, the tank system's screw coupling, which makes
ForwardKinematics evaluate the leg twists at every Newton iterate). ``--peer DIR`` also measures the FMUs of another fmus/ folder
(e.g. a copy of the previous build) in the same run, interleaved, so a before/after ratio
is taken under the same load. Wall and process CPU time per step (the CPU figure is the
steadier one on a loaded machine). Prints numbers with the load average; never fails.
Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_kinematics.py [--peer DIR]``.
"""

import argparse
import json
import os
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description

from stewartsim.paths import ROOT
from stewartsim.fmi.slave import Slave

H = 1e-3
FREQ = 0.5
W = 2 * np.pi * FREQ
FMUS = ROOT / "fmus"
NATIVE = ("ForwardKinematics", "InverseKinematics", "CouplingCompensator",
          "RspsForwardKinematics", "RspsInverseKinematics", "ActuatorServo", "MotionController")
THROUGH_FMPY = ("ForwardKinematics", "InverseKinematics")


def _pose_inputs(vr, prefix_pose="pose", prefix_rate="pose_rate"):
    """A yaw + heave motion and its rates (IK, compensator)."""
    names = [f"{prefix_pose}.yaw", f"{prefix_pose}.z", f"{prefix_rate}.yaw", f"{prefix_rate}.z"]
    amp = [np.radians(30), 0.05, np.radians(30) * W, 0.05 * W]
    return [vr[n] for n in names], [0.0] * 4, amp, [0.0, 0.0, np.pi / 2, np.pi / 2]


def _rsps_inputs(vr):
    """The 6-RSPS legs and hinges at the neutral pose (from RspsInverseKinematics), the legs
    moving by 5 mm together (a heave), the hinges still."""
    ik = Slave.load("RspsInverseKinematics", 2)
    ik.initialize()
    lengths = ik.get([f"leg[{i}].length" for i in range(1, 7)])
    angles = ik.get([f"hinge[{i}].angle" for i in range(1, 7)])
    ik.close()
    refs = ([vr[f"leg[{i}].length"] for i in range(1, 7)] + [vr[f"leg[{i}].velocity"] for i in range(1, 7)]
            + [vr[f"hinge[{i}].angle"] for i in range(1, 7)])
    return (refs, list(lengths) + [0.0] * 6 + list(angles), [0.005] * 6 + [0.005 * W] * 6 + [0.0] * 6,
            [0.0] * 6 + [np.pi / 2] * 6 + [0.0] * 6)


def inputs(md):
    """(value references, offsets, amplitudes, phases) of a smooth motion of an FMU: FK gets
    actuator velocities that match its positions, as in a closed loop."""
    name = md.coSimulation.modelIdentifier
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if name in ("InverseKinematics", "CouplingCompensator", "RspsInverseKinematics"):
        return _pose_inputs(vr)
    if name == "ForwardKinematics":
        legs = [vr[f"actuator[{i}].position"] for i in range(1, 7)]
        rates = [vr[f"actuator[{i}].velocity"] for i in range(1, 7)]
        return legs + rates, [0.0] * 12, [0.05] * 6 + [0.05 * W] * 6, [0.0] * 6 + [np.pi / 2] * 6
    if name == "RspsForwardKinematics":
        return _rsps_inputs(vr)
    if name == "ActuatorServo":
        pos = [vr[f"command[{i}].position"] for i in range(1, 7)]
        vel = [vr[f"command[{i}].velocity"] for i in range(1, 7)]
        return pos + vel, [0.0] * 12, [0.05] * 6 + [0.05 * W] * 6, [0.0] * 6 + [np.pi / 2] * 6
    if name == "MotionController":
        sp = [vr[f"setpoint[{i}]"] for i in range(1, 7)]
        fb = [vr[f"feedback[{i}].position"] for i in range(1, 7)]
        return sp + fb, [0.0] * 12, [0.05] * 12, [0.0] * 6 + [-0.01] * 6
    raise KeyError(name)


def harness(workdir: Path) -> Path:
    """benchmarks/fmu_bench.c compiled into workdir (cc -O2)."""
    exe = workdir / "fmu_bench"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["cc", "-O2", "-std=gnu99", "-o", str(exe), str(ROOT / "benchmarks" / "fmu_bench.c"),
                    f"-I{headers}", "-ldl", "-lm"], check=True)
    return exe


def unpack(fmu: Path, workdir: Path, tag: str):
    """(binary path, model description) of an FMI 2 FMU, its binary unpacked into workdir."""
    md = read_model_description(str(fmu))
    name = md.coSimulation.modelIdentifier
    target = workdir / tag / f"{name}.so"
    target.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as z:
        target.write_bytes(z.read(f"binaries/linux64/{name}.so"))
    return target, md


def native(exe: Path, lib: Path, md, steps: int, parameters=(), get=False) -> float:
    vrs, off, amp, phase = inputs(md)
    spec = [f"{r}:{float(o)!r}:{float(a)!r}:{float(p)!r}" for r, o, a, p in zip(vrs, off, amp, phase)]
    by_name = {v.name: v for v in md.modelVariables}
    spec += [f"p:{by_name[n].valueReference}={float(x)!r}" for n, x in parameters if n in by_name]
    if get:
        spec += [f"g:{v.valueReference}" for v in md.modelVariables
                 if v.causality == "output" and v.type == "Real"]
    out = subprocess.run([str(exe), str(lib), md.guid, str(steps), repr(H), repr(FREQ), *spec],
                         capture_output=True, text=True, check=True)
    result = json.loads(out.stdout)
    if result["failures"]:
        raise RuntimeError(f"{lib.name}: {result['failures']} failed steps in the native loop")
    return result["us_per_step"], result["cpu_us_per_step"]


def through_fmpy(name: str, steps: int) -> float:
    s = Slave.load(name, 2)
    vrs, off, amp, phase = inputs(read_model_description(str(FMUS / "fmi2" / f"{name}.fmu")))
    s.initialize()
    off, amp, phase = np.array(off), np.array(amp), np.array(phase)
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * H
        s.set_float64(vrs, off + amp * np.sin(2 * np.pi * FREQ * t + phase))
        s.step(t, H)
    elapsed = time.perf_counter() - t0
    s.close()
    return 1e6 * elapsed / steps


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000, help="native loop length")
    parser.add_argument("--fmpy-steps", type=int, default=20_000, help="fmpy loop length")
    parser.add_argument("--repeat", type=int, default=3, help="native repetitions (the minimum is shown)")
    parser.add_argument("--peer", type=Path, help="another fmus/ folder measured in the same run")
    parser.add_argument("--only", nargs="*", default=NATIVE, help="FMUs to measure")
    parser.add_argument("--get", action="store_true",
                        help="read every Real output after each native step")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="a Real parameter for every FMU that has it (repeatable)")
    args = parser.parse_args(argv)
    parameters = [(a.split("=", 1)[0], float(a.split("=", 1)[1])) for a in args.set]
    options = {"parameters": parameters, "get": args.get}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        exe = harness(work)
        head = f"{'FMU':<20} {'native us/step':>15} {'CPU us/step':>12}"
        if args.peer:
            head += f" {'peer us/step':>13} {'peer CPU':>9} {'peer/this (CPU)':>16}"
        what = "set + doStep" + (" + get all outputs" if args.get else "")
        what += "".join(f", {n} = {x:g}" for n, x in parameters)
        print(f"native step: {what}")
        print(head + f"   ({load()})")
        for name in args.only:
            lib, md = unpack(FMUS / "fmi2" / f"{name}.fmu", work, "this")
            peer = unpack(args.peer / "fmi2" / f"{name}.fmu", work, "peer") if args.peer else None
            this_t, peer_t = [], []
            for _ in range(args.repeat):  # interleaved: both see the same load
                this_t.append(native(exe, lib, md, args.steps, **options))
                if peer:
                    peer_t.append(native(exe, *peer, args.steps, **options))
            wall, cpu = min(t[0] for t in this_t), min(t[1] for t in this_t)
            line = f"{name:<20} {wall:15.3f} {cpu:12.3f}"
            if peer:
                pwall, pcpu = min(t[0] for t in peer_t), min(t[1] for t in peer_t)
                line += f" {pwall:13.3f} {pcpu:9.3f} {pcpu / cpu:16.1f}"
            print(line + f"   ({load()})")
        print(f"\n{'FMU':<20} {'native us/step':>15} {'fmpy us/step':>13} {'fmpy overhead us':>17}")
        for name in THROUGH_FMPY:
            if name not in args.only:
                continue
            lib, md = unpack(FMUS / "fmi2" / f"{name}.fmu", work, "this")
            c = min(native(exe, lib, md, args.steps)[0] for _ in range(args.repeat))
            p = min(through_fmpy(name, args.fmpy_steps) for _ in range(2))
            print(f"{name:<20} {c:15.3f} {p:13.3f} {p - c:17.3f}   ({load()})")


if __name__ == "__main__":
    main()
