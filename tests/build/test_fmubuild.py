"""Tests of stewartsim.build.fmubuild's source lists: each component compiles and packs model.c,
the FMI layer, its declared sources and the headers they include, and nothing else."""

import pytest

from stewartsim.build import codegen, fmubuild
from stewartsim.build.fmubuild import ROOT, component_files, component_names, component_source

LAYER = {"fmi_common.c", "fmi_common.h", "fmi2_api.c", "fmi3_api.c"}


def _files(name):
    return component_files(codegen.load_component(*component_source(name)))


@pytest.mark.parametrize("name, extra", [
    ("Trajectory", set()),
    ("ActuatorServo", set()),
    ("RotaryMotionController", set()),
    ("InverseKinematics", {"platform.c", "platform.h", "geometry.h", "vec3.h", "lanes.c"}),
    ("CouplingCompensator", {"platform.c", "platform.h", "geometry.h", "vec3.h"}),
    ("RspsInverseKinematics", {"platform.c", "platform.h", "rsps.c", "rsps.h", "vec3.h"}),
])
def test_a_component_has_model_c_the_fmi_layer_and_what_it_declares(name, extra):
    files = _files(name)
    assert set(files) == {"model.c"} | LAYER | extra
    assert next(iter(files)) == "model.c"
    assert all(p.is_file() and p.is_absolute() for p in files.values())


def test_every_component_resolves_its_files():
    for name in component_names():
        assert "model.c" in _files(name), name


def test_sources_cmake_lists_the_c_files_and_their_folders():
    comp = codegen.load_component(*component_source("ForwardKinematics"))
    text = fmubuild._sources_cmake(comp, ROOT)
    kinematics = (ROOT / "components" / "common" / "kinematics").resolve()
    model = (ROOT / "components" / "ForwardKinematics" / "model.c").resolve()
    assert (f'set(MODEL_SOURCES "{model.as_posix()};{(kinematics / "platform.c").as_posix()};'
            f'{(kinematics / "lanes.c").as_posix()}")') in text
    assert f'set(MODEL_INCLUDE_DIRS "{kinematics.as_posix()}")' in text


def test_an_include_that_no_declared_folder_holds_names_the_fix(tmp_path):
    (tmp_path / "components" / "common" / "fmi").mkdir(parents=True)
    (tmp_path / "components" / "common" / "fmi" / "fmi_common.c").write_text('#include "model_variables.h"\n')
    for f in ("fmi2_api.c", "fmi3_api.c"):
        (tmp_path / "components" / "common" / "fmi" / f).write_text('#include "fmi2Functions.h"\n')
    folder = tmp_path / "components" / "Axis"
    folder.mkdir()
    (folder / "model.c").write_text('#include "helper.h"\n')
    comp = codegen.Component(name="Axis", description="", folder=folder)
    with pytest.raises(ValueError, match=r"includes 'helper.h'.*\[model\] sources of Axis/variables.toml"):
        component_files(comp, tmp_path)
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "helper.h").write_text("/* header only */\n")
    comp.sources = [(tmp_path / "lib" / "helper.h").resolve()]
    assert set(component_files(comp, tmp_path)) == {"model.c", "helper.h", "fmi_common.c",
                                                    "fmi2_api.c", "fmi3_api.c"}
