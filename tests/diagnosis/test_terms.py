"""stewartsim.diagnosis.terms: data-driven terms for what no named parameter explains.

The tank cases use stewartsim.studies.tank.hidden: a record with a periodic encoder error on one
leg and a raised base joint on another (no FMU parameter expresses either), magnitudes and legs
drawn from a seed. The named step is off there (max_effects = 0: the library holds neither), so
the data-driven step sees the whole residual; one record serves all the tank tests of a seed.
The fast tests check the sparse fit on a toy line; the sweep over seeds is slow.
"""

import math

from pathlib import Path

import numpy as np
import pytest

from stewartsim.diagnosis.config import DiagnosisConfig
from stewartsim.diagnosis.diagnose import diagnose
from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec
from stewartsim.diagnosis.terms import TermsConfig, measurement_basis, play, sparse_fit

POSE = ("x", "y", "z", "roll", "pitch", "yaw")


class Line:
    """A toy model y = u + offset (a position in m) on 2000 samples."""

    outputs = ("m.y",)

    def __init__(self, u):
        self.u, self.n = u, u.size

    def supports(self, p):
        return p == "m.offset"

    def nominal(self, p):
        return 0.0

    def simulate(self, overrides, stop=None):
        return {"m.y": (self.u + overrides.get("m.offset", 0.0))[:stop]}


def _line_record(period, amplitude, seed=0, n=4000):
    rng = np.random.default_rng(seed)
    t = 1e-3 * np.arange(n)
    u = 0.05 * np.sin(2 * np.pi * 0.7 * t) + 0.02 * np.sin(2 * np.pi * 1.9 * t)
    y = u + amplitude * np.sin(2 * np.pi * u / period + 1.0) + rng.normal(0.0, 2e-7, n)
    lib = EffectLibrary((effect_from_spec({"name": "offset", "parameters": {"m.offset": 1.0}, "step": 1e-4,
                                           "bounds": [-0.01, 0.01], "unit": "m"}),))
    return Line(u), {"m.y": y}, lib, t


def test_play_operator_holds_within_its_width():
    x = np.concatenate([np.linspace(0, 1, 11), np.linspace(1, 0.7, 4)])
    y = play(x, 0.4)
    assert np.allclose(y[:11], np.maximum(x[:11] - 0.2, 0.0))
    assert np.allclose(y[11:], 0.8)  # turned back by 0.3 < 0.4: the output holds


def test_sparse_fit_picks_the_true_columns_and_no_more():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(600, 40))
    y = 2.0 * X[:, 3] - 1.5 * X[:, 17] + rng.normal(0, 0.05, 600)
    sup, coef, sse = sparse_fit(X, y, slice(0, 300), slice(300, 450), max_basis=6)
    assert sorted(sup.tolist()) == [3, 17]
    assert np.allclose(sorted(coef), [-1.5, 2.0], atol=0.02)


def test_the_pitch_grid_brackets_a_period():
    x = 0.05 * np.sin(np.linspace(0, 20, 5000))
    names, X, meta = measurement_basis(x, 1e-3, TermsConfig())
    pitches = sorted({m[1] for m in meta if m[0] == "periodic"})
    assert pitches[0] <= 0.005 <= pitches[-1]
    assert max(b / a for a, b in zip(pitches, pitches[1:])) < 1.021


@pytest.mark.parametrize("period, amplitude", [(0.007, 20e-6), (0.013, 8e-6)])
def test_a_periodic_reading_error_is_described_in_words(period, amplitude):
    sim, y, lib, t = _line_record(period, amplitude)
    d = diagnose(sim, y, lib, time=t, units={"m.y": "m"})
    assert d.terms is not None and d.terms.ran, d.terms
    term = d.terms.terms[0]
    assert term.location == "measurement" and term.target == "m.y"
    assert abs(term.period - period) <= 0.01 * period
    assert abs(term.amplitude - amplitude) <= 0.05 * amplitude
    assert "periodic error of period" in term.text and "not a named physical parameter" in term.text
    assert term.after["m.y"] < 0.2 * term.before["m.y"]
    assert "terms" in d.to_dict() and d.to_dict()["terms"]["terms"][0]["period"] == term.period


