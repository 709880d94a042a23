"""Tests of stewartsim.diagnosis.marks and the effect marks of variables.toml (stewartsim.build.codegen)."""

import json
import tomllib
import zipfile
from types import SimpleNamespace

import pytest

from stewartsim.build import codegen
from stewartsim.build.fmubuild import EFFECTS_FILE, component_source
from stewartsim.diagnosis.effects import RECIPROCAL, _library_from_doc, library_for_system, load_effects
from stewartsim.diagnosis.marks import MARKS_FILE, component_marks, fmu_marks, marked_effects
from stewartsim.errors import InputError
from stewartsim.paths import ROOT, SYSTEMS

TOY = '''[model]
name = "Toy"

[sizes]
N = 3

[[variable]]
field = "play"
name = "play[{i}].width"
size = "N"
vr = 10
type = "Float64"
causality = "parameter"
unit = "m"
start = 0.0
%s
[[variable]]
field = "lag"
name = "lag.time"
vr = 20
type = "Float64"
causality = "parameter"
unit = "s"
start = 0.0
'''
MARK = 'effect = { name = "play", step = 1e-5, bounds = [0.0, 0.001], evidence = "velocity_sign" }\n'


def toy(tmp_path, mark=MARK, name="Toy"):
    folder = tmp_path / name
    folder.mkdir()
    (folder / "variables.toml").write_text(TOY % mark)
    return codegen.load_component(folder)


def test_marks_change_neither_the_model_descriptions_nor_the_token(tmp_path):
    plain, marked = toy(tmp_path, mark="", name="A"), toy(tmp_path, name="B")
    assert plain.marks == [] and len(marked.marks) == 1
    t1, t2 = codegen.instantiation_token(plain), codegen.instantiation_token(marked)
    assert t1 == t2
    for version in (2, 3):
        assert codegen.model_description_xml(plain, version, t1, []) == codegen.model_description_xml(marked, version, t2, [])


def test_a_mark_lists_its_parameter_size_unit_and_bounds(tmp_path):
    (m,) = codegen.effect_marks(toy(tmp_path))["effects"]
    assert (m["name"], m["parameter"], m["size"], m["unit"]) == ("play", "play[{i}].width", 3, "m")
    assert m["bounds"] == [0.0, 0.001] and m["step"] == 1e-5 and m["evidence"] == "velocity_sign"


@pytest.mark.parametrize("mark, message", [
    ('effect = { name = "play", step = 1e-5 }', "missing key 'bounds'"),
    ('effect = { name = "play", step = 1e-5, bounds = [0.001, 0.002] }', "around 0"),
    ('effect = { name = "play", step = 0, bounds = [0.0, 0.001] }', "step must be > 0"),
    ('effect = { name = "play", step = 1e-5, bounds = [0.0, 0.001], colour = 1 }', "unknown key"),
    ('effect = { name = "play", step = 1e-5, bounds = [0.0, 0.001], evidence = "smell" }', "evidence"),
])
def test_bad_marks_fail_the_build_naming_the_variable(tmp_path, mark, message):
    with pytest.raises(ValueError, match=message) as info:
        toy(tmp_path, mark + "\n")
    assert "play[{i}].width" in str(info.value)


STAIRS = TOY.replace('[[variable]]\nfield = "lag"', '''[[variable]]
field = "quantum"
name = "pulses_per_metre"
vr = 30
type = "Float64"
causality = "parameter"
unit = "1/m"
start = 0.0
%s
[[variable]]
field = "cmd"
name = "cmd[{i}].position"
size = "N"
vr = 40
type = "Float64"
causality = "output"
unit = "m"

[[variable]]
field = "lag"''').replace("%s\n[[variable]]\nfield = \"quantum\"", "\n[[variable]]\nfield = \"quantum\"", 1)


def stairs(tmp_path, mark):
    folder = tmp_path / "Stairs"
    folder.mkdir()
    (folder / "variables.toml").write_text(STAIRS % mark)
    return codegen.load_component(folder)


def test_a_staircase_mark_lists_the_outputs_it_rounds(tmp_path):
    mark = ('effect = { name = "quantisation", coefficient = "reciprocal", unit = "m", step = 1e-5, '
            'bounds = [0.0, 0.001], evidence = "staircase", signal = "cmd[{i}].position" }')
    (m,) = codegen.effect_marks(stairs(tmp_path, mark))["effects"]
    assert m["signals"] == ["cmd[1].position", "cmd[2].position", "cmd[3].position"] and "signal" not in m


