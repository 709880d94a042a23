"""Every built FMU: fmpy validate, exported functions, variables.toml in step with the C code,
FMI 2.0 and 3.0 giving the same numbers, sources/ holding what the component declares and
rebuilding, and the shared layer's call-sequence checks."""

import re
import shutil
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from stewartsim.build import codegen
from stewartsim.build.fmubuild import (ROOT, component_files, component_names, component_source,
                                       fmi_headers, fmu_path)
from stewartsim.fmi.slave import Slave, SlaveError

COMPONENTS = [n for n in component_names() if fmu_path(n, 2).exists()]


def exported_functions(header: str, version: int) -> set[str]:
    text = (fmi_headers() / header).read_text()
    return set(re.findall(rf"FMI{version}_Export\s+(fmi{version}\w+)TYPE", text))


def test_every_component_is_built():
    missing = [n for n in component_names() if not fmu_path(n, 2).exists()
               or not fmu_path(n, 3).exists()]
    assert not missing, f"run `stewartsim build`: no FMU for {missing}"


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", COMPONENTS)
def test_fmpy_validate_finds_no_problem(name, version):
    assert validate_fmu(str(fmu_path(name, version))) == []


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", COMPONENTS)
def test_exports_every_function_of_its_version_and_nothing_else(name, version, tmp_path):
    import subprocess
    want = exported_functions(f"fmi{version}Functions.h", version)
    assert len(want) > 40
    unzip = extract(str(fmu_path(name, version)), unzipdir=tmp_path)
    binary = next((tmp_path / "binaries").glob(f"*/{name}.so"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True,
                         text=True, check=True).stdout
    have = {line.split()[-1] for line in out.splitlines() if " T " in line}
    assert want <= have, f"missing {sorted(want - have)}"
    assert have <= want, f"exported beyond the standard: {sorted(have - want)}"
    del unzip


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", COMPONENTS)
def test_variables_toml_is_in_step_with_the_c_code(name, version):
    """Start values read back through the value-reference table equal variables.toml, and
    every parameter written is read back from the same variable (no VR mapped twice)."""
    comp = codegen.load_component(*component_source(name))
    s = Slave.load(name, version)
    s.enter_initialization()
    for v in comp.variables:
        if v.causality in ("parameter", "input"):
            assert float(s.get([v.name])[0]) == float(v.start), v.name
    floats = [v for v in comp.variables
              if v.type == "Float64" and v.causality in ("parameter", "input")]
    marks = {v.name: 1000.0 + k for k, v in enumerate(floats)}
    s.set(marks)
    assert s.get(list(marks)) == list(marks.values())
    s.close()


@pytest.mark.parametrize("name", COMPONENTS)
def test_packed_header_is_the_one_variables_toml_generates(name):
    with zipfile.ZipFile(fmu_path(name, 2)) as z:
        packed = z.read("sources/model_variables.h").decode()
        md = z.read("modelDescription.xml").decode()
    comp = codegen.load_component(*component_source(name))
    token = re.search(r'guid="([^"]+)"', md).group(1)
    assert packed == codegen.generate_header(comp, token)


def _excite(slave, rng):
    names = [n for n, v in slave.variables.items()
             if v.causality == "input" and v.type in ("Real", "Float64")]
    values = {n: float(slave.variables[n].start or 0) + 1e-3 * rng.uniform(-1, 1) for n in names}
    slave.set(values)


@pytest.mark.parametrize("name", COMPONENTS)
def test_fmi2_and_fmi3_give_the_same_numbers(name):
    outputs = {}
    for version in (2, 3):
        rng = np.random.default_rng(11)
        s = Slave.load(name, version)
        s.initialize()
        names = [n for n, v in s.variables.items() if v.causality == "output"]
        rows = []
        for k in range(20):
            _excite(s, rng)
            s.step(k * 1e-3, 1e-3)
            rows.append([float(x) for x in s.get(names)])
        outputs[version] = np.array(rows)
        s.close()
    assert outputs[2].shape == outputs[3].shape
    assert np.array_equal(outputs[2], outputs[3])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", COMPONENTS)
def test_sources_hold_what_the_component_declares_and_nothing_else(name, version):
    """model.c, the FMI layer of its version, its [model] sources and the headers they include."""
    comp = codegen.load_component(*component_source(name))
    want = {n for n in component_files(comp) if n != f"fmi{5 - version}_api.c"}
    with zipfile.ZipFile(fmu_path(name, version)) as z:
        packed = {n.removeprefix("sources/") for n in z.namelist() if n.startswith("sources/")}
        build_description = z.read("sources/buildDescription.xml").decode()
    assert packed == want | {"model_variables.h", "buildDescription.xml"}
    listed = set(re.findall(r'<SourceFile name="([^"]+)"/>', build_description))
    assert listed == {n for n in want if n.endswith(".c")}
    kinematics = {"platform.c", "platform.h", "rsps.c", "rsps.h", "geometry.h"}
    if name in ("Trajectory", "ActuatorServo", "MotionController"):
        assert not packed & kinematics
    if name in ("InverseKinematics", "ForwardKinematics", "CouplingCompensator"):
        assert packed & kinematics == {"platform.c", "platform.h", "geometry.h"}


@pytest.mark.parametrize("name", ["InverseKinematics", "Trajectory", "RspsForwardKinematics"])
def test_sources_rebuild_with_fmpy_compile(name, tmp_path):
    """The FMU's sources/ and buildDescription.xml are all `fmpy compile` needs: the rebuilt
    binary gives the outputs of the built one."""
    from fmpy.build import build_platform_binary
    unzip = tmp_path / "fmu"
    extract(str(fmu_path(name, 2)), unzipdir=unzip)
    shutil.rmtree(unzip / "binaries")
    build_dir = tmp_path / "build"
    build_dir.mkdir()
    build_platform_binary(unzip, build_dir)
    assert next((unzip / "binaries").glob(f"*/{name}.so")).exists()
    out = tmp_path / f"{name}.fmu"
    shutil.make_archive(str(out.with_suffix("")), "zip", unzip)
    shutil.move(str(out.with_suffix(".zip")), out)
    values = []
    for path in (fmu_path(name, 2), out):
        s = Slave(path)
        s.initialize()
        outputs = [n for n, v in s.variables.items() if v.causality == "output"]
        values.append([float(x) for x in s.get(outputs)])
        s.close()
    assert values[1] == pytest.approx(values[0], rel=1e-12, abs=1e-15)
    if name == "InverseKinematics":
        assert values[1][0] == pytest.approx(1.4692163634730653, abs=1e-15)  # leg[1].length


# ---- the shared layer's call-sequence and dispatch checks (one component suffices) -------

@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("action, message", [
    (lambda s: s.step(0.0, 1e-3), "DoStep is not allowed in state Instantiated"),
    (lambda s: (s.initialize(), s.initialize()), "is not allowed in state StepMode"),
    (lambda s: (s.initialize(), s.set({"geometry.base_radius": 1.0})),
     "geometry.base_radius is a parameter that is not tunable) in state StepMode"),
    (lambda s: (s.initialize(), s.step(0.5, 1e-3)),
     "Expected currentCommunicationPoint = 0 but was 0.5"),
    (lambda s: (s.initialize(), s.step(0.0, -1e-3)), "Expected communicationStepSize > 0"),
    (lambda s: (s.initialize(), s.set_float64([100], [1.0])),
     "value reference 100 (leg[1].length is an output)"),
    (lambda s: (s.initialize(), s.get_float64([99999])), "unknown value reference 99999"),
    (lambda s: (s.initialize(), s._call("get", s._geti, [1])),
     "value reference 1 (pose.x is of type Float64)"),
])
def test_illegal_calls_give_an_error_with_a_clear_message(version, action, message):
    s = Slave.load("InverseKinematics", version)
    with pytest.raises(SlaveError) as err:
        action(s)
    assert message in str(err.value)
    s.close()


def test_wrong_guid_is_refused_with_both_tokens_in_the_message():
    path = fmu_path("InverseKinematics", 2)
    md = read_model_description(str(path))
    unzip = extract(str(path))
    messages = []
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, \
        fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
    from fmpy import calloc, free
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda e, i, st, c, m: messages.append(m.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    with pytest.raises(Exception):
        fmu.instantiate(callbacks=cb)
    assert any(md.guid in m and "00000000" in m for m in messages)
    shutil.rmtree(unzip, ignore_errors=True)


# ---- bounded work per call (issue 11) ------------------------------------------------------
# Before: MotionController's DoStep looped over every controller sample of [t, t + h) with a
# double counter (h >= 1e15 never returned, controller.period = 1e-12 made a 1 ms step take
# > 10 s), ActuatorServo's cost was h / solver.step (solver.step = 1e-12 hung a 1 ms step), and
# MotionCueing's matrix exponential halved an infinite norm for ever when A h overflowed
# (x.frequency = 1e150, h = 1e15). Each case runs in a child process under a 30 s guard
# against hangs (not a speed limit): the call must return, with an Error naming the cause.

_STEP_CHILD = r"""
import json, sys
from stewartsim.fmi.slave import Slave, SlaveError
name, version, cases = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
for params, h in cases:
    print(json.dumps({"running": [params, h]}), flush=True)
    s = Slave.load(name, version)
    done = {"status": "OK", "call": None, "message": ""}
    try:
        s.set(params)
        s.initialize()
        s.step(0.0, h)
    except SlaveError as e:
        done.update(status=e.status, call=e.call, message=" | ".join(e.messages))
    finally:
        s.close()
    print(json.dumps(done), flush=True)
"""

_MC = [({}, 1e15, ["doStep", "h = 1e+15 s", "1e+18 samples", "controller.period = 0.001 s",
                   "the 100000 allowed"]),
       ({"controller.period": 1e-12}, 1e-3,
        ["exitInitializationMode", "controller.period = 1e-12 s is below its minimum 1e-06 s"])]
_AS = [({}, 1e15, ["doStep", "h = 1e+15 s", "1e+19 solver steps", "solver.step = 0.0001 s",
                   "the 100000 allowed"]),
       ({"solver.step": 1e-12}, 1e-3,
        ["exitInitializationMode", "solver.step = 1e-12 s is below its minimum 1e-07 s"])]
UNBOUNDED_BEFORE = {
    "MotionController": _MC, "RotaryMotionController": _MC,
    "ActuatorServo": _AS, "RotaryActuatorServo": _AS,
    "MotionCueing": [({"x.frequency": 1e150}, 1e15, ["doStep", "h = 1e+15 s", "x filter"]),
                     ({"tilt.frequency": 1e150}, 1e15, ["doStep", "h = 1e+15 s",
                                                         "tilt roll filter"])],
}


def _steps_in_a_child(name, version, cases, tmp_path):
    """[(status, call, message)] of initialise + DoStep(0, h) for each (parameters, h)."""
    import json
    import subprocess
    import sys
    args = [sys.executable, "-c", _STEP_CHILD, name, str(version),
            json.dumps([[p, h] for p, h in cases])]
    log = tmp_path / "child.jsonl"  # a file, not a pipe: what the child said before a hang
    with open(log, "w") as out:
        try:
            run = subprocess.run(args, stdout=out, stderr=subprocess.PIPE, text=True, timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{name} FMI {version}: no return within 30 s; the child's last line: "
                        f"{log.read_text().splitlines()[-1:]}")
    assert run.returncode == 0, run.stderr[-2000:]
    rows = [json.loads(line) for line in log.read_text().splitlines() if line.startswith("{")]
    return [(r["status"], r["call"], r["message"]) for r in rows if "running" not in r]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", COMPONENTS)
def test_every_call_returns_for_huge_steps_and_the_cases_that_hung_are_errors(name, version,
                                                                             tmp_path):
    """DoStep(0, h) with the defaults for h = 1e4 s and 1e15 s returns (OK or an Error), in
    every FMU; the cases that hung or ran unbounded before return an Error naming the cause."""
    special = UNBOUNDED_BEFORE.get(name, [])
    cases = [({}, 1e4), ({}, 1e15)] + [(p, h) for p, h, _ in special]
    results = _steps_in_a_child(name, version, cases, tmp_path)
    assert len(results) == len(cases)
    for (params, h), (status, call, message) in zip(cases, results):
        assert status in ("OK", "Warning", "Error"), (params, h, status, message)
    for (params, h, parts), (status, call, message) in zip(special, results[2:]):
        assert status == "Error", (params, h, status)
        for part in parts:
            assert part in f"{call}: {message}", (params, h, message)


def test_the_committed_systems_stay_orders_of_magnitude_below_the_work_maximum():
    """Every MotionController and ActuatorServo in systems/: the samples or solver steps of one
    of its DoSteps are at most 1/1000 of the maximum its model description declares."""
    from stewartsim.paths import SYSTEMS
    from stewartsim.system.ssp import load_system
    from stewartsim.system.validation import decimation
    work = {"MotionController": ("controller.period", r"at most (\d+) samples"),
            "RotaryMotionController": ("controller.period", r"at most (\d+) samples"),
            "ActuatorServo": ("solver.step", r"of at most (\d+) steps"),
            "RotaryActuatorServo": ("solver.step", r"of at most (\d+) steps")}
    seen = 0
    for folder in sorted(p for p in SYSTEMS.iterdir() if (p / "SystemStructure.ssd").exists()):
        system = load_system(folder)
        for comp in system.components.values():
            if comp.fmu.stem not in work:
                continue
            name, pattern = work[comp.fmu.stem]
            s = Slave(comp.fmu)
            try:
                v = s.variable(name)
            finally:
                s.close()
            n_max = int(re.search(pattern, v.description).group(1))
            unit = float(comp.parameters[name].value) if name in comp.parameters else float(v.start)
            h = system.step_size * decimation(comp.step_size_hint, system.step_size)
            assert h / unit <= n_max / 1000, (folder.name, comp.name, h, unit, n_max)
            seen += 1
    assert seen >= 6