def test_a_clean_toy_record_adds_no_term():
    sim, y, lib, t = _line_record(0.01, 0.0)
    d = diagnose(sim, y, lib, time=t, units={"m.y": "m"})
    assert not d.terms.terms and not d.unexplained


# -- tank: the done-when line ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def tank_case(request):
    """One hidden-effect record (seed 3) and its diagnosis with the named step off."""
    request.getfixturevalue("require_fmus")("Trajectory", "InverseKinematics", "CouplingCompensator",
                                            "MotionController", "ActuatorServo", "ForwardKinematics")
    return _tank(seed=3)


@pytest.fixture(scope="module")
def require_fmus():  # module scope for the shared record (tests/conftest.py's is per test)
    from tests.conftest import fmu_file

    def check(*names, fmi_version=2):
        return [fmu_file(n, fmi_version) for n in names]
    return check


def _tank(seed, duration=3.0, **hidden):
    from stewartsim.diagnosis.effects import load_effects
    from stewartsim.diagnosis.simulator import FmuSimulator
    from stewartsim.paths import SYSTEMS
    from stewartsim.studies.tank.hidden import hidden_record
    from stewartsim.studies.tank.synthetic import MULTI_AXIS, TANK_CHANNELS

    rig = SYSTEMS / "tank_measured"
    rec = hidden_record(seed=seed, duration=duration, excitation=MULTI_AXIS, **hidden)
    outputs = [c.variable for c in TANK_CHANNELS["outputs"]]
    ins = rec.input_values()
    sim = FmuSimulator(rig, ins, outputs, time=rec.time)
    units = {c.variable: "m" if c.unit == "mm" else "rad" for c in TANK_CHANNELS["outputs"]}
    # the narrowed library (tank_templates.toml): its per-leg length offset is the path the terms run
    # along, and it has no joint height, which the marked library now names as an FMU parameter
    lib = load_effects(Path(__file__).with_name("tank_templates.toml"))
    d = diagnose(sim, rec.measured(), lib, time=rec.time, config=DiagnosisConfig(max_effects=0),
                 inputs={k: v for k, v in ins.items() if k.startswith("ik.pose.")}, units=units, workers=2)
    return rec, d


def _check_periodic(rec, d):
    leg, period, amplitude, _ = rec.truth["periodic_encoder_error"]
    s = f"servo.actuator[{leg}].position"
    found = [t for t in d.terms.terms if t.location == "measurement" and t.target == s]
    assert found, [t.text for t in d.terms.terms]
    t = found[0]
    assert abs(t.period - period) <= 0.10 * period, (t.period, period)
    assert abs(t.amplitude - amplitude) <= 0.10 * amplitude, (t.amplitude, amplitude)
    assert f"`{s}` reads a periodic error of period" in t.text and "screw pitch or encoder error" in t.text
    assert "not a named physical parameter" in t.text
    assert t.after[s] < 0.3 * t.before[s], (t.before, t.after)


def _check_geometric(rec, d):
    leg, dh = rec.truth["base_joint_height"]
    found = [t for t in d.terms.terms if t.location == "path"]
    assert len(found) == 1, [t.text for t in d.terms.terms]
    t = found[0]
    assert t.target.endswith(f"[leg {leg}]"), t.target
    assert f"leg {leg} is longer than the model says" in t.text and "geometric error" in t.text
    pose = [s for s in t.signals if s.startswith("fk.pose.")]
    assert len(pose) == 6
    # the tracker's error is cut well below its size before, on the test part
    before = math.sqrt(sum(t.before[s] ** 2 / d.noise[s] ** 2 for s in pose))
    after = math.sqrt(sum(t.after[s] ** 2 / d.noise[s] ** 2 for s in pose))
    assert after < 0.2 * before, (t.before, t.after)
    # the mean leg error has the height error's sign and about its size times the leg's slope (0.8-1)
    value, unit = t.text.split("by a mean ")[1].split(" ")[:2]
    mean = float(value) * {"mm,": 1e-3, "um,": 1e-6}[unit]
    assert 0.6 * abs(dh) < abs(mean) < 1.1 * abs(dh) and np.sign(mean) == np.sign(dh), (mean, dh)


