"""Outsider-style sweep: records with random magnitudes and seeds, each effect alone and in pairs.

Not tuned to fixed cases: every run draws its magnitudes, legs and noise seeds from a master
seed, which is random unless ``STEWARTSIM_SWEEP_SEED`` fixes it (a failure prints the seed
to reproduce it).

* EMPS (the numpy reference model, seconds a case): an effect counts as found when the
  diagnosis names exactly the hidden effects, each within 10 %; a clean record adds nothing.
* The tank (through the FMUs): the library is every effect its FMUs mark
  (systems/tank_measured/effects.toml, ``[candidates] marked = true``), and so are the
  hidden effects: every kind of mark alone (the candidate moving every leg or one leg, drawn)
  and as many random pairs of kinds, with magnitudes from
  :func:`stewartsim.diagnosis.synthetic.draw_magnitude` (3 to 10 times the step the mark
  declares, the same rule for every effect). The check is :func:`found_marked`: named within
  10 %, or a named effect the report says this record cannot tell from the hidden one; an
  effect the record does not show (below :data:`VISIBLE` noise floors) must not be named
  as something else.

CI runs a random EMPS single, pair and clean record, and the same for the tank; the full
sweeps are marked slow (`make test-slow`, or ``STEWARTSIM_SWEEP_SEED=<seed> .venv/bin/python
-m pytest -m slow tests/diagnosis/test_generator_sweep.py -s`` to print each case).
"""

import itertools
import os
import secrets
import zlib

import numpy as np
import pytest

from stewartsim.diagnosis.diagnose import diagnose
from stewartsim.diagnosis.effects import EffectLibrary, library_for_system
from stewartsim.diagnosis.synthetic import draw_case, effect_kinds, visibility
from stewartsim.errors import InputError
from stewartsim.paths import SYSTEMS
from stewartsim.studies.emps.diagnosis import EmpsNumpySimulator
from stewartsim.studies.emps.synthetic import EMPS_NOMINAL, emps_record

MASTER = int(os.environ.get("STEWARTSIM_SWEEP_SEED", secrets.randbits(32)))
EMPS_LIB = library_for_system(SYSTEMS / "emps")
EMPS_KNOWN = EffectLibrary(EMPS_LIB.effects, (), EMPS_LIB.settings, EMPS_LIB.source)
TANK = SYSTEMS / "tank_measured"


def rng_for(*key) -> np.random.Generator:
    """A generator of its own per case, from the master seed and the case's key."""
    return np.random.default_rng([MASTER, *[zlib.crc32(str(k).encode()) for k in key]])


def signed(rng, lo, hi):
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi))


#: EMPS effect -> random magnitude (SI); the delay has a 1 ms resolution: whole ms
EMPS_DRAW = {"offset": lambda r: signed(r, 3.0, 10.0), "coulomb": lambda r: float(r.uniform(10.0, 40.0)),
             "viscous_asymmetry": lambda r: signed(r, 40.0, 100.0), "delay": lambda r: 1e-3 * int(r.integers(2, 5)),
             "gain_error": lambda r: signed(r, 0.05, 0.15)}


def found(d, expected, tol=0.10) -> str:
    """"" when `d` names exactly `expected` within `tol`, else what went wrong."""
    if sorted(d.effects) != sorted(expected):
        return f"named {d.effects}, hidden {sorted(expected)} ({d.stop_reason})"
    for name, value in expected.items():
        est, val = np.atleast_1d(d.estimate(name)), np.atleast_1d(value)
        if not np.all(np.abs(est - val) <= tol * np.max(np.abs(val))):
            return f"{name}: {est.tolist()} for {val.tolist()}"
    return ""


def emps_case(effects, seed):
    rec = emps_record(effects, duration=8.0, seed=seed)
    qg = rec.input_values()["controller.setpoint[1]"]
    sim = EmpsNumpySimulator(qg, EMPS_NOMINAL, q0=float(qg[0]))
    return diagnose(sim, rec.measured(), EMPS_KNOWN, time=rec.time, inputs={"qg": qg})


def draw(table, names, key):
    rng = rng_for(*key)
    return {n: table[n](rng) for n in names}, int(rng.integers(0, 2 ** 31))


EMPS_NAMES = list(EMPS_DRAW)
EMPS_CASES = [(n,) for n in EMPS_NAMES] + list(itertools.combinations(EMPS_NAMES, 2))


def test_ci_subset_random_emps_effect_alone_pair_and_clean():
    """Three draws: one effect alone, one pair and a clean record (the names drawn too)."""
    rng = rng_for("ci")
    single = (EMPS_NAMES[int(rng.integers(len(EMPS_NAMES)))],)
    pair = EMPS_CASES[len(EMPS_NAMES) + int(rng.integers(len(EMPS_CASES) - len(EMPS_NAMES)))]
    failures = []
    for names in (single, pair):
        effects, seed = draw(EMPS_DRAW, names, ("ci", names))
        why = found(emps_case(effects, seed), effects)
        if why:
            failures.append(f"{effects} seed {seed}: {why}")
    d = emps_case({}, int(rng.integers(0, 2 ** 31)))
    if d.effects:
        failures.append(f"clean record: added {d.effects}")
    assert not failures, f"STEWARTSIM_SWEEP_SEED={MASTER}: " + "; ".join(failures)


