"""--resume: episodes.csv continued after an interrupt, torn and failed rows run again, a
dataset kept unless asked, and a scenario defined otherwise refused."""

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sweep_policies import (
    GRID,
    ROOT,
    Counted,
    metrics,
    policy_grid,
    read_rows,
    run_sweep,
    sweep_file,
)

from riskenv import report
from riskenv.evaluate import main
from riskenv.evaluate.definitions import SCENARIOS_FILE
from riskenv.results.files import EPISODE_COLUMNS


def test_resume_after_an_interrupt_runs_only_the_missing_episodes(tmp_path, capsys, monkeypatch):
    sweep = sweep_file(tmp_path, policy_grid("sweep_policies:Counted", "[3, 4, 5, 6]"))
    out = str(tmp_path / "out")
    monkeypatch.setattr(Counted, "RUNS", [])
    monkeypatch.setattr(Counted, "INTERRUPT_AT", 5)
    assert main(["--sweep", sweep, "--out", out, "--quiet"]) == 130
    assert "episodes.csv keeps the finished episodes" in capsys.readouterr().err
    assert Counted.RUNS == [3, 4] and [r["seed"] for r in read_rows(out)] == ["3", "4"]
    assert report.main([out]) == 0  # the interrupted file is a dataset already
    assert (
        "| sweep_policies:Counted | paper-3r2o[max_steps=8] | 0.95 | 0%      | 2 "
        in capsys.readouterr().out
    )
    with open(Path(out) / "summary.csv", newline="") as f:
        assert [row["episodes"] for row in csv.DictReader(f)] == ["2"]

    monkeypatch.setattr(Counted, "RUNS", [])
    monkeypatch.setattr(Counted, "INTERRUPT_AT", None)
    assert main(["--sweep", sweep, "--out", out, "--resume", "--quiet"]) == 0
    assert Counted.RUNS == [5, 6]  # only the missing episodes ran
    assert [r["seed"] for r in read_rows(out)] == ["3", "4", "5", "6"]
    assert "ran 2 episodes" in capsys.readouterr().err


def test_resume_skips_whole_rows_and_reruns_failed_and_torn_ones(tmp_path, monkeypatch):
    grid = GRID.replace("sweep_policies:Steady", "sweep_policies:Counted")
    assert run_sweep(tmp_path, grid)[0] == 0
    out, full = tmp_path / "out", metrics(tmp_path / "out")
    lines = (out / "episodes.csv").read_text().splitlines(keepends=True)
    failed = lines[5].split(",")
    failed[-1] = "RuntimeError: earlier failure\n"
    # header, rows 1–4 (random 3–5, Counted α 0.9 seed 3), row 5 failed, half of row 6
    (out / "episodes.csv").write_text("".join([*lines[:5], ",".join(failed), lines[6][:20]]))
    monkeypatch.setattr(Counted, "RUNS", [])
    assert run_sweep(tmp_path, grid, "--resume")[0] == 0
    assert len(Counted.RUNS) == 12 - 1  # every Counted episode but the one kept whole
    assert metrics(out) == full  # the same dataset, in grid order, one row per episode


