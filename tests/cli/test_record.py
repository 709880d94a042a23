"""Tests of stewartsim record (stewartsim.cli.record): a synthetic record and its MAP with hidden
effects chosen on the command line, the same as the project's generators give, with the truth in
the MAP's comment only, and bad input refused with status 2 naming the value."""

import re

import numpy as np
import pytest

from stewartsim.cli import main
from stewartsim.data.measurements import load_map
from stewartsim.studies.emps.synthetic import emps_record
from stewartsim.studies.tank.synthetic import MULTI_AXIS, TANK_CHANNELS, tank_record


def _data(path):
    """Header cells and the numbers of a CSV that SyntheticRecord.write wrote."""
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    return lines[0].split(","), np.loadtxt(lines[1:], delimiter=",", ndmin=2)


@pytest.fixture(scope="module")
def tank(tmp_path_factory):
    """`stewartsim record tank` for 2 s, backlash 0.2 mm on leg 3, multi-axis, seed 3; and the
    generator's own record with the same arguments written beside it."""
    folder = tmp_path_factory.mktemp("record")
    code = main(["record", "tank", "--effect", "backlash_3=2e-4", "--duration", "2", "--seed", "3",
                 "--multi-axis", "--output", str(folder / "cli")])
    assert code == 0
    direct = tank_record({"backlash_3": 2e-4}, duration=2.0, seed=3, excitation=MULTI_AXIS)
    direct.write(folder / "direct", "record")
    return folder


def test_the_tank_record_has_the_rig_columns_and_rows(tank):
    header, data = _data(tank / "cli" / "record.csv")
    channels = TANK_CHANNELS["inputs"] + TANK_CHANNELS["outputs"]
    assert header == ["t [s]"] + [f"{c.column} [{c.unit}]" for c in channels]
    assert data.shape == (2000, 1 + len(channels))
    assert np.allclose(np.diff(data[:, 0]), 1e-3)


def test_the_map_parses_and_binds_every_column(tank):
    m = load_map(tank / "cli" / "record.map.toml")
    assert {b.variable for b in m.outputs} == {c.variable for c in TANK_CHANNELS["outputs"]}
    assert {b.variable for b in m.inputs} == {v for c in TANK_CHANNELS["inputs"] for v in (c.variable, *c.drives)}
    assert m.time_column == "t" and m.time_unit == "s"


def test_the_truth_is_in_the_map_comment_only(tank):
    text = (tank / "cli" / "record.map.toml").read_text()
    comments = [line for line in text.splitlines() if line.startswith("#")]
    assert any("backlash_3 = [0.0002]" in line for line in comments), comments
    assert "backlash" not in "\n".join(line for line in text.splitlines() if not line.startswith("#"))
    # the CSV names no effect anywhere, and its comment line no magnitude
    csv = (tank / "cli" / "record.csv").read_text()
    assert "backlash" not in csv
    note = "\n".join(line for line in csv.splitlines() if line.startswith("#"))
    assert "seed 3" in note and "0.0002" not in note and "2e-4" not in note, note


def test_the_record_is_the_generators_bit_for_bit(tank):
    h_cli, cli = _data(tank / "cli" / "record.csv")
    h_direct, direct = _data(tank / "direct" / "record.csv")
    assert h_cli == h_direct
    for k, name in enumerate(h_cli):
        assert np.array_equal(cli[:, k], direct[:, k]), name
    # and it differs from a clean record where the backlash acts: the effect was switched on
    clean = tank_record({}, duration=2.0, seed=3, excitation=MULTI_AXIS)
    enc3 = h_cli.index("enc3 [mm]")
    assert np.max(np.abs(cli[:, enc3] - clean.columns["enc3"])) > 0.05  # mm, a quarter of the play


def test_the_emps_record_is_the_generators_and_names_the_next_command(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["record", "emps", "--effect", "coulomb=20", "--effect", "delay=0.002", "--duration", "2",
                 "--seed", "5", "--output", "out", "--name", "emps_c20"]) == 0
    out = capsys.readouterr().out
    assert "stewartsim diagnose emps out/emps_c20.csv --map out/emps_c20.map.toml" in out
    rec = emps_record({"coulomb": 20.0, "delay": 0.002}, duration=2.0, seed=5, backend="fmu")
    rec.write(tmp_path / "direct", "emps_c20")
    header, cli = _data(tmp_path / "out" / "emps_c20.csv")
    _, direct = _data(tmp_path / "direct" / "emps_c20.csv")
    assert header == ["t [s]", "qg [m]", "qm [m]", "vir [V]"] and cli.shape == (2000, 4)
    assert np.array_equal(cli, direct)
    assert re.search(r"coulomb = \[20\.0\], delay = \[0\.002\]", (tmp_path / "out" / "emps_c20.map.toml").read_text())


def test_list_effects_gives_unit_bounds_and_title(capsys):
    assert main(["record", "tank", "--list-effects"]) == 0
    lines = capsys.readouterr().out.splitlines()
    row = next(line for line in lines if line.split()[0] == "backlash_3")
    assert row.split()[1:3] == ["m", "[0,"] and "0.002]" in row and "leg 3" in row
    assert any(line.split()[:2] == ["screw_lead", "m"] for line in lines[2:])
    assert len(lines) - 2 > 100  # every effect the FMUs mark, not a hand-picked few


def test_help_says_the_magnitudes_are_si(capsys):
    with pytest.raises(SystemExit):
        main(["record", "--help"])
    assert "SI units (m, rad, N, s" in capsys.readouterr().out


@pytest.mark.parametrize("args,words", [
    (["tank", "--effect", "backlash_7=1e-4"], ["backlash_7", "--effect", "close matches: backlash_"]),
    (["tank", "--effect", "screwlead=0.02"], ["screwlead", "screw_lead"]),
    (["tank", "--effect", "backlash_3=0.01"], ["backlash_3=0.01", "bounds", "0.002"]),
    (["tank", "--effect", "backlash_3"], ["--effect backlash_3", "NAME=VALUE"]),
    (["tank", "--effect", "backlash_3=abc"], ["'abc'", "not a number"]),
    (["tank", "--effect", "coulomb=inf"], ["coulomb=inf", "finite"]),
    (["tank", "--effect", "coulomb=10", "--effect", "coulomb=20"], ["coulomb", "twice"]),
    (["tank", "--effect", "controller_delay=2.5"], ["controller_delay", "whole"]),
    (["tank", "--duration", "0"], ["--duration"]),
    (["tank", "--seed", "-1"], ["--seed -1"]),
    (["tank", "--backend", "numpy"], ["--backend numpy"]),
    (["emps", "--multi-axis"], ["--multi-axis"]),
    (["emps", "--backend", "numpy", "--effect", "backlash=1e-4"], ["backlash", "--backend fmu"]),
    (["tank", "--name", "../x"], ["--name", "../x"]),
])
def test_bad_input_exits_2_naming_the_value(args, words, capsys, tmp_path):
    assert main(["record", *args, "--output", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("stewartsim record: error:") and all(w in err for w in words), err
    assert not (tmp_path / "out").exists()  # refused before any work


def test_an_output_that_is_a_file_exits_2(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("x")
    assert main(["record", "emps", "--effect", "coulomb=20", "--output", str(f)]) == 2
    assert f"--output {f}: is a file" in capsys.readouterr().err and f.read_text() == "x"