@pytest.mark.slow
@pytest.mark.parametrize("names", EMPS_CASES, ids="+".join)
def test_sweep_emps_every_effect_and_pair(names):
    effects, seed = draw(EMPS_DRAW, names, ("emps", names))
    why = found(emps_case(effects, seed), effects)
    assert not why, f"STEWARTSIM_SWEEP_SEED={MASTER}: {effects} seed {seed}: {why}"


# ---- the tank: every effect its FMUs mark (systems/tank_measured/effects.toml) -------------

#: a hidden effect that moves no recorded signal by this many noise floors (RMS) is not in the record
VISIBLE = 3.0


def tank_library():
    try:
        return library_for_system(TANK)
    except InputError as exc:  # FMUs not built: the parametrisation below still collects
        return exc


TANK_LIB = tank_library()
TANK_KINDS = list(effect_kinds(TANK_LIB)) if not isinstance(TANK_LIB, Exception) else ["(no library)"]
_pairs = list(itertools.combinations(TANK_KINDS, 2))
_order = rng_for("tank-pairs").permutation(len(_pairs))
#: as many random pairs of kinds as there are kinds (a new draw for every master seed)
TANK_PAIRS = [_pairs[k] for k in _order[:len(TANK_KINDS)]]
def tank_case(hidden, seed, library):
    from stewartsim.diagnosis.simulator import FmuSimulator
    from stewartsim.studies.tank.synthetic import MULTI_AXIS, TANK_CHANNELS, tank_record

    rec = tank_record(hidden, duration=6.0, seed=seed, excitation=MULTI_AXIS, library=library)
    outputs = [c.variable for c in TANK_CHANNELS["outputs"]]
    outputs += [s for e in library for s in e.signals if s not in outputs]  # what a staircase effect rounds
    sim = FmuSimulator(TANK, rec.input_values(), outputs, time=rec.time, reuse=True)
    d = diagnose(sim, rec.measured(), library, time=rec.time, inputs={"yaw": rec.input_values()["ik.pose.yaw"]},
                 workers=2)
    return rec, d


def look_alikes(d) -> set[frozenset]:
    """The pairs the diagnosis says the record cannot tell apart."""
    out = set()
    for note in d.notes:
        words = note.split(" cannot be told apart on this record")
        if len(words) > 1 and " and " in words[0]:
            a, b = words[0].split(" and ", 1)
            out.add(frozenset((a.strip(), b.strip())))
    return out


def found_marked(d, hidden, visibility, tol=0.10) -> str:
    """"" when the diagnosis accounts for `hidden`, else what went wrong.

    A hidden effect is accounted for when it is named within `tol`, or when a named effect is
    one the report says this record cannot tell it from (then the magnitude is in the other
    effect's units and only the fit is checked: the residual at its noise floor, nothing left
    unexplained). Two hidden effects the record cannot tell apart, named as one of them, are
    accounted for the same way (the named one carries both). Nothing else may be named. A hidden effect below :data:`VISIBLE` noise floors is not in the record: then only
    naming something else fails.
    """
    named, alike = set(d.effects), look_alikes(d)
    if visibility < VISIBLE:
        extra = named - set(hidden)
        return f"named {sorted(extra)} for an effect the record does not show" if extra else ""
    stand_in = {h: [n for n in named if frozenset((h, n)) in alike] for h in hidden}
    missing = [h for h in hidden if h not in named and not stand_in[h]]
    extra = [n for n in named if n not in hidden and not any(n in v for v in stand_in.values())]
    if missing or extra:
        return f"named {sorted(named)}, hidden {sorted(hidden)} ({d.stop_reason})"
    for h, value in hidden.items():
        # a named hidden effect that also stands in for another hidden one carries both: its own
        # magnitude cannot be checked, only that the model explains the record
        absorbs = any(h in v for k, v in stand_in.items() if k != h and k not in named)
        if h in named and not absorbs:
            est = float(np.atleast_1d(d.estimate(h))[0])
            if abs(est - value) > tol * abs(value):
                return f"{h}: {est:.6g} for {value:.6g}"
    if any(h not in named for h in hidden) and d.unexplained:
        return f"named a look-alike, but left {[u.signal for u in d.unexplained]} unexplained"
    if any(h not in named for h in hidden) and "noise floor" not in d.stop_reason:
        return f"named a look-alike, but the residual is not at its noise floor ({d.stop_reason})"
    return ""


@pytest.fixture(scope="module")
def clean_command():
    """The noise-free record without effects, for each case's visibility."""
    from stewartsim.studies.tank.synthetic import MULTI_AXIS, tank_record

    return tank_record({}, duration=6.0, seed=0, noise=False, excitation=MULTI_AXIS, library=TANK_LIB).clean


