"""The evaluation harness's command line: the printed table, exit codes and messages."""

import math
import subprocess
import sys
from pathlib import Path

import pytest

from riskenv.episodes.records import NUMERIC_COLUMNS
from riskenv.evaluate import main
from riskenv.results.table import format_table

ROOT = Path(__file__).resolve().parent.parent
# The paper's columns (SPEC.md, "Evaluation protocol") plus ours, as printed.
PAPER_HEADERS = [
    "Policy", "Scenario", "α", "Success", "Episodes", "Time to finish (s)", "Min d(R,R) (m)",
    "Min d(R,O) (m)", "Mean solve (ms)", "P95 solve (ms)", "MPC solves", "Collisions",
    "Robot collisions", "Obstacle collisions", "Wall collisions", "Solver failures",
    "Safety interventions", "Path length (m)",
]  # fmt: skip
# What the CLI prints by default: the paper's columns and collisions, short enough for a terminal.
DEFAULT_HEADERS = [
    "Policy", "Scenario", "α", "Success", "Episodes", "Time (s)", "Min d(R,R)", "Min d(R,O)",
    "Mean solve (ms)", "Collisions",
]  # fmt: skip


def printed_table(*argv, timeout, headers=PAPER_HEADERS):
    """The table rule and the first row's cells of ``python -m riskenv.evaluate argv``,
    after checking that it exits 0 with ``headers``."""
    done = subprocess.run(
        [sys.executable, "-m", "riskenv.evaluate", *argv],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    header, rule, row = done.stdout.splitlines()[:3]
    assert [c.strip() for c in header.strip("|").split("|")] == headers
    return rule, [c.strip() for c in row.strip("|").split("|")]


def test_cli_prints_the_paper_table():
    argv = ("--policy", "random", "--scenario", "paper-3r2o", "--columns", "all")
    rule, cells = printed_table(*argv, timeout=120)
    assert cells[:5] == ["random", "paper-3r2o", "–", "No", "1"] and cells[10] == "300"
    assert set(rule) == {"|", "-"}


def test_cli_fills_every_column_for_the_mpc():
    argv = ("--policy", "mpc", "--alpha", "0.95", "--columns", "all")
    _, cells = printed_table(*argv, timeout=300)
    assert cells[:5] == ["mpc", "paper-3r2o", "0.95", "Yes", "1"]
    assert all(float(c) >= 0 for c in cells[5:])  # time, clearances, solve times, counts


def test_cli_prints_a_table_that_fits_a_terminal_by_default():
    rule, cells = printed_table("--policy", "mpc", "--alpha", "0.95", "--quiet", timeout=300,
                                headers=DEFAULT_HEADERS)  # fmt: skip
    assert cells[:5] == ["mpc", "paper-3r2o", "0.95", "Yes", "1"] and cells[9] == "0"
    assert len(rule) <= 120


def test_cli_prints_the_columns_asked_for(capsys):
    assert main(["--policy", "random", "--max-steps", "3", "--quiet",
                 "--columns", "collisions_wall", "mpc_solves"]) == 0  # fmt: skip
    header = capsys.readouterr().out.splitlines()[0]
    assert [c.strip() for c in header.strip("|").split("|")][5:] == [
        "Wall collisions",
        "MPC solves",
    ]


def test_cli_names_an_unknown_column(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "random", "--max-steps", "3", "--columns", "speed"])
    assert exit_.value.code == 2
    assert "--columns: unknown column(s) 'speed'; give 'default', 'all' or some of: " in (
        capsys.readouterr().err
    )


def test_cli_bad_out_exits_2_before_running(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "random", "--max-steps", "3", "--out", str(blocker)])
    assert exit_.value.code == 2
    assert "cannot be used as a directory" in capsys.readouterr().err


def test_cli_bad_alpha_exits_2_in_a_real_process():
    done = subprocess.run(
        [sys.executable, "-m", "riskenv.evaluate", "--alpha", "1.5"],
        cwd=ROOT, capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 2 and "alpha must lie in (0, 1), got 1.5" in done.stderr


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--alpha", "1.5"], "alpha must lie in (0, 1), got 1.5"),
        (["--alpha", "0.9", "nan"], "alpha must lie in (0, 1), got nan"),
        (["--policy", "nope"], "unknown policy 'nope'; known policies: "),
        (["--scenario", "nope"], "unknown scenario 'nope'; known scenarios: "),
        (["--episodes", "0"], "episodes must be an integer >= 1, got '0'"),
        (["--workers", "0"], "workers must be an integer >= 1, got '0'"),
        (["--seed", "-1"], "seed must be an integer >= 0, got '-1'"),
        (["--plot"], "--plot needs --out DIR"),
        (["--render", "human", "--workers", "2"], "render and video need workers=1, got workers=2"),
        (["--backend", "ray", "--video", "v.mp4"], "video need the local backend, got 'ray'"),
        (["--address", "ray://head:10001"], "address 'ray://head:10001' needs the ray backend"),
        (["--backend", "ray", "--address", "h:1", "--workers", "2"], "address 'h:1' the cluster's"),
        (["--resume"], "--resume needs --out DIR"),
        (["--sweep", "examples/sweep.toml"], "--sweep FILE gives the grid; leave out --policy"),
    ],
)
def test_cli_bad_arguments_exit_2_naming_the_value(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "random", *argv])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    if "unknown" in message:
        assert "random" in err or "paper-3r2o" in err  # the known ones are listed


def test_cli_video_without_imageio_exits_2_naming_the_extra(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "imageio", None)
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "random", "--video", str(tmp_path / "run.mp4")])
    assert exit_.value.code == 2
    assert "install imageio: pip install 'riskenv[video]'" in capsys.readouterr().err


def test_table_shows_rates_and_intervals_for_several_episodes():
    nan = math.nan
    row = {"policy": "mpc", "alpha": 0.9, "scenario": "paper-3r2o", "episodes": 3,
           "success_rate": 2 / 3, **{k: 1.0 for k in NUMERIC_COLUMNS},
           **{f"{k}_ci95": 0.25 for k in NUMERIC_COLUMNS}, "time_to_finish_s_ci95": nan}  # fmt: skip
    single = {**{k: v for k, v in row.items() if not k.endswith("_ci95")}, "episodes": 1,
              "success_rate": 1.0, "mpc_solves": 41.0, "mean_solve_ms": nan}  # fmt: skip
    lines = format_table([row, single]).splitlines()
    several = [c.strip() for c in lines[2].strip("|").split("|")]
    one = [c.strip() for c in lines[3].strip("|").split("|")]
    assert several[2:7] == ["0.90", "67%", "3", "1.00", "1.000 ± 0.250"]  # no CI where NaN
    assert one[3:5] == ["Yes", "1"] and one[8] == "–" and one[10] == "41"
