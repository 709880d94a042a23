"""The command line (stewartsim.cli): help, run with its options, exit statuses for bad
input and failed runs, the build and reproduce pass-through, and the
subcommand registry."""

import subprocess
import sys

import numpy as np
import pytest

from stewartsim import cli
from stewartsim.build.fmubuild import ROOT
from stewartsim.master.observer import read_results
from stewartsim.system.ssp import load_system, write_ssd, write_ssv

KL = str(ROOT / "systems" / "kinematics_loop")


def test_help_lists_the_subcommands_with_examples(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--help"])
    out = capsys.readouterr().out
    assert exit_.value.code == 0
    for word in ("build", "run", "reproduce", "examples:", "stewartsim run systems/"):
        assert word in out
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    out = capsys.readouterr().out
    assert "--scenario CSV" in out and "--algorithm {gauss-seidel,jacobi}" in out
    assert "stewartsim run systems/tank_simulator --algorithm jacobi" in out


def test_no_subcommand_prints_help_and_fails(capsys):
    assert cli.main([]) == 2
    assert "usage: stewartsim" in capsys.readouterr().err


def test_run_writes_csv_and_side_file(tmp_path, capsys):
    out = tmp_path / "r.csv"
    code = cli.main(["run", KL, "--stop-time", "0.05", "-o", str(out), "--record",
                     "fk.pose.yaw", "trajectory.pose.yaw"])
    assert code == 0
    cols, meta = read_results(out)
    assert list(cols) == ["time", "fk.pose.yaw", "trajectory.pose.yaw"]
    assert len(cols["time"]) == 51
    np.testing.assert_allclose(cols["fk.pose.yaw"], cols["trajectory.pose.yaw"], atol=1e-9)
    assert meta["complete"] and meta["algorithm"] == "gauss-seidel"
    err = capsys.readouterr().err
    assert "trajectory -> ik -> fk" in err and "wrote" in err and "x real time" in err


def test_run_options_reach_the_execution(tmp_path):
    ssv = write_ssv({"trajectory.yaw.amplitude": 0.1, "trajectory.ramp.duration": 0.0},
                    tmp_path / "p.ssv")
    out = tmp_path / "j.csv"
    assert cli.main(["run", KL, "--stop-time", "0.2", "--step", "0.002", "--algorithm",
                     "jacobi", "--parameters", str(ssv), "--record", "trajectory.pose.*",
                     "fk.pose.yaw", "--interval", "5", "-o", str(out), "-q"]) == 0
    cols, meta = read_results(out)
    assert len(cols["time"]) == 21 and cols["time"][1] == pytest.approx(0.01)
    assert meta["step_size"] == 0.002 and meta["algorithm"] == "jacobi"
    assert meta["components"]["trajectory"]["parameters"]["yaw.amplitude"] == 0.1
    np.testing.assert_allclose(cols["trajectory.pose.yaw"], 0.1 * np.sin(cols["time"]),
                               atol=1e-12)
    assert len([c for c in cols if c.startswith("trajectory.pose.")]) == 6


def test_run_records_every_output_by_default(tmp_path):
    out = tmp_path / "all.csv"
    assert cli.main(["run", KL, "--stop-time", "0.003", "-o", str(out), "-q"]) == 0
    cols, _ = read_results(out)
    assert "fk.solver.iterations" in cols and "ik.leg[6].velocity" in cols
    assert "trajectory.x.amplitude" not in cols                 # parameters are not outputs


def test_bad_input_exits_2_with_the_message(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "nothing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["run", KL, "--stop-time", "0.1", "--record", "fk.pose.yow", "-q",
                     "-o", str(tmp_path / "x.csv")]) == 2
    assert "did you mean 'pose.yaw'" in capsys.readouterr().err
    s = load_system(KL)
    s.override({"fk.screw.lead": -1.0})
    bad = write_ssd(s, tmp_path / "bad").parent
    assert cli.main(["run", str(bad), "--stop-time", "0.1", "-q"]) == 2
    assert "below its minimum 0 m" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


