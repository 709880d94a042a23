"""Tests of stewartsim.diagnosis.effects: the effect library, its TOML schema, the templates and their match with the FMUs."""

import math

from pathlib import Path

import pytest

from stewartsim.diagnosis.effects import RELATIVE, effect_from_spec, library_for_system, load_effects, load_templates
from stewartsim.fmi.model_description import model_description
from stewartsim.paths import SYSTEMS

#: the systems `stewartsim diagnose` accepts: each has its own effects.toml
DIAGNOSED = ("emps", "tank_simulator", "tank_measured")
SERVO = {"actuator": "servo"}


def emps():
    return library_for_system(SYSTEMS / "emps")


def tank():
    return library_for_system(SYSTEMS / "tank_simulator")


@pytest.fixture
def fmu_parameters(require_fmus):
    def parameters(name):
        (path,) = require_fmus(name)
        return {v.name for v in model_description(path).variables.values() if v.causality == "parameter"}
    return parameters


def write(tmp_path, text, instances='[instances]\nactuator = "servo"\n'):
    """An effects.toml with `text` (after an [instances] table binding the actuator role)."""
    p = tmp_path / "effects.toml"
    p.write_text(instances + text)
    return p


# -- arithmetic of an effect --------------------------------------------------------------------

def test_symmetric_coulomb_moves_both_levels():
    e = emps()["coulomb"]
    nominal = {"servo.coulomb[1].positive": 1.0, "servo.coulomb[1].negative": 2.0}
    assert e.values([20.0], nominal) == {"servo.coulomb[1].positive": 21.0, "servo.coulomb[1].negative": 22.0}


def test_asymmetries_split_around_the_mean():
    lib = emps()
    nominal = {"servo.coulomb[1].positive": 20.0, "servo.coulomb[1].negative": 20.0,
               "servo.viscous[1].delta_positive": 0.0, "servo.viscous[1].delta_negative": 0.0}
    v = lib.values({"coulomb_asymmetry": [4.0], "viscous_asymmetry": [-70.0]}, nominal)
    assert v["servo.coulomb[1].positive"] - v["servo.coulomb[1].negative"] == pytest.approx(4.0)
    assert v["servo.coulomb[1].positive"] + v["servo.coulomb[1].negative"] == pytest.approx(40.0)
    assert v["servo.viscous[1].delta_positive"] == pytest.approx(-35.0)
    assert v["servo.viscous[1].delta_negative"] == pytest.approx(35.0)


def test_relative_coefficient_scales_the_nominal():
    lib = tank()
    assert lib["lead_scale_error"].components[0].coefficients == {"fk.screw.lead": RELATIVE}
    v = lib.values({"screw_lead": [0.02], "lead_scale_error": [0.1]}, {"fk.screw.lead": 0.0})
    assert v == {"fk.screw.lead": pytest.approx(0.02)}  # relative to the nominal 0: the scale error needs a lead
    assert lib["lead_scale_error"].values([0.1], {"fk.screw.lead": 0.02}) == {"fk.screw.lead": pytest.approx(0.022)}


def test_per_leg_effect_has_one_component_per_leg():
    e = tank()["leg_length_offset"]
    assert e.size == 6 and e.labels[2] == "leg_length_offset[leg 3]"
    v = e.values([0, 0, 1e-3, 0, 0, 0], {f"servo.offset[{i}].position": 0.0 for i in range(1, 7)})
    assert v["servo.offset[3].position"] == pytest.approx(1e-3) and v["servo.offset[1].position"] == 0.0


def test_shared_magnitude_over_several_legs():
    e = effect_from_spec({"template": "delay", "legs": [1, 2, 3]}, instances=SERVO)
    assert e.size == 1 and e.parameters == ["servo.delay[1].time", "servo.delay[2].time", "servo.delay[3].time"]
    assert e.display(0.002) == "2 ms"


