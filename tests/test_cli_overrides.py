"""--set FIELD=VALUE and --option KEY=VALUE: round trips into the files, bad values exit
2 naming them, and --help lists the scenario families."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from riskenv.evaluate import main
from riskenv.evaluate.arguments import parse_value

ROOT = Path(__file__).resolve().parent.parent


def test_set_and_option_reach_the_scenario_the_policy_and_every_file(tmp_path, capsys):
    argv = ["--policy", "sweep_policies:Steady", "--alpha", "0.9", "--set", "sigma_meas=0.5",
            "--set", "obstacle_speed=[0.1, 0.2]", "--option", "gain=0.5", "--max-steps", "6",
            "--out", str(tmp_path), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    name = "paper-3r2o[obstacle_speed=(0.1,0.2),sigma_meas=0.5,max_steps=6]"
    assert f"| sweep_policies:Steady[gain=0.5] | {name} | 0.90 |" in capsys.readouterr().out
    meta = json.loads((tmp_path / "results.json").read_text())["meta"]
    fields = meta["scenarios"][name]
    assert (fields["sigma_meas"], fields["obstacle_speed"], fields["max_steps"]) == (
        0.5,
        [0.1, 0.2],
        6,
    )
    assert meta["options"] == {"sweep_policies:Steady[gain=0.5]": {"gain": 0.5}}
    assert meta["overrides"] == {"sigma_meas": 0.5, "obstacle_speed": [0.1, 0.2], "max_steps": 6}
    (row,) = json.loads((tmp_path / "results.json").read_text())["rows"]
    assert row["mean_solve_ms"] == pytest.approx(0.9)  # α reached the policy beside its option


def test_values_are_read_as_toml_else_as_text():
    assert parse_value("0.5") == 0.5 and parse_value("8") == 8 and parse_value("true") is True
    assert parse_value("[12, 12]") == (12, 12) and parse_value('"a b"') == "a b"
    assert parse_value("runs/ppo") == "runs/ppo"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--set", "sigma=0.5"], "unknown --set field(s) 'sigma'; known fields: name, n_robots"),
        (["--set", "sigma_meas"], "--set takes KEY=VALUE, got 'sigma_meas'"),
        (["--set", "=3"], "--set takes KEY=VALUE, got '=3'"),
        (["--set", "sigma_meas=-1"], "scenario sigma_meas must be a number in [0, 1000], got -1"),
        (
            ["--set", "sigma_meas=high"],
            "scenario sigma_meas must be a number in [0, 1000], got 'high'",
        ),
        (["--set", "n_robots=2.5"], "scenario n_robots must be an integer in [1, 1000], got 2.5"),
        (["--set", "name=x"], "--set name: a scenario's name follows from its settings"),
        (["--set", "dt=0.1", "--set", "dt=0.2"], "--set dt is given twice (0.1 and 0.2)"),
        (
            ["--set", "max_steps=9", "--max-steps", "8"],
            "--max-steps 8 and --set max_steps=9 disagree",
        ),
        (
            ["--option", "gian=2"],
            "none of the policies random, sweep_policies:Steady takes option 'gian'",
        ),
        (["--option", "gain"], "--option takes KEY=VALUE, got 'gain'"),
        (["--option", "alpha=0.5"], "alpha is set by alphas, not by options"),
        (
            ["--sweep", "examples/sweep.toml", "--option", "gain=1"],
            "--sweep FILE gives the grid; leave out --policy, --option",
        ),
    ],
)
def test_bad_settings_exit_2_naming_them(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "random", "sweep_policies:Steady", *argv])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_a_bad_option_value_exits_2_naming_it(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "mpc", "--option", "horizon=0", "--max-steps", "2"])
    assert exit_.value.code == 2
    assert "horizon" in capsys.readouterr().err


def test_help_lists_the_families_with_an_example_each():
    done = subprocess.run(
        [sys.executable, "-m", "riskenv.evaluate", "--help"],
        cwd=ROOT, capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    text = " ".join(done.stdout.split())
    assert done.returncode == 0
    assert "circle-N (e.g. circle-20)" in text and "random-NrMo (e.g. random-8r6o)" in text
    assert "--set FIELD=VALUE" in text and "--option KEY=VALUE" in text