@pytest.mark.parametrize("extra, message", [
    ('evidence = "staircase"', "needs signal"),
    ('evidence = "staircase", signal = "cmd[{i}].speed"', "names no output of Toy"),
    ('evidence = "staircase", signal = "pulses_per_metre"', "names no output"),   # a parameter, not an output
    ('signal = "cmd[{i}].position"', "for evidence = \"staircase\" only"),
])
def test_bad_staircase_marks_fail_the_build_naming_the_variable(tmp_path, extra, message):
    mark = f'effect = {{ name = "q", coefficient = "reciprocal", unit = "m", step = 1e-5, bounds = [0.0, 0.001], {extra} }}'
    with pytest.raises(ValueError, match=message) as info:
        stairs(tmp_path, mark)
    assert "pulses_per_metre" in str(info.value)


def test_the_controller_quantisation_is_a_staircase_of_its_six_commands():
    lib = library_for_system(SYSTEMS / "tank_measured")
    e = lib["quantisation"]
    assert e.evidence == "staircase"
    assert e.signals == tuple(f"controller.command[{i}].position" for i in range(1, 7))


def test_a_mark_in_a_shared_include_applies_to_the_models_it_names():
    fk = codegen.load_component(ROOT / "components" / "ForwardKinematics")
    ik = codegen.load_component(ROOT / "components" / "InverseKinematics")
    assert "base_joint_angle_error" in {m["name"] for m in fk.marks}
    assert ik.marks == []


def test_the_servo_marks_every_effect_parameter():
    comp = codegen.load_component(ROOT / "components" / "ActuatorServo")
    marked = {m["parameter"] for m in comp.marks}
    effects = {v.name.replace("[1]", "[{i}]") for v in comp.variables if v.causality == "parameter"
               and v.type == "Float64" and v.start == 0.0 and v.index in (-1, 0) and "start_position" not in v.name
               and v.name not in ("servo.feedforward",)}
    assert effects <= marked, effects - marked
    names = {m["name"] for m in comp.marks}
    assert {"offset", "coulomb", "coulomb_asymmetry", "viscous_asymmetry", "backlash", "deadzone_drive", "delay",
            "gain_error"} <= names


def test_side_file_is_read_from_the_fmu(tmp_path):
    assert EFFECTS_FILE == MARKS_FILE
    comp = toy(tmp_path)
    fmu = tmp_path / "Toy.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr(MARKS_FILE, json.dumps(codegen.effect_marks(comp)))
    marks, where = component_marks(fmu)
    assert [m["parameter"] for m in marks] == ["play[{i}].width"] and MARKS_FILE in where
    bad = tmp_path / "Bad.fmu"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr(MARKS_FILE, json.dumps({"format": 7}))
    with pytest.raises(InputError, match="format 1"):
        fmu_marks(bad)


def test_marks_become_shared_and_per_leg_candidates(tmp_path):
    comp = toy(tmp_path)
    fmu = tmp_path / "Toy.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr(MARKS_FILE, json.dumps(codegen.effect_marks(comp)))
    system = SimpleNamespace(components={"a": SimpleNamespace(fmu=fmu), "b": SimpleNamespace(fmu=fmu)})
    effects = {e.name: e for e in marked_effects(system)}
    # two instances mark "play": prefixed by instance; one shared candidate and one per element each
    assert sorted(effects) == sorted([f"{i}_play{s}" for i in "ab" for s in ("", "_1", "_2", "_3")])
    assert effects["a_play"].values([1e-4], {f"a.play[{k}].width": 0.0 for k in (1, 2, 3)}) == \
        {f"a.play[{k}].width": 1e-4 for k in (1, 2, 3)}
    assert effects["b_play_2"].parameters == ["b.play[2].width"]
    assert effects["a_play_3"].evidence == "velocity_sign" and effects["a_play_3"].bounds == (0.0, 0.001)
    only = marked_effects(system, instances=["a"], legs=[2], exclude=["*_1"])
    assert [e.name for e in only] == ["play_2"]   # one instance left: no prefix


def test_tank_marks_give_about_a_hundred_candidates_in_the_fmu_units():
    lib = load_effects_marked(SYSTEMS / "tank_measured")
    # 126 today: 90 servo / controller / mechanism candidates and 36 per-joint / per-leg
    # mechanism errors (radial and height per joint, lead error and length offset per leg)
    assert 100 <= len(lib) <= 150
    assert lib["backlash_4"].parameters == ["servo.backlash[4].width"] and lib["backlash"].display_unit == "um"
    q = lib["quantisation"]
    assert q.components[0].coefficients == {"controller.quantisation.pulses_per_metre": RECIPROCAL}
    assert q.values([2e-4], {"controller.quantisation.pulses_per_metre": 0.0}) == \
        {"controller.quantisation.pulses_per_metre": pytest.approx(5000.0)}
    assert q.values([0.0], {"controller.quantisation.pulses_per_metre": 0.0}) == \
        {"controller.quantisation.pulses_per_metre": 0.0}
    assert lib["coulomb_asymmetry_2"].requires == ("coulomb_2",)


