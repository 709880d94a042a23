"""Tests of stewartsim.diagnosis.synthetic: sensor noise, effect checks, and records written like measurements."""

import numpy as np
import pytest

from stewartsim.data.measurements import UNITS, load_mapped
from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec, library_for_system
from stewartsim.diagnosis.synthetic import Channel, SensorNoise, check_effects, generate, reference_ripple
from stewartsim.paths import SYSTEMS


def test_sensor_noise_quantises_to_its_resolution_and_has_its_sigma():
    rng = np.random.default_rng(0)
    y = SensorNoise(sigma=2e-8, resolution=5e-8).apply(np.linspace(0.0, 1e-3, 20001), rng)
    steps = np.round(y / 5e-8)
    assert np.allclose(y, steps * 5e-8, rtol=0, atol=1e-15)
    err = y - np.linspace(0.0, 1e-3, 20001)
    # white 2e-8, then quantisation: no more than the two independent (2.47e-8), more than the noise alone
    assert 2e-8 < np.std(err) < np.hypot(2e-8, 5e-8 / np.sqrt(12))
    with pytest.raises(ValueError, match="sigma must be finite and >= 0, got -1"):
        SensorNoise(sigma=-1)


class Line:
    """y = (1 + gain) u + offset on a 1 kHz grid: the smallest simulator generate() can drive."""

    outputs = ("m.y",)

    def __init__(self, u):
        self.u, self.n = np.asarray(u), len(u)

    def supports(self, p):
        return p in ("m.offset", "m.gain")

    def nominal(self, p):
        return {"m.offset": 0.0, "m.gain": 0.0}[p]

    def simulate(self, overrides, stop=None):
        return {"m.y": ((1 + overrides.get("m.gain", 0.0)) * self.u + overrides.get("m.offset", 0.0))[:stop]}


LINE = EffectLibrary(tuple(effect_from_spec({"name": n, "parameters": {f"m.{n}": 1.0}, "step": 0.1,
                                             "bounds": [-1.0, 1.0]}) for n in ("offset", "gain")))


def test_generate_records_the_truth_with_noise_in_the_files_units(tmp_path):
    t = 1e-3 * np.arange(2000)
    u = np.sin(2 * np.pi * t)
    out = Channel("y", "m.y", "mm", SensorNoise(sigma=1e-4, resolution=1e-5))
    rec = generate(lambda inp: Line(inp["m.u"]), LINE, {"gain": 0.1}, time=t, inputs={"m.u": u},
                   input_channels=[Channel("u", "m.u", "1")], output_channels=[out], seed=4)
    assert rec.truth == {"gain": (0.1,)} and rec.overrides == {"m.gain": pytest.approx(0.1)}
    y = rec.measured()["m.y"]
    assert np.std(y - 1.1 * u) == pytest.approx(1e-4, rel=0.1)            # the sensor's noise, in SI
    assert rec.columns["y"] == pytest.approx(y * 1e3)                      # the file holds mm
    csv, mp = rec.write(tmp_path, "line")
    assert csv.read_text().splitlines()[1] == "t [s],u,y [mm]"          # "u [1]" would read as an index
    assert "gain = [0.1]" in mp.read_text().splitlines()[1]               # the truth, as a comment only
    meas, smap = load_mapped(csv, mp)
    assert [b.variable for b in smap.inputs] == ["m.u"] and meas["y"] == pytest.approx(y, abs=1e-9)


def test_a_disturbance_moves_the_run_but_not_the_logged_input():
    t = 1e-3 * np.arange(1000)
    rec = generate(lambda inp: Line(inp["m.u"]), LINE, {}, time=t, inputs={"m.u": np.zeros(t.size)},
                   input_channels=[Channel("u", "m.u", "1")], output_channels=[Channel("y", "m.y", "1")],
                   disturbance=reference_ripple(0.5, 7.0))
    assert np.all(rec.columns["u"] == 0.0) and np.max(rec.columns["y"]) == pytest.approx(0.5, abs=1e-3)
    assert "plus a disturbance outside the library" in rec.description


def test_bad_effects_are_named():
    lib = library_for_system(SYSTEMS / "emps")
    with pytest.raises(ValueError, match="effect 'stiction' is not in the library"):
        check_effects({"stiction": 1.0}, lib)
    with pytest.raises(ValueError, match="'coulomb': magnitude -1.0 must be finite and within the bounds"):
        check_effects({"coulomb": -1.0}, lib)
    with pytest.raises(ValueError, match="'coulomb' has 1 component.*got 2"):
        check_effects({"coulomb": [1.0, 2.0]}, lib)
    assert check_effects({"coulomb": 20}, lib) == {"coulomb": (20.0,)}


def test_units_of_a_channel_are_known_units():
    assert Channel("y", "m.y", "mm").unit in UNITS


class _Driven:
    """y = u + d, with d the additive input m.disturbance[1].u (0 when not driven)."""

    outputs = ("m.y",)

    def __init__(self, inputs):
        self.inputs, self.n = inputs, len(inputs["m.u"])

    def supports(self, p):
        return False

    def simulate(self, overrides, stop=None):
        return {"m.y": (self.inputs["m.u"] + self.inputs.get("m.disturbance[1].u", 0.0))[:stop]}


def test_an_excitation_enters_the_run_and_the_file_but_not_the_map(tmp_path):
    from stewartsim.diagnosis.synthetic import Excitation, random_multisine

    t = 1e-3 * np.arange(3000)
    aux = random_multisine(t, 0.2, (1.0, 30.0), seed=2)
    assert np.sqrt(np.mean(aux ** 2)) == pytest.approx(0.2)
    ex = Excitation("aux", "mm", aux, "m.disturbance[1].u", gain=2.5, lag=3e-3)
    rec = generate(_Driven, LINE, {}, time=t, inputs={"m.u": np.zeros(t.size)},
                   input_channels=[Channel("u", "m.u", "1")], output_channels=[Channel("y", "m.y", "1")],
                   noise=False, excitations=[ex])
    # the run saw 2.5 aux(t - 3 ms); the file holds aux in mm (1000 x its SI value)
    assert rec.clean["m.y"][100:] == pytest.approx(2.5 * aux[97:-3], abs=1e-12)
    assert rec.columns["aux"] == pytest.approx(1e3 * aux)
    csv, mp = rec.write(tmp_path, "driven")
    assert csv.read_text().splitlines()[1] == "t [s],u,y,aux [mm]"
    text = mp.read_text()
    assert '"aux"' not in text and "column aux -> m.disturbance[1].u: gain 2.5, lag 0.003 s" in text
    meas, smap = load_mapped(csv, mp)
    assert meas["aux"] == pytest.approx(aux, abs=1e-12) and "aux" not in smap.columns
