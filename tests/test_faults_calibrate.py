"""Calibration scores only what it can measure, and keeps what it ran: samples streamed
to DIR, a resume (also after SIGKILL) to the same calibration.json, signals exit
130/143, a bad --out refused up front (issue 20, classes 1, 2 and 7)."""

import json
import math
import signal

import numpy as np
import pytest
from faults_common import ENV, ROOT, rows, wait_for

import riskenv
from riskenv import calibrate
from riskenv.calibrate import coverage

SHORT = riskenv.scenarios.get("paper-3r2o").replace(max_steps=20)
GRID = ["--policy", "fault_policies:Predicts", "--alpha", "0.9", "--seed", "3", "--quiet"]


def test_unmeasurable_samples_give_nan_radii():
    truth = np.zeros((5, 2))
    means = np.array([[np.nan, 0], [np.inf, 0], [0.1, 0], [0.1, 0], [0.3, 0.4]])
    covs = np.array([np.eye(2), np.eye(2), -np.eye(2), [[1, 2], [2, 1]], 0.25 * np.eye(2)])
    disc, maha = coverage.normalised_radii(truth, means, covs)
    assert np.isnan(disc[:4]).all() and np.isnan(maha[:4]).all()
    assert disc[4] == pytest.approx(1.0) and maha[4] == pytest.approx(1.0)  # 0.5 / 0.5


@pytest.mark.parametrize("kind", ["nan", "inf", "negative"])
def test_predictions_that_cannot_be_measured_are_unscored_not_covered(kind):
    row = calibrate.run("fault_policies:Predicts", 0.9, SHORT, seed=3, episodes=2,
                        options={"kind": kind}).rows[0]  # fmt: skip
    assert row["samples"] == 0 and row["unscored_samples"] > 0
    assert math.isnan(row["coverage"])


def test_one_episode_has_no_interval_and_close_levels_print_apart():
    result = calibrate.run("fault_policies:Predicts", [0.951, 0.952], SHORT, seed=3, episodes=1)
    for row in result.rows:
        assert not math.isnan(row["coverage"])
        assert all(math.isnan(v) for v in row["coverage_ci95"])
    table = result.table()
    assert "| 0.951 |" in table and "| 0.952 |" in table and "nan" not in table


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"alphas": "0"}, "alphas must be a number or a list of numbers, got '0'"),
        ({"alphas": ["0.9"]}, "alpha must be a number in (0, 1), got '0.9' (str)"),
        ({"workers": -1}, "workers must be an integer >= 1, got -1"),
        ({"episode_timeout": 1e20}, "episode_timeout must be at most 1e+07 s"),
        ({"resume": True}, "resume and overwrite need out"),
    ],
)
def test_calibrate_run_checks_its_arguments_as_evaluate_run_does(kwargs, message):
    with pytest.raises(ValueError) as err:
        calibrate.run(**{"policies": ["mpc"], "episodes": 1, **kwargs})
    assert message in str(err.value)


def test_a_run_streams_its_samples_and_resumes_to_the_same_rows(tmp_path):
    whole = calibrate.run("fault_policies:Predicts", 0.9, SHORT, seed=3, episodes=3)
    out = tmp_path / "c"
    calibrate.run("fault_policies:Predicts", 0.9, SHORT, seed=3, episodes=2, out=out)
    assert len(list((out / "samples").glob("*.npz"))) == 2 and len(rows(out)) == 2
    with pytest.raises(ValueError, match="already holds episodes: pass --resume"):
        calibrate.run("fault_policies:Predicts", 0.9, SHORT, seed=3, episodes=3, out=out)
    resumed = calibrate.run("fault_policies:Predicts", 0.9, SHORT, seed=3, episodes=3, out=out,
                            resume=True)  # fmt: skip
    assert json.dumps(resumed.rows) == json.dumps(whole.rows)  # NaN alike too
    assert json.loads((out / "calibration.json").read_text())["rows"][0]["episodes"] == 3


def calibration(*argv, **env):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "riskenv.calibrate", *argv], cwd=ROOT,
                            env={**ENV, **env}, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)  # fmt: skip


def test_sigkill_mid_run_then_resume_gives_the_calibration_of_an_uninterrupted_run(tmp_path):
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert calibrate.main([*GRID, "--episodes", "4", "--out", str(whole)]) == 0
    # seed 5 hangs in this process only (an environment variable: the row's name is the same)
    p = calibration(*GRID, "--episodes", "4", "--out", str(part), FAULT_HANG_SEED="5")
    assert wait_for(lambda: (part / "episodes.csv").exists() and len(rows(part)) == 2, 180)
    p.kill()
    p.wait()
    assert calibrate.main([*GRID, "--episodes", "4", "--out", str(part), "--resume"]) == 0
    a = json.loads((whole / "calibration.json").read_text())["rows"]
    b = json.loads((part / "calibration.json").read_text())["rows"]
    assert a == b and a[0]["episodes"] == 4


@pytest.mark.parametrize(("sig", "code", "word"), [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")])  # fmt: skip
def test_a_signal_ends_calibration_keeping_every_finished_episode(tmp_path, sig, code, word):
    out = tmp_path / "c"
    p = calibration(*GRID, "--episodes", "4", "--out", str(out), "--episode-timeout", "0",
                    FAULT_HANG_SEED="5")  # fmt: skip
    assert wait_for(lambda: (out / "episodes.csv").exists() and len(rows(out)) == 2, 180)
    p.send_signal(sig)
    _, err = p.communicate(timeout=30)
    assert p.returncode == code and "Traceback" not in err
    assert f"{word}; {out}/episodes.csv keeps the finished episodes" in err
    assert len(list((out / "samples").glob("*.npz"))) == 2


def test_a_bad_out_is_refused_before_any_episode(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    with pytest.raises(SystemExit) as stop:
        calibrate.main([*GRID, "--episodes", "100", "--out", str(tmp_path / "file")])
    assert stop.value.code == 2
    assert f"--out '{tmp_path / 'file'}' cannot be used as a directory" in capsys.readouterr().err


def test_failed_episodes_are_named_with_their_error(capsys):
    code = calibrate.main(["--policy", "fault_policies:Predicts", "--option", "hang_seed=3",
                           "--alpha", "0.9", "--seed", "3", "--episodes", "2",
                           "--episode-timeout", "1", "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1
    assert ("episode fault_policies:Predicts[hang_seed=3] α 0.9 paper-3r2o seed 3 failed: "
            "EpisodeTimeout: the episode ran longer than the episode timeout of 1 s") in err  # fmt: skip
    assert "1 episode(s) failed and were left out of the coverage" in err


def test_overrides_reach_the_scenario_and_name_it():
    row = calibrate.run("fault_policies:Predicts", 0.9, seed=3, episodes=1,
                        overrides={"max_steps": np.int64(10)}).rows[0]  # fmt: skip
    assert row["scenario"] == "paper-3r2o[max_steps=10]"
    with pytest.raises(ValueError, match=r"overrides must be a dict of Scenario fields, got \[1\]"):
        calibrate.run("mpc", 0.9, episodes=1, overrides=[1])
