"""The shared FMI layer's get/set tables (stewartsim.build.codegen) and its block fast path.

A toy component with an awkward layout (an array followed by a scalar, an Int32 between
doubles, a tunable parameter next to a fixed one, a value-reference gap, a local between
outputs) is generated, compiled with the FMI 2 layer and driven through ctypes: the runs
in the table, block gets and sets against the same values read one at a time, and the
statuses and messages of a refused block. Once with small value references (the index
table) and once from 70000 on (the binary search).
"""

import ctypes as C
import math
import random
import re
import shutil
import subprocess
import textwrap

import pytest

from stewartsim.build import codegen
from stewartsim.build.fmubuild import ROOT, fmi_headers

LAYER = ROOT / "components" / "common" / "fmi"
TOML = '''
[model]
name = "Blocks"
[sizes]
N = 3
[[variable]]
field = "u"
name = "u[{i}]"
size = "N"
vr = 1
type = "Float64"
causality = "input"
start = 0.0
[[variable]]
field = "w"
name = "w"
vr = 4
type = "Float64"
causality = "input"
start = 0.0
[[variable]]
field = "k"
name = "k"
vr = 5
type = "Int32"
causality = "parameter"
start = 1
[[variable]]
field = "g"
name = "g[{i}]"
size = 2
vr = 6
type = "Float64"
causality = "parameter"
variability = "tunable"
start = [1.0, 2.0]
[[variable]]
field = "c"
name = "c"
vr = 8
type = "Float64"
causality = "parameter"
start = 0.5
[[variable]]
field = "y"
name = "y[{i}]"
size = "N"
vr = 20
type = "Float64"
causality = "output"
[[variable]]
field = "z"
name = "z"
vr = 23
type = "Float64"
causality = "output"
[[variable]]
field = "q"
name = "q"
vr = 25
type = "Float64"
causality = "output"
[[variable]]
field = "s"
name = "s"
vr = 24
type = "Float64"
causality = "local"
start = 0.0
[[variable]]
field = "flag"
name = "flag"
vr = 30
type = "Boolean"
causality = "output"
'''
MODEL_C = r'''
#include "fmi_common.h"
Status model_initialize(ModelInstance *comp) {
    for (int i = 0; i < N; i++) M(y[i]) = M(g[0]) * M(u[i]) + M(c);
    M(z) = M(g[1]) * M(w);
    M(q) = M(y[0]) + M(z) + M(k);
    M(flag) = M(q) > 0;
    return STATUS_OK;
}
Status model_do_step(ModelInstance *comp, double t, double h) {
    (void)t;
    M(s) += h;
    return model_initialize(comp);
}
'''
#: value reference -> the run of its row (by hand from the layout above)
RUNS = {1: 4, 2: 3, 3: 2, 4: 1, 5: 0, 6: 2, 7: 1, 8: 1, 20: 4, 21: 3, 22: 2, 23: 1, 24: 1, 25: 1, 30: 0}
LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)


class Callbacks(C.Structure):
    _fields_ = [("logger", LOGGER), ("alloc", C.c_void_p), ("free", C.c_void_p),
                ("stepFinished", C.c_void_p), ("env", C.c_void_p)]


def _component(tmp_path, base: int):
    """(component, header) of the toy with every value reference moved up by ``base``."""
    folder = tmp_path / "Blocks"
    folder.mkdir()
    text = re.sub(r"^vr = (\d+)$", lambda m: f"vr = {int(m.group(1)) + base}", TOML, flags=re.M)
    (folder / "variables.toml").write_text(text)
    comp = codegen.load_component(folder)
    return comp, codegen.generate_header(comp, "{token}")