def test_ctrl_c_leaves_whole_rows(tmp_path):
    sweep = sweep_file(
        tmp_path, policy_grid("tests.sweep_policies:Sleepy", "{start = 0, count = 40}")
    )
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "riskenv.evaluate", "--sweep", sweep, "--out", str(out)]
    proc = subprocess.Popen(argv, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (
        (out / "episodes.csv").exists() and len(read_rows(out)) >= 2
    ):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    text = (out / "episodes.csv").read_text()
    assert text.endswith("\n") and 2 <= len(read_rows(out)) < 40
    assert all(len(r) == len(EPISODE_COLUMNS) and None not in r.values() for r in read_rows(out))


def test_an_existing_dataset_is_kept_unless_resume_or_overwrite_is_given(tmp_path, capsys):
    grid = policy_grid("random", "{start = 3, count = 2}")
    assert run_sweep(tmp_path, grid)[0] == 0
    before = (tmp_path / "out" / "episodes.csv").read_text()
    with pytest.raises(SystemExit) as exit_:
        run_sweep(tmp_path, grid)
    assert exit_.value.code == 2
    assert "already holds episodes: pass --resume" in capsys.readouterr().err
    assert (tmp_path / "out" / "episodes.csv").read_text() == before  # untouched
    assert run_sweep(tmp_path, grid, "--overwrite")[0] == 0
    assert len(read_rows(tmp_path / "out")) == 2


def labelled(grid, label):
    return grid.replace('name = "paper-3r2o"', f'name = "paper-3r2o"\nlabel = "{label}"')


def test_resume_refuses_a_scenario_defined_otherwise_naming_the_change(tmp_path, capsys):
    assert run_sweep(tmp_path, labelled(policy_grid("random", "[3, 4]", steps=8), "short"))[0] == 0
    out = tmp_path / "out"
    before = (out / "episodes.csv").read_text()
    with pytest.raises(SystemExit) as exit_:
        run_sweep(
            tmp_path, labelled(policy_grid("random", "[3, 4, 5]", steps=9), "short"), "--resume"
        )
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert "holds episodes of scenario 'short' with other settings" in err
    assert "max_steps=8 there, 9 now" in err
    assert (out / "episodes.csv").read_text() == before  # untouched


def test_resume_with_other_overrides_adds_rows_named_by_them(tmp_path):
    assert run_sweep(tmp_path, policy_grid("random", "[3, 4]", steps=8))[0] == 0
    assert run_sweep(tmp_path, policy_grid("random", "[3]", steps=9), "--resume")[0] == 0
    rows = read_rows(tmp_path / "out")
    assert [(r["scenario"], r["seed"], r["mpc_solves"]) for r in rows] == [
        ("paper-3r2o[max_steps=9]", "3", "9"),
        ("paper-3r2o[max_steps=8]", "3", "8"), ("paper-3r2o[max_steps=8]", "4", "8"),
    ]  # fmt: skip


def test_resume_may_add_seeds_and_scenarios_and_records_them_all(tmp_path):
    assert run_sweep(tmp_path, policy_grid("random", "[3]"))[0] == 0
    crossing = policy_grid("random", "[3, 4]") + '[[scenario]]\nname = "crossing"\n'
    assert run_sweep(tmp_path, crossing, "--resume")[0] == 0
    defined = json.loads((tmp_path / "out" / SCENARIOS_FILE).read_text())
    assert set(defined) == {"paper-3r2o[max_steps=8]", "crossing"}
    assert defined["paper-3r2o[max_steps=8]"]["max_steps"] == 8
    assert len(read_rows(tmp_path / "out")) == 4


def as_an_older_version_named_it(out, scenarios_json=True):
    """Name the scenario of out's episodes by its preset, as riskenv 0.1.0 did."""
    path = out / "episodes.csv"
    path.write_text(path.read_text().replace("paper-3r2o[max_steps=8]", "paper-3r2o"))
    defined = out / SCENARIOS_FILE
    if scenarios_json:
        fields = json.loads(defined.read_text())["paper-3r2o[max_steps=8]"]
        defined.write_text(json.dumps({"paper-3r2o": {**fields, "name": "paper-3r2o"}}))
    else:
        defined.unlink()


def test_resume_of_an_older_run_keeps_its_scenario_names(tmp_path):
    assert run_sweep(tmp_path, policy_grid("random", "[3]"))[0] == 0
    as_an_older_version_named_it(tmp_path / "out")
    assert run_sweep(tmp_path, policy_grid("random", "[3, 4]"), "--resume")[0] == 0
    rows = read_rows(tmp_path / "out")
    assert [(r["scenario"], r["seed"]) for r in rows] == [("paper-3r2o", "3"), ("paper-3r2o", "4")]
    assert run_sweep(tmp_path, policy_grid("random", "[3]", steps=9), "--resume")[0] == 0
    names = [r["scenario"] for r in read_rows(tmp_path / "out")]  # other settings: a new row
    assert names == ["paper-3r2o[max_steps=9]", "paper-3r2o", "paper-3r2o"]


def test_resume_of_a_run_without_scenarios_json_goes_on_and_writes_it(tmp_path):
    assert run_sweep(tmp_path, policy_grid("random", "[3]"))[0] == 0
    as_an_older_version_named_it(tmp_path / "out", scenarios_json=False)
    assert run_sweep(tmp_path, policy_grid("random", "[3, 4]", steps=9), "--resume")[0] == 0
    assert (tmp_path / "out" / SCENARIOS_FILE).is_file()
    assert [r["seed"] for r in read_rows(tmp_path / "out")] == ["3", "4"]


def test_resume_with_an_unreadable_scenarios_json_exits_2_naming_it(tmp_path, capsys):
    assert run_sweep(tmp_path, policy_grid("random", "[3]"))[0] == 0
    (tmp_path / "out" / SCENARIOS_FILE).write_text("{not json")
    with pytest.raises(SystemExit) as exit_:
        run_sweep(tmp_path, policy_grid("random", "[3, 4]"), "--resume")
    assert exit_.value.code == 2
    assert f"{tmp_path / 'out' / SCENARIOS_FILE} cannot be read" in capsys.readouterr().err
