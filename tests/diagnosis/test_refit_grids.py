"""The final refit with the whole-period grids free (stewartsim.diagnosis.diagnose._refit_grids).

Found by the sweep (STEWARTSIM_SWEEP_SEED=2885288318, the EMPS CI subset): a 4 ms delay beside
10.3 N of Coulomb friction. The delay went in first, at 3 ms (it made up for the friction
still missing), and was held while the friction was fitted, which then came out at 8.07 N.
"""

import pytest

from stewartsim.diagnosis.diagnose import diagnose
from stewartsim.diagnosis.effects import EffectLibrary, library_for_system
from stewartsim.paths import SYSTEMS
from stewartsim.studies.emps.diagnosis import EmpsNumpySimulator
from stewartsim.studies.emps.synthetic import EMPS_NOMINAL, emps_record

LIB = library_for_system(SYSTEMS / "emps")
KNOWN = EffectLibrary(LIB.effects, (), LIB.settings, LIB.source)


HIDDEN = {"coulomb": 10.27111159921811, "delay": 0.004}


@pytest.fixture(scope="module")
def d():
    rec = emps_record(HIDDEN, duration=8.0, seed=830649522)
    qg = rec.input_values()["controller.setpoint[1]"]
    return diagnose(EmpsNumpySimulator(qg, EMPS_NOMINAL, q0=float(qg[0])), rec.measured(), KNOWN, time=rec.time,
                    inputs={"qg": qg})


def test_a_delay_fitted_first_is_refitted_beside_the_friction_after_it(d):
    assert sorted(d.effects) == ["coulomb", "delay"]
    # the delay went in first, at a value the refit moves
    first = next(st for st in d.steps if st.kind == "effect")
    assert first.effect == "delay" and first.estimate[0] != pytest.approx(0.004)
    assert d.steps[-1].kind == "refit" and "delay" in d.steps[-1].reason
    assert d.estimate("delay")[0] == pytest.approx(0.004)
    assert d.estimate("coulomb")[0] == pytest.approx(HIDDEN["coulomb"], rel=0.02)
    assert d.final.train["servo.actuator[1].position"].rmse < first.train["servo.actuator[1].position"].rmse


def test_the_refit_step_is_in_the_report(d, tmp_path):
    from stewartsim.diagnosis.report import write_report

    write_report(d, tmp_path)
    text = (tmp_path / "diagnosis.md").read_text()
    assert "= every effect refitted, the whole-period grids searched together" in text
    assert "delay 3 ms -> 4 ms" in text
