"""One exit-status table for every subcommand (README, "Exit status"; stewartsim.errors):
each registered job answers ``--help`` with 0 and bad input with 2 and a message naming the
value, before it does any work. Statuses 1 (a run failed) and 3 (infeasible SPEC) need a
real run; the tests named in FAILED_AND_INFEASIBLE hold them, and this module checks they
exist so that no subcommand goes without."""

from __future__ import annotations

import ast
import re

import pytest

from stewartsim import cli
from stewartsim.errors import (EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_OK, EXIT_RUN_FAILED,
                               InfeasibleSpec, InputError, RunFailed, exit_status)
from stewartsim.paths import ROOT

#: subcommand -> (arguments that are bad input, a word the message must contain)
BAD_INPUT = {
    "build": (["NoSuchComponent"], "NoSuchComponent"),
    "run": (["systems/no_such_system"], "no_such_system"),
    "reproduce": (["--quick", "--output", "README.md"], "README.md"),
    "diagnose": (["emps", "no_such_record.csv"], "no_such_record.csv"),
    "tune": (["kinematics_loop", "--spec", "no_such_spec.toml"], "no_such_spec.toml"),
    "rsps-report": (["--quick", "--output", "README.md"], "README.md"),
    "bench": (["no_such_system"], "no_such_system"),
    "compare": (["README.md", "no_such_file.json"], "no_such_file.json"),
    "sweep": (["systems/no_such_system", "--spec", "no_such_spec.toml"], "no_such"),
    "cueing-report": (["--output", "README.md"], "README.md"),
    "validate": (["emps", "no_such_record.csv", "--parameters", "no_such_fit.ssv"],
                 "no_such"),
    "record": (["tank", "--effect", "no_such_effect=1"], "no_such_effect"),
}

#: tests that show statuses 1 and 3 with real runs (file, test name)
FAILED_AND_INFEASIBLE = [
    ("tests/cli/test_cli.py", "test_a_failed_run_exits_1_and_keeps_what_was_recorded"),
    ("tests/cli/test_diagnose.py", "test_a_failed_simulation_is_status_1"),
    ("tests/studies/test_paper000.py", "test_a_failed_run_exits_1_with_the_fmu_message"),
    ("tests/tuning/test_tune_command.py", "test_infeasible_spec_names_the_goal_and_exits_3"),
]


def _registered() -> list[str]:
    cli.build_parser()
    return sorted(cli._COMMANDS)


def test_every_subcommand_has_a_bad_input_case():
    missing = [c for c in _registered() if c not in BAD_INPUT]
    assert not missing, f"add a bad-input case for {missing}"


@pytest.mark.parametrize("command", sorted(BAD_INPUT))
def test_help_exits_0(command, capsys):
    if command not in _registered():
        pytest.skip(f"{command} is not a subcommand of this checkout")
    with pytest.raises(SystemExit) as info:
        cli.main([command, "--help"])
    assert info.value.code == EXIT_OK
    assert f"usage: stewartsim {command}" in capsys.readouterr().out


@pytest.mark.parametrize("command", sorted(BAD_INPUT))
def test_bad_input_exits_2_naming_the_value(command, capsys, monkeypatch):
    if command not in _registered():
        pytest.skip(f"{command} is not a subcommand of this checkout")
    monkeypatch.chdir(ROOT)
    args, word = BAD_INPUT[command]
    assert cli.main([command, *args]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"stewartsim {command}: error:" in err and word in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("path,name", FAILED_AND_INFEASIBLE)
def test_statuses_1_and_3_are_tested_with_real_runs(path, name):
    tree = ast.parse((ROOT / path).read_text())
    assert name in {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


def test_the_status_table():
    assert (EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT, EXIT_INFEASIBLE) == (0, 1, 2, 3)
    assert exit_status(RunFailed("x")) == 1
    assert exit_status(InputError("x")) == 2
    assert exit_status(InfeasibleSpec("x")) == 3
    assert exit_status(KeyboardInterrupt()) == 130
    assert exit_status(RuntimeError("a bug")) == 1


def test_the_readme_states_the_same_table():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Exit status"):]
    section = section[:section.index("\n## ", 4)]
    rows = dict(re.findall(r"^\| (\d) \| ([^|]+)\|", section, flags=re.M))
    assert set(rows) == {"0", "1", "2", "3"}, rows
    assert "fail" in rows["1"] and "bad input" in rows["2"] and "infeasible" in rows["3"]


def test_an_unexpected_error_keeps_its_traceback():
    @cli.subcommand("bug-test", help="raises a bug")
    def _bug(args):
        raise ZeroDivisionError("a bug, not a status")
    try:
        with pytest.raises(ZeroDivisionError):
            cli.main(["bug-test"])
    finally:
        del cli._COMMANDS["bug-test"]