def test_wrong_number_of_magnitudes_is_refused():
    with pytest.raises(ValueError, match="1 component.*got 2"):
        emps()["offset"].values([1.0, 2.0], {"servo.offset[1].force": 0.0})


# -- the libraries against the FMUs ----------------------------------------------------------------

def test_emps_library_names_only_parameters_the_servo_has(fmu_parameters):
    # the ActuatorServo renamed a parameter once (coulomb.velocity_scale went); this catches the next one
    servo = fmu_parameters("ActuatorServo")
    lib = emps()
    for p in lib.parameters:
        inst, var = p.split(".", 1)
        assert inst == "servo" and var in servo, p
    assert lib.names[:3] == ["coulomb", "offset", "viscous_asymmetry"]
    assert {e.name for e in lib} >= {"offset", "coulomb", "coulomb_asymmetry", "viscous_asymmetry", "backlash",
                                     "deadzone_drive", "delay", "gain_error"}


TEMPLATES = Path(__file__).with_name("tank_templates.toml")  # tank_measured's former nine templates


@pytest.mark.parametrize("source", ["tank_simulator", "templates"])
def test_tank_libraries_name_parameters_of_their_fmus(source, fmu_parameters):
    have = {"servo": fmu_parameters("ActuatorServo"), "fk": fmu_parameters("ForwardKinematics")}
    lib = library_for_system(SYSTEMS / source) if source != "templates" else load_effects(TEMPLATES)
    for p in lib.parameters:
        inst, var = p.split(".", 1)
        assert var in have[inst], p
    assert {"screw_lead", "lead_scale_error", "leg_length_offset", "base_joint_angle_error"} <= set(lib.names)


def test_tank_measured_takes_every_mark_of_its_fmus(fmu_parameters):
    """Its library is what the FMUs express: every parameter is one of its instance's FMU, every
    kind of mark is there (shared and per leg), and only the drive dead zone is left out."""
    have = {"servo": fmu_parameters("ActuatorServo"), "fk": fmu_parameters("ForwardKinematics"),
            "controller": fmu_parameters("MotionController")}
    lib = library_for_system(SYSTEMS / "tank_measured")
    for p in lib.parameters:
        inst, var = p.split(".", 1)
        assert var in have[inst], p
    names = set(lib.names)
    assert {"screw_lead", "quantisation", "controller_delay", "coulomb", "coulomb_3", "coulomb_asymmetry_3",
            "backlash", "backlash_6", "offset_position_2", "leg_length_offset_4", "screw_lead_error_1",
            "base_joint_height_error_5", "platform_joint_radius_error_2"} <= names
    assert not [n for n in names if n.startswith("deadzone_drive")] and len(lib) == 119
    assert lib["backlash_6"].parameters == ["servo.backlash[6].width"]
    assert sorted(lib["coulomb"].parameters) == sorted(f"servo.coulomb[{i}].{d}" for i in range(1, 7)
                                                   for d in ("positive", "negative"))


@pytest.mark.parametrize("system", DIAGNOSED)
def test_every_diagnosed_system_has_its_own_library(system):
    lib = library_for_system(SYSTEMS / system)
    assert lib.source.endswith(f"systems/{system}/effects.toml") and len(lib) >= 7


def test_the_tank_libraries_are_the_former_builtin_one():
    # the numbers of a tank diagnosis stay those of the library that was Python data before:
    # the same seven effects, legs, steps and bounds (regression of the move into TOML)
    a, b = tank(), load_effects(TEMPLATES)
    # tank_measured's templates added the servos' Coulomb friction and backlash (issue 15: Coulomb is not a delay)
    assert a.effects == b.effects[:7] and a.calibrations == b.calibrations == ()
    assert b.names[7:] == ["coulomb", "backlash"]
    assert b["coulomb"].parameters == [f"servo.coulomb[{i}].{d}" for d in ("positive", "negative") for i in range(1, 7)]
    assert a.names == ["screw_lead", "lead_scale_error", "leg_length_offset", "leg_scale_error", "delay",
                       "base_joint_angle_error", "platform_joint_angle_error"]
    assert a["delay"].parameters == [f"servo.delay[{i}].time" for i in range(1, 7)] and a["delay"].step == 1e-3
    assert a["leg_scale_error"].size == 1 and a["base_joint_angle_error"].size == 6
    assert a["screw_lead"].parameters == ["fk.screw.lead"] and a["screw_lead"].bounds == (0.0, 0.05)