def _compile(tmp_path, base: int):
    """(the toy compiled with the FMI 2 layer as the build does, its Float64 value references)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler", pytrace=False)
    comp, header = _component(tmp_path, base)
    (tmp_path / "model_variables.h").write_text(header)
    (tmp_path / "model.c").write_text(MODEL_C)
    lib = tmp_path / "Blocks.so"
    subprocess.run([cc, "-O3", "-fno-math-errno", "-std=gnu99", "-Wall", "-Wextra", "-Werror",
                    "-shared", "-fPIC", f"-I{tmp_path}", f"-I{LAYER}", f"-I{fmi_headers()}",
                    "-o", str(lib), str(tmp_path / "model.c"), str(LAYER / "fmi_common.c"),
                    str(LAYER / "fmi2_api.c"), "-lm"], check=True)
    return lib, sorted(v.vr for v in comp.variables if v.type == "Float64")


class Toy:
    """A fresh instance of the compiled toy (FMI 2), its messages in ``log``."""

    def __init__(self, lib, vrs, base: int):
        self.base = base
        self.vrs = vrs
        self.dll = C.CDLL(str(lib))
        self.dll.fmi2Instantiate.restype = C.c_void_p
        self.log = []
        self._logger = LOGGER(lambda env, name, status, category, message: self.log.append(message.decode()))
        self._callbacks = Callbacks(self._logger, None, None, None, None)
        self.c = C.c_void_p(self.dll.fmi2Instantiate(b"toy", 1, b"{token}", b"", C.byref(self._callbacks), 0, 0))
        assert self.c.value

    def call(self, name, *args) -> int:
        return getattr(self.dll, name)(self.c, *args)

    def start(self):
        assert self.call("fmi2SetupExperiment", 0, C.c_double(0), C.c_double(0), 0, C.c_double(0)) == 0
        assert self.call("fmi2EnterInitializationMode") == 0
        assert self.call("fmi2ExitInitializationMode") == 0

    def get(self, vrs) -> tuple[int, list[float]]:
        values = (C.c_double * len(vrs))(*[-1.0] * len(vrs))
        status = self.call("fmi2GetReal", (C.c_uint * len(vrs))(*vrs), C.c_size_t(len(vrs)), values)
        return status, list(values)

    def set(self, vrs, values) -> int:
        return self.call("fmi2SetReal", (C.c_uint * len(vrs))(*vrs), C.c_size_t(len(vrs)),
                         (C.c_double * len(vrs))(*values))

    def step(self, t, h=1e-3) -> int:
        return self.call("fmi2DoStep", C.c_double(t), C.c_double(h), 1)


@pytest.fixture(scope="module", params=[0, 70000], ids=["index", "binary-search"])
def library(request, tmp_path_factory):
    return (*_compile(tmp_path_factory.mktemp("toy"), request.param), request.param)


@pytest.fixture
def toy(library):
    toy = Toy(*library)
    yield toy
    toy.call("fmi2FreeInstance")


@pytest.mark.parametrize("base", [0, 70000])
def test_the_header_holds_each_rows_run_and_one_finiteness_term_per_stored_block(tmp_path, base):
    _, header = _component(tmp_path, base)
    rows = re.findall(r'\{(\d+), TYPE_\w+, CAUSALITY_\w+, (?:true|false), offsetof\(ModelData, [^)]+\), '
                      r'"[^"]+", (\d+)\},', header)
    assert {int(vr) - base: int(run) for vr, run in rows} == RUNS
    # y[1..3], z and q are stored one after the other: one term (q's vr gap does not matter)
    assert re.findall(r"nonfinite_bits\(p \+ offsetof\(ModelData, (\w+\[?\d*\]?)\), (\d+)\)", header) == \
        [("y[0]", "5")]
    # the blocks that span two fields, and only those, have their offsets asserted
    assert re.findall(r"typedef char stored_after_(\w+)\[", header) == ["u", "y", "z"]
    size = int(re.search(r"#define VR_INDEX_SIZE (\d+)", header).group(1))
    assert size == (31 if base == 0 else 0)
    if base == 0:
        index = re.search(r"VR_INDEX\[VR_INDEX_SIZE\] = \{(.*?)\};", header, re.S).group(1)
        rows = [int(x) for x in index.replace(",", " ").split()]
        assert rows[:9] == [0, 1, 2, 3, 4, 5, 6, 7, 8] and rows[20:31] == [9, 10, 11, 12, 13, 14, 0, 0, 0, 0, 15]


def test_block_gets_and_sets_give_what_one_value_at_a_time_gives(toy):
    toy.start()
    b = toy.base
    assert toy.set([b + 1, b + 2, b + 3, b + 4], [0.25, -1.5, 3.0, 7.0]) == 0
    assert toy.step(0.0) == 0
    status, block = toy.get([0] + toy.vrs)
    assert status == 0
    one_by_one = [toy.get([vr])[1][0] for vr in [0] + toy.vrs]
    assert block == one_by_one
    # y = g1 u + c, z = g2 w, q = y1 + z + k, s = h
    assert block == [1e-3, 0.25, -1.5, 3.0, 7.0, 1.0, 2.0, 0.5, 0.75, -1.0, 3.5, 14.0, 1e-3, 15.75]
    rng = random.Random(5)
    for _ in range(50):
        vrs = rng.sample([0] + toy.vrs, rng.randint(1, len(toy.vrs)))
        status, values = toy.get(vrs)
        assert status == 0 and values == [one_by_one[([0] + toy.vrs).index(vr)] for vr in vrs]
    assert toy.log == []


def test_a_non_finite_value_in_a_block_is_refused_after_storing_the_values_before_it(toy):
    toy.start()
    b = toy.base
    status = toy.set([b + 1, b + 2, b + 3, b + 4], [1.0, 2.0, math.inf, 4.0])
    assert status == 3
    assert toy.log == [f"fmi2SetReal: value inf for u[3] (value reference {b + 3}) is not finite"]
    assert toy.get([b + 1, b + 2, b + 3, b + 4]) == (0, [1.0, 2.0, 0.0, 0.0])


def test_a_tunable_block_is_stored_before_the_fixed_parameter_after_it_is_refused(toy):
    toy.start()
    b = toy.base
    assert toy.set([b + 6, b + 7, b + 8], [3.0, 4.0, 5.0]) == 3
    assert toy.log == [f"fmi2SetReal is not allowed for value reference {b + 8} (c is a parameter that "
                       "is not tunable) in state StepMode"]
    assert toy.get([b + 6, b + 7, b + 8]) == (0, [3.0, 4.0, 0.5])


def test_unknown_and_wrong_type_references_inside_a_block_get_are_errors(toy):
    toy.start()
    b = toy.base
    assert toy.get([b + 20, b + 21, b + 26, b + 22])[0] == 3
    assert toy.log[-1] == f"fmi2GetReal: unknown value reference {b + 26}"
    assert toy.get([b + 20, b + 5])[0] == 3
    assert toy.log[-1] == f"fmi2GetReal is not allowed for value reference {b + 5} (k is of type Int32)"


def test_a_step_to_a_non_finite_output_names_the_first_by_value_reference(toy):
    toy.start()
    b = toy.base
    assert toy.set([b + 2, b + 4], [1e308, 1e308]) == 0
    assert toy.set([b + 6], [4.0]) == 0  # y[2] = 4e308 and z = 2e308 overflow
    assert toy.step(0.0) == 3
    assert toy.log == ["DoStep: output y[2] = inf is not finite at t = 0"]
    status, values = toy.get([b + 21, b + 22])
    assert status == 3 and values[0] == math.inf
    assert toy.log[-1] == (f"fmi2GetReal: value reference {b + 21} is inf (the instance is in the error "
                           "state after an earlier error)")