def load_effects_marked(system_dir, extra=""):
    """The library an effects.toml beside `system_dir`'s SSD with `[candidates] marked = true` (+ `extra`) gives."""
    doc = tomllib.loads("[candidates]\nmarked = true\n" + extra)
    return _library_from_doc(doc, "test effects.toml", system_dir)


def test_an_effect_entry_replaces_the_marked_candidate_of_its_name(tmp_path):
    lib = load_effects_marked(SYSTEMS / "tank_measured", '[instances]\nactuator = "servo"\n'
                              '[[effect]]\ntemplate = "coulomb"\nlegs = [1, 2]\n')
    assert lib.names[0] == "coulomb" and sorted(lib["coulomb"].parameters) == [
        "servo.coulomb[1].negative", "servo.coulomb[1].positive", "servo.coulomb[2].negative",
        "servo.coulomb[2].positive"]
    assert lib.names.count("coulomb") == 1 and "coulomb_5" in lib


def test_existing_effects_files_keep_their_candidates():
    assert library_for_system(SYSTEMS / "emps").names == [
        "coulomb", "offset", "viscous_asymmetry", "coulomb_asymmetry", "delay", "gain_error", "deadzone_drive",
        "backlash"]


def test_candidates_table_is_checked(tmp_path):
    p = tmp_path / "effects.toml"
    p.write_text("[candidates]\nmarked = 1\n")
    with pytest.raises(InputError, match="marked must be true or false"):
        load_effects(p)
    p.write_text("[candidates]\nmarked = true\n")
    with pytest.raises(InputError, match="SystemStructure.ssd"):
        load_effects(p)
    p.write_text("[candidates]\nmarked = true\nflavour = 2\n")
    with pytest.raises(InputError, match="unknown key"):
        load_effects(p)


@pytest.mark.parametrize("name", ["ActuatorServo", "MotionController", "ForwardKinematics", "RotaryActuatorServo",
                                  "InverseKinematics"])
def test_without_a_side_file_the_marks_come_from_the_components_variables_toml(name, tmp_path):
    """An FMU built before the side file: the checkout's variables.toml gives what the build would pack."""
    folder, variant = component_source(name)
    want = codegen.effect_marks(codegen.load_component(folder, variant))["effects"]
    fmu = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="x">'
                   f'<CoSimulation modelIdentifier="{name}"/><ModelVariables/></fmiModelDescription>')
    marks, where = component_marks(fmu)
    assert marks == want and (where.endswith("variables.toml") or not want)


def test_the_mechanism_errors_are_per_joint_and_per_leg_candidates_of_the_forward_kinematics_only():
    """Joint radius and height errors (base and platform), leg-length offsets and per-screw
    lead errors: one candidate per joint or leg (no shared one: that is a global parameter
    already), marked on ForwardKinematics alone (IK and the compensator keep the nominal)."""
    fk = codegen.load_component(ROOT / "components" / "ForwardKinematics")
    marks = {m["name"]: m for m in fk.marks}
    for name, parameter in [("base_joint_radius_error", "geometry.base_joint[{i}].radial_error"),
                            ("base_joint_height_error", "geometry.base_joint[{i}].height_error"),
                            ("platform_joint_radius_error", "geometry.platform_joint[{i}].radial_error"),
                            ("platform_joint_height_error", "geometry.platform_joint[{i}].height_error"),
                            ("leg_length_offset", "leg[{i}].length_offset"),
                            ("screw_lead_error", "leg[{i}].screw_lead_error")]:
        assert marks[name]["parameter"] == parameter and marks[name]["shared"] is False
    assert marks["platform_joint_height_error"]["bounds"] == [-5e-3, 5e-3]
    assert codegen.load_component(ROOT / "components" / "InverseKinematics").marks == []
    lib = load_effects_marked(SYSTEMS / "tank_measured")
    assert lib["platform_joint_height_error_4"].parameters == ["fk.geometry.platform_joint[4].height_error"]
    assert lib["screw_lead_error_2"].parameters == ["fk.leg[2].screw_lead_error"]
    assert lib["leg_length_offset_6"].bounds == (-5e-3, 5e-3)
    assert "platform_joint_height_error" not in lib and "leg_length_offset" not in lib
    assert lib["base_joint_radius_error_1"].values([1e-3], {"fk.geometry.base_joint[1].radial_error": 0.0}) == \
        {"fk.geometry.base_joint[1].radial_error": 1e-3}