def test_every_template_is_a_valid_effect():
    roles = {"actuator": "servo", "mechanism": "fk"}
    templates = load_templates()
    assert {"offset", "coulomb", "backlash", "delay", "screw_lead", "platform_joint_angle_error"} <= set(templates)
    for name in templates:
        e = effect_from_spec({"template": name}, instances=roles)
        assert e.step > 0 and e.bounds[0] <= e.off <= e.bounds[1] and e.signature, name
        assert all("{" not in p for p in e.parameters), (name, e.parameters)


def test_templates_name_instances_by_role_only():
    # no instance name is baked into a template: every parameter starts with a role placeholder
    for name, t in load_templates().items():
        assert all(p.startswith(("{actuator}.", "{mechanism}.")) for p in t["parameters"]), name


def test_roles_bind_to_the_systems_instances():
    e = effect_from_spec({"template": "offset", "legs": [2]}, instances={"actuator": "axis"})
    assert e.parameters == ["axis.offset[2].force"]
    # the entry's own binding wins over the file's
    e = effect_from_spec({"template": "offset", "instances": {"actuator": "left"}}, instances=SERVO)
    assert e.parameters == ["left.offset[1].force"]
    with pytest.raises(ValueError, match=r"names the instance role \{actuator\}, which neither"):
        effect_from_spec({"template": "offset"})
    with pytest.raises(ValueError, match=r"role \{mechanism\}.*bound: actuator"):
        effect_from_spec({"template": "screw_lead"}, instances=SERVO)


def test_load_templates_returns_a_copy():
    t = load_templates()
    t["offset"]["step"] = 99.0
    assert load_templates()["offset"]["step"] == 2.0


# -- TOML schema and its errors ---------------------------------------------------------------------

def test_load_a_written_out_effect(tmp_path):
    lib = load_effects(write(tmp_path, """
[diagnosis]
position = "servo.actuator[1].position"
[[calibrate]]
parameter = "servo.axis.mass"
[[effect]]
name = "cogging"
title = "Cogging force"
unit = "N"
parameters = { "servo.cogging[1].amplitude" = 1.0 }
step = 1.0
bounds = [0.0, 50.0]
signature = "periodic in position"
"""))
    e = lib["cogging"]
    assert e.parameters == ["servo.cogging[1].amplitude"] and e.bounds == (0.0, 50.0) and e.tier == 1
    assert lib.calibrations[0].parameter == "servo.axis.mass" and lib.settings["position"].startswith("servo.")


@pytest.mark.parametrize("entry, message", [
    ('template = "coulomb"\nstepp = 1.0', "unknown key.*stepp"),
    ('template = "friction"', "unknown template 'friction'"),
    ('template = "coulomb"\nstep = 0.0', "step must be > 0, got 0.0"),
    ('template = "coulomb"\nstep = -1.0', "step must be > 0, got -1.0"),
    ('template = "coulomb"\nbounds = [5.0, 1.0]', r"lower < upper, got \[5.0, 1.0\]"),
    ('template = "coulomb"\nbounds = [1.0, 5.0]', "off value 0.0 lies outside the bounds"),
    ('template = "offset"\nlegs = [0]', "legs.*got \\[0\\]"),
    ('name = "x"\nparameters = { "nodot" = 1.0 }\nstep = 1.0\nbounds = [0.0, 1.0]', "'nodot' is not of the form"),
    ('name = "x"\nparameters = { "a.b" = 0.0 }\nstep = 1.0\nbounds = [0.0, 1.0]', "coefficient of 'a.b' is 0"),
    ('name = "x"\nparameters = { "a.b" = 1.0 }\nstep = 1.0\nbounds = [0.0, 1.0]\nper_leg = true', "per_leg"),
    ('name = "x"\nparameters = { "a.b" = 1.0 }\nbounds = [0.0, 1.0]', "'step'.*missing"),
    ('template = "coulomb"\nstep = nan', "step must be a finite number, got nan"),
])
def test_bad_entries_are_refused_with_the_bad_value(tmp_path, entry, message):
    with pytest.raises(ValueError, match=message):
        load_effects(write(tmp_path, "[[effect]]\n" + entry + "\n"))