def test_tank_periodic_encoder_error_is_described(tank_case):
    _check_periodic(*tank_case)


def test_tank_base_joint_height_error_is_described(tank_case):
    rec, d = tank_case
    _check_geometric(rec, d)
    assert len(d.terms.terms) == 2, [t.text for t in d.terms.terms]


def test_clean_tank_record_adds_no_term(require_fmus):
    rec, d = _tank(seed=5, duration=2.0, periodic=False, geometric=False)
    assert not d.unexplained and not d.terms.terms, [t.text for t in d.terms.terms]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_tank_hidden_effects_over_seeds(seed, require_fmus):
    rec, d = _tank(seed=seed, duration=4.0)
    _check_periodic(rec, d)
    _check_geometric(rec, d)


def test_terms_table_of_an_effects_file_is_read_and_checked(tmp_path):
    """[terms] in effects.toml sets the data-driven step; a bad key or value is refused by name."""
    from stewartsim.diagnosis.effects import load_effects
    from stewartsim.diagnosis.config import terms_config
    from stewartsim.diagnosis.terms import TermsConfig
    from stewartsim.errors import InputError

    base = '[[effect]]\nname = "o"\nparameters = { "m.o" = 1.0 }\nstep = 0.1\nbounds = [-1.0, 1.0]\n'
    f = tmp_path / "effects.toml"
    f.write_text(base + "[terms]\nmax_terms = 0\npitch_range = [0.02, 0.2]\nplay_widths = [0.01]\n")
    lib = load_effects(f)
    cfg = terms_config(lib.settings["terms"])
    assert (cfg.max_terms, cfg.pitch_range, cfg.play_widths) == (0, (0.02, 0.2), (0.01,))
    assert cfg.max_basis == TermsConfig().max_basis  # the rest at the defaults
    for bad, word in [("max_terms = 1.5", "max_terms"), ("pitch_ratio = 0.9", "pitch_ratio"),
                      ("pitch_range = [0.3, 0.1]", "pitch_range"), ("pitches = 3", "pitches")]:
        f.write_text(base + "[terms]\n" + bad + "\n")
        with pytest.raises(InputError, match=word):
            load_effects(f)


def test_terms_table_reaches_the_diagnosis():
    """max_terms = 0 in the library's [terms] turns the data-driven step off (no term is tried)."""
    from stewartsim.diagnosis.diagnose import diagnose
    from stewartsim.diagnosis.effects import EffectLibrary, effect_from_spec

    class Line:  # y = offset + a periodic error no effect explains
        outputs, n = ("m.y",), 400

        def __init__(self):
            self.x = np.linspace(0.0, 1.0, self.n)

        def supports(self, p):
            return p == "m.o"

        def nominal(self, p):
            return 0.0

        def simulate(self, overrides, stop=None):
            return {"m.y": self.x + overrides.get("m.o", 0.0)}

    t = 0.01 * np.arange(400)
    x = np.linspace(0.0, 1.0, 400)
    rng = np.random.default_rng(3)
    y = x + 0.02 * np.sin(2 * np.pi * x / 0.1) + 1e-4 * rng.normal(size=400)
    lib = EffectLibrary((effect_from_spec({"name": "o", "parameters": {"m.o": 1.0}, "step": 0.01,
                                           "bounds": [-1.0, 1.0]}),), settings={"terms": {"max_terms": 0}})
    off = diagnose(Line(), {"m.y": y}, lib, time=t)
    on = diagnose(Line(), {"m.y": y}, EffectLibrary(lib.effects, settings={}), time=t)
    assert not off.terms.terms
    assert on.terms.terms, "the periodic error should give a term when the step is on"