def test_a_failed_run_exits_1_and_keeps_what_was_recorded(tmp_path, capsys):
    s = load_system(KL)
    for name in ("trajectory", "ik"):
        del s.components[name]
    s.connections.clear()
    system = write_ssd(s, tmp_path / "fk_alone").parent
    scenario = tmp_path / "legs.csv"
    legs = [f"fk.actuator[{i}].position" for i in range(1, 7)]
    rows = [[0.0] + [0.0] * 6, [0.02] + [-2.0] * 6, [0.1] + [-2.0] * 6]
    scenario.write_text(",".join(["time"] + legs) + "\n"
                        + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    out = tmp_path / "fail.csv"
    code = cli.main(["run", str(system), "--scenario", str(scenario), "--interpolation", "hold",
                     "--stop-time", "0.1", "--record", "fk.pose.z", "-o", str(out)])
    assert code == 1
    err = capsys.readouterr().err
    assert "run failed: fk: doStep returned Discard at t = 0.019 s" in err
    cols, meta = read_results(out)
    assert len(cols["time"]) == 20 and not meta["complete"]
    assert "forward kinematics did not converge" in meta["error"]


def test_reproduce_hands_its_arguments_to_the_job(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["reproduce", "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "--quick" in out and "--output" in out


def test_build_hands_its_arguments_to_fmubuild(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["build", "--help"])
    assert exit_.value.code == 0
    assert "usage: stewartsim build" in capsys.readouterr().out


def test_a_new_subcommand_is_one_decorated_function(capsys):
    @cli.subcommand("echo-test", help="say hello", arguments=[cli.arg("who")])
    def _echo(args):
        print(f"hello {args.who}")
        return 7
    try:
        assert cli.main(["echo-test", "there"]) == 7
        assert capsys.readouterr().out == "hello there\n"
    finally:
        del cli._COMMANDS["echo-test"]


def test_no_progress_bar_when_stderr_is_not_a_terminal():
    assert cli.progress_bar(10.0, quiet=False) is None        # pytest captures stderr


def test_console_entry_point_runs():
    res = subprocess.run([sys.executable, "-m", "stewartsim.cli", "run", "systems/nowhere"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert res.returncode == 2 and "nowhere" in res.stderr


def _tank_with_step(folder, step: str):
    """A copy of systems/tank_simulator's .ssd with baseStepSize ``step`` (FMUs by absolute path)."""
    text = (ROOT / "systems" / "tank_simulator" / "SystemStructure.ssd").read_text()
    assert 'baseStepSize="0.001"' in text and 'source="../../fmus/' in text
    text = text.replace('baseStepSize="0.001"', f'baseStepSize="{step}"')
    text = text.replace('source="../../fmus/', f'source="{(ROOT / "fmus").as_posix()}/')
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(text)
    return folder


def test_a_huge_base_step_ends_with_a_message_naming_the_step_not_a_hang(tmp_path):
    # issue 11: baseStepSize 1e6 hung `stewartsim run` with no output. With the system's
    # stop time (20 s) the step is longer than the run: bad input, before any FMU is loaded;
    # with a stop time of one such step, the FMUs refuse the step (Error naming h) and the
    # run fails at once. The timeout only guards against the hang.
    system = _tank_with_step(tmp_path / "tank", "1e6")
    run = [sys.executable, "-m", "stewartsim", "run", str(system), "-q"]
    res = subprocess.run(run + ["-o", str(tmp_path / "a.csv")], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert "communication step 1e+06 s is longer than the run from 0 s to 20 s" in res.stderr
    assert "Traceback" not in res.stderr
    res = subprocess.run(run + ["--stop-time", "1e6", "-o", str(tmp_path / "b.csv")],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 1, res.stderr
    assert "run failed" in res.stderr and "h = 1e+06 s" in res.stderr
    assert "Traceback" not in res.stderr
    cols, meta = read_results(tmp_path / "b.csv")
    assert len(cols["time"]) == 1 and meta["complete"] is False