def tank_marked_case(kinds, key, clean):
    if isinstance(TANK_LIB, Exception):
        pytest.fail(f"no tank library: {TANK_LIB}")
    rng = rng_for("tank", *key)
    hidden = draw_case(TANK_LIB, kinds, rng)
    rec, d = tank_case(hidden, int(rng.integers(0, 2 ** 31)), TANK_LIB)
    vis = visibility(rec, clean)
    why = found_marked(d, hidden, vis)
    print(f"sweep {'+'.join(kinds)}: hidden {hidden}, visibility {vis:.3g}, named "
          f"{ {n: d.estimate(n) for n in d.effects} } -> {'ok' if not why else why}")
    return why, hidden


def test_ci_subset_random_tank_marked_effect_alone_pair_and_clean(require_fmus, clean_command):
    """A random kind alone, a random pair and a clean record, the whole marked library offered."""
    require_fmus("InverseKinematics", "CouplingCompensator", "MotionController", "ActuatorServo", "ForwardKinematics")
    rng = rng_for("tank-ci")
    single = (TANK_KINDS[int(rng.integers(len(TANK_KINDS)))],)
    # two joint position errors (on different legs they can trade places: the sweep's known misses,
    # NOTES.md) run in the slow sweep only, so that CI does not fail on them one run in ten
    pairs = [p for p in TANK_PAIRS if not all(k.startswith(("base_joint_", "platform_joint_")) for k in p)]
    pair = pairs[int(rng.integers(len(pairs)))]
    failures = []
    for kinds in (single, pair):
        why, hidden = tank_marked_case(kinds, ("ci",) + kinds, clean_command)
        if why:
            failures.append(f"{hidden}: {why}")
    _, d = tank_case({}, int(rng.integers(0, 2 ** 31)), TANK_LIB)
    if d.effects:
        failures.append(f"clean record: added {d.effects}")
    assert not failures, f"STEWARTSIM_SWEEP_SEED={MASTER}: " + "; ".join(failures)


@pytest.mark.slow
@pytest.mark.parametrize("kinds", [(k,) for k in TANK_KINDS] + TANK_PAIRS, ids="+".join)
def test_sweep_tank_every_marked_effect_alone_and_random_pairs(kinds, require_fmus, clean_command):
    require_fmus("InverseKinematics", "CouplingCompensator", "MotionController", "ActuatorServo", "ForwardKinematics")
    why, hidden = tank_marked_case(kinds, kinds, clean_command)
    assert not why, f"STEWARTSIM_SWEEP_SEED={MASTER}: {hidden}: {why}"


@pytest.mark.slow
def test_sweep_tank_clean_record_adds_nothing(require_fmus):
    require_fmus("InverseKinematics", "CouplingCompensator", "MotionController", "ActuatorServo", "ForwardKinematics")
    _, d = tank_case({}, int(rng_for("tank-clean").integers(0, 2 ** 31)), TANK_LIB)
    assert d.effects == [], f"STEWARTSIM_SWEEP_SEED={MASTER}: clean record: added {d.effects}"


class _Named:
    """A stand-in for a Diagnosis: what the sweep's check reads."""

    def __init__(self, estimates, notes=(), stop="the residual is at its noise floor", unexplained=()):
        self.effects, self._est = list(estimates), dict(estimates)
        self.notes, self.stop_reason, self.unexplained = list(notes), stop, list(unexplained)

    def estimate(self, name):
        return (self._est[name],)


def test_found_marked_counts_only_what_the_report_backs():
    """The check names misses: a wrong magnitude, an extra effect, a look-alike the report does not
    pair with the hidden one, or one that leaves the residual above its floor."""
    tied = ["a and b cannot be told apart on this record: both pass"]
    assert found_marked(_Named({"a": 1.05}), {"a": 1.0}, 10.0) == ""
    assert "a:" in found_marked(_Named({"a": 1.2}), {"a": 1.0}, 10.0)
    assert "named" in found_marked(_Named({"a": 1.0, "c": 0.1}), {"a": 1.0}, 10.0)
    assert found_marked(_Named({"b": 3.0}, tied), {"a": 1.0}, 10.0) == ""        # a stand-in the report names
    assert "named" in found_marked(_Named({"b": 3.0}), {"a": 1.0}, 10.0)       # ... and one it does not
    assert "noise floor" in found_marked(_Named({"b": 3.0}, tied, stop="nothing more helps"), {"a": 1.0}, 10.0)
    assert found_marked(_Named({"a": 2.0}, tied), {"a": 1.0, "b": 1.0}, 10.0) == ""  # the pair, named as one
    assert found_marked(_Named({}), {"a": 1.0}, 1.0) == ""                    # below the record's floor
    assert "does not show" in found_marked(_Named({"c": 1.0}), {"a": 1.0}, 1.0)