def test_duplicate_and_dangling_names(tmp_path):
    with pytest.raises(ValueError, match="'coulomb' appear more than once"):
        load_effects(write(tmp_path, '[[effect]]\ntemplate = "coulomb"\n[[effect]]\ntemplate = "coulomb"\n'))
    with pytest.raises(ValueError, match="requires 'coulomb', which is not in the library"):
        load_effects(write(tmp_path, '[[effect]]\ntemplate = "coulomb_asymmetry"\n'))


def test_bad_calibration_and_settings(tmp_path):
    with pytest.raises(ValueError, match=r"relative_bounds of 'servo.axis.mass'.*got \[0.1, 0.5\]"):
        load_effects(write(tmp_path, '[[calibrate]]\nparameter = "servo.axis.mass"\nrelative_bounds = [0.1, 0.5]\n'
                                     '[[effect]]\ntemplate = "offset"\n'))
    with pytest.raises(ValueError, match=r"\[diagnosis\]: unknown key\(s\) speed"):
        load_effects(write(tmp_path, '[diagnosis]\nspeed = "x"\n[[effect]]\ntemplate = "offset"\n'))
    with pytest.raises(ValueError, match="no \\[\\[effect\\]\\] entries"):
        load_effects(write(tmp_path, "[diagnosis]\n"))
    with pytest.raises(ValueError, match="not valid TOML"):
        load_effects(write(tmp_path, "[[effect]\n"))
    with pytest.raises(ValueError, match="does not exist"):
        load_effects(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match=r"\[instances\] must be a table of role -> instance name"):
        load_effects(write(tmp_path, '[[effect]]\ntemplate = "offset"\n', instances="[instances]\nactuator = 3\n"))
    with pytest.raises(ValueError, match=r"names the instance role \{actuator\}"):
        load_effects(write(tmp_path, '[[effect]]\ntemplate = "offset"\n', instances=""))


def test_select_without_and_unknown_names():
    lib = emps()
    assert lib.select(["offset", "coulomb"]).names == ["coulomb", "offset"]
    assert "coulomb" not in lib.without(["coulomb", "coulomb_asymmetry"])
    with pytest.raises(KeyError, match="no effect 'stiction'"):
        lib.select(["stiction"])



def test_a_system_without_effects_file_gets_what_its_fmus_mark(tmp_path):
    lib = library_for_system(SYSTEMS / "rsps_simulator")   # no effects.toml: the marks of its FMUs
    # two servo instances mark backlash: each candidate is named by its instance, in its FMU's unit
    assert lib["servo_legs_backlash_6"].unit == "m" and lib["servo_hinges_backlash_6"].unit == "rad"
    assert lib["servo_hinges_backlash"].parameters == [f"servo_hinges.backlash[{i}].width" for i in range(1, 7)]
    with pytest.raises(ValueError, match="system 'nothing' has no effect library: write .*effects.toml"):
        library_for_system(tmp_path / "nothing")


def test_display_units_are_for_reports_only():
    e = emps()["backlash"]
    assert e.unit == "m" and e.display(2e-5) == "20 um"
    assert math.isclose(e.step, 2e-5)
