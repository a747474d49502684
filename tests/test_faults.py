"""Faults for real, in subprocesses: concurrent writers, hanging policies and time-outs,
SIGINT and SIGTERM during a hang, a full filesystem, resumes made otherwise, an unwritable
training directory, an unplaceable seed, and the harness from stdin."""

import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from faults_common import (
    ENV,
    ROOT,
    SHORT,
    alive,
    finish,
    hang_sweep,
    harness,
    rows,
    started,
    wait_for,
)

import riskenv
import riskenv.report
from riskenv.evaluate import Evaluation, main, run
from riskenv.scenarios.placement import sample_layout
from riskenv.sweep import PolicyEntry, Sweep

# --------------------------------------------------------------------------- writers


def test_a_second_run_into_a_busy_directory_exits_2_naming_the_holder(tmp_path):
    out = tmp_path / "out"
    first = harness("--policy", "fault_policies:Hangs", "--seed", "0", "--out", str(out),
                    "--episode-timeout", "0", *SHORT)  # fmt: skip
    try:
        assert wait_for(lambda: (out / ".lock").exists() and (out / ".lock").read_text().strip())
        second = harness("--policy", "random", "--out", str(out), "--resume", *SHORT)
        code, _, err = finish(second)
        assert code == 2
        assert f"is in use by another run (PID {first.pid})" in err
        assert "Traceback" not in err
    finally:
        first.send_signal(signal.SIGTERM)
        code, _, err = finish(first)
    assert code == 143 and "terminated" in err
    third = harness("--policy", "random", "--out", str(out), "--resume", *SHORT)
    assert finish(third)[0] == 0  # the lock went with its holder
    assert [r["policy"] for r in rows(out)] == ["random"]


# ------------------------------------------------------------------- hangs and signals


@pytest.mark.parametrize(("policy", "workers"), [("Hangs", "2"), ("Spins", "1")])
def test_a_hanging_episode_times_out_and_the_run_goes_on(tmp_path, policy, workers):
    out = tmp_path / "out"
    code, _, err = finish(harness(
        "--policy", f"fault_policies:{policy}", "--seed", "0", "--episodes", "3",
        "--episode-timeout", "2", "--workers", workers, "--out", str(out), *SHORT,
    ))  # fmt: skip
    assert code == 1 and "Traceback" not in err
    errors = {r["seed"]: r["error"] for r in rows(out)}
    assert errors["0"].startswith("EpisodeTimeout: the episode ran longer than the episode "
                                  "timeout of 2 s")  # fmt: skip
    assert errors["1"] == errors["2"] == ""  # a fresh worker ran the rest


@pytest.mark.parametrize("workers", ["1", "2"])
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_ends_a_hanging_run_in_seconds_keeping_the_finished_episodes(
    tmp_path, workers, sig, code
):
    out, log = tmp_path / "out", tmp_path / "pids"
    process = harness("--sweep", str(hang_sweep(tmp_path, log)), "--workers", workers,
                      "--out", str(out), "--episode-timeout", "0", "--quiet")  # fmt: skip
    assert wait_for(lambda: started(log, 1)), "the hanging episode never started"
    assert wait_for(lambda: len(rows(out)) == 3)  # random's three episodes are in
    sent = time.monotonic()
    process.send_signal(sig)
    returned, _, err = finish(process, timeout=30)
    assert time.monotonic() - sent < 10
    assert returned == code and "Traceback" not in err
    assert "episodes.csv keeps the finished episodes" in err
    assert [r["policy"] for r in rows(out)] == ["random"] * 3
    pids = {int(line.split()[0]) for line in log.read_text().splitlines()}
    assert wait_for(lambda: not any(alive(p) for p in pids), 10), "a worker outlived the run"


# ---------------------------------------------------------------------- a full disk


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A 300 KB tmpfs, where this test may mount one (root on Linux)."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mount)],
                          capture_output=True, check=False)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_disk_is_a_message_and_resume_finishes_the_run(tiny_tmpfs):
    (tiny_tmpfs / "filler").write_bytes(b"\0" * 200_000)
    out = tiny_tmpfs / "out"
    argv = ["--policy", "random", "--episodes", "60", "--out", str(out), *SHORT]
    code, _, err = finish(harness(*argv))
    assert code == 1 and "Traceback" not in err
    assert "No space left on device" in err and "--resume" in err
    kept = rows(out)  # whole rows only, each with its trajectory
    assert 0 < len(kept) < 60 and all(r["error"] == "" for r in kept)
    (tiny_tmpfs / "filler").unlink()
    code, _, err = finish(harness(*argv, "--resume"))
    assert code == 0, err
    assert sorted(int(r["seed"]) for r in rows(out)) == list(range(7, 67))


def test_a_read_only_directory_exits_2_before_running(tiny_tmpfs):
    subprocess.run(["mount", "-o", "remount,ro", str(tiny_tmpfs)], check=True)
    try:
        code, _, err = finish(harness("--policy", "random", "--out", str(tiny_tmpfs / "o"), *SHORT))
        assert code == 2 and "cannot be used as a directory: Read-only file system" in err
        ppo = subprocess.run(
            [sys.executable, "-m", "baselines.ppo", "train", "--out", str(tiny_tmpfs / "ppo"),
             "--timesteps", "64"],
            cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
        assert ppo.returncode == 2, ppo.stderr
        assert "--out" in ppo.stderr and "Read-only file system" in ppo.stderr
    finally:
        subprocess.run(["mount", "-o", "remount,rw", str(tiny_tmpfs)], check=False)


def test_ppo_train_checks_out_before_training():
    started_at = time.monotonic()
    ppo = subprocess.run(
        [sys.executable, "-m", "baselines.ppo", "train", "--out", "/proc/riskenv-ppo"],
        cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert ppo.returncode == 2 and "Traceback" not in ppo.stderr
    assert "--out '/proc/riskenv-ppo' cannot be used as a directory" in ppo.stderr
    assert time.monotonic() - started_at < 60  # no training ran


# ------------------------------------------------------------------------- resume


def labelled_sweep(tmp_path, gain):
    path = tmp_path / f"sweep-{gain}.toml"
    path.write_text(f"""seeds = [3, 4]
[[policy]]
name = "sweep_policies:Steady"
options = {{gain = {gain}}}
label = "steady"
[[scenario]]
name = "paper-3r2o"
overrides = {{max_steps = 8}}
""")
    return str(path)


def test_a_resume_with_other_policy_options_exits_2_naming_the_key(tmp_path, capsys):
    out = str(tmp_path / "out")
    assert main(["--sweep", labelled_sweep(tmp_path, 0.5), "--out", out, "--quiet"]) == 0
    before = (Path(out) / "episodes.csv").read_text()
    with pytest.raises(SystemExit) as exit_:
        main(["--sweep", labelled_sweep(tmp_path, 0.8), "--out", out, "--resume", "--quiet"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert "holds episodes of policy row 'steady' with other settings" in err
    assert "options.gain=0.5 there, 0.8 now" in err
    assert (Path(out) / "episodes.csv").read_text() == before


def test_an_old_directory_without_policies_json_still_resumes(tmp_path):
    out = tmp_path / "out"
    assert main(["--sweep", labelled_sweep(tmp_path, 0.5), "--out", str(out), "--quiet"]) == 0
    (out / "policies.json").unlink()
    assert main(["--sweep", labelled_sweep(tmp_path, 0.5), "--out", str(out), "--resume",
                 "--quiet"]) == 0  # fmt: skip
    assert (out / "policies.json").is_file()


def test_a_corrupt_scenarios_json_exits_2_naming_it(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--policy", "random", "--out", str(out), *SHORT]) == 0
    (out / "scenarios.json").write_text("{not json")
    with pytest.raises(SystemExit) as exit_:
        main(["--policy", "random", "--out", str(out), "--resume", *SHORT])
    assert exit_.value.code == 2
    assert f"{out / 'scenarios.json'} cannot be read" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("cells", "message"),
    [
        ({"success": "yes"}, "success must be True or False, got 'yes'"),
        ({"collisions": "-1"}, "collisions must be a finite number >= 0 or empty, got '-1'"),
        ({"mpc_solves": "nan"}, "mpc_solves must be a finite number >= 0 or empty, got 'nan'"),
        ({"mpc_solves": ""}, "mpc_solves is empty in an episode without an error"),
        ({"collisions": "1.5"}, "collisions must be a whole count, got '1.5'"),
        ({"safety_interventions": "0.5"}, "safety_interventions must be a whole count, got '0.5'"),
        ({"seed": "x"}, "invalid literal for int()"),
        ({"alpha": "1.5"}, "alpha must lie in (0, 1) or be empty, got '1.5'"),
    ],
)
def test_invalid_csv_cells_are_refused_naming_file_and_line(tmp_path, capsys, cells, message):
    out = tmp_path / "out"
    assert main(["--policy", "random", "--episodes", "2", "--out", str(out), *SHORT]) == 0
    table = rows(out)
    table[1].update(cells)
    with open(out / "episodes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    with pytest.raises(SystemExit) as exit_:
        riskenv.report.main([str(out)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert f"{out / 'episodes.csv'}:3: malformed row:" in err and message in err


# ------------------------------------------------------------------ names and grids


def test_rows_whose_names_differ_in_non_ascii_get_their_own_files(tmp_path):
    scenario = riskenv.scenarios.get("paper-3r2o").replace(max_steps=5)
    entries = (PolicyEntry("random", (), "run-α"), PolicyEntry("random", (), "run-β"),
               PolicyEntry("random", (), "r" * 300))  # fmt: skip
    results = run(sweep=Sweep(entries, (scenario,), (7,)), out=tmp_path)
    files = sorted(p.name for p in (tmp_path / "trajectories").iterdir())
    assert len(files) == 3 and all(len(f) < 160 for f in files)
    assert len(results.rows) == 3


def test_a_huge_episode_count_starts_at_once_and_stops_on_ctrl_c(tmp_path):
    out = tmp_path / "out"
    process = harness("--policy", "random", "--episodes", "1000000000", "--out", str(out),
                      "--max-steps", "1", "--quiet")  # fmt: skip
    assert wait_for(lambda: (out / "episodes.csv").exists() and len(rows(out)) >= 3, 60)
    process.send_signal(signal.SIGINT)
    code, _, err = finish(process, timeout=30)
    assert code == 130 and "Traceback" not in err and "MemoryError" not in err


# -------------------------------------------------------------- placement, scripts


def placement_stream(seed):
    """The placement generator of env.reset(seed=seed)."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0].spawn(3)[0])


def test_every_seed_places_paper_5r4o_52193_deterministically():
    sc = riskenv.scenarios.get("paper-5r4o")
    env = riskenv.parallel_env("paper-5r4o")
    first, _ = env.reset(seed=52193)
    again, _ = env.reset(seed=52193)
    assert all(np.array_equal(first[a], again[a]) for a in first)
    layout, restarts = sample_layout(sc, placement_stream(52193))
    assert restarts == 1  # the first layout jammed; the restart placed it
    riskenv.scenarios.placement.check_layout(layout, *sc.geometry, sc.obstacle_max_speed)


def test_seeds_that_placed_at_once_keep_their_layout():
    sc = riskenv.scenarios.get("paper-3r2o")
    layout, restarts = sample_layout(sc, placement_stream(7))
    assert restarts == 0
    np.testing.assert_array_equal(
        layout.starts, sc.placement.sample(sc, placement_stream(7)).starts
    )


SCRIPT = """
from riskenv.evaluate import run
results = run(policies=["random"], episodes=4, workers=2, overrides={"max_steps": 5})
print("errors", [e.error for e in results.episodes], results.rows[0]["episodes"])
"""


@pytest.mark.parametrize("how", ["stdin", "script", "-c"])
def test_two_workers_run_from_stdin_a_script_without_guard_and_python_c(tmp_path, how):
    if how == "stdin":
        argv, feed = [sys.executable, "-"], SCRIPT
    elif how == "script":
        (tmp_path / "unguarded.py").write_text(SCRIPT)
        argv, feed = [sys.executable, str(tmp_path / "unguarded.py")], None
    else:
        argv, feed = [sys.executable, "-c", SCRIPT], None
    done = subprocess.run(argv, input=feed, capture_output=True, text=True, cwd=tmp_path,
                          env=ENV, timeout=180, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "errors ['', '', '', ''] 4" in done.stdout


# ------------------------------------------------------------------ bad input, fast


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--resume", "--overwrite", "--out", "{tmp}"], "--resume and --overwrite contradict"),
        (["--scenario", ""], "--scenario must not be empty, got ''"),
        (["--policy", " "], "--policy must not be empty, got ' '"),
        (["--out", ""], "--out must not be empty"),
        (["--policy", "os:getcwd"], "policy 'os:getcwd' builds a str, not a policy"),
        (["--max-steps", "10000000"], "max-steps must be at most 1000000"),
        (["--episode-timeout", "-1"], "episode-timeout must be a number of seconds >= 0"),
        (["--out", "/proc/riskenv"], "--out '/proc/riskenv' cannot be used as a directory"),
    ],
)
def test_contradictory_or_empty_cli_values_exit_2(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main([a.replace("{tmp}", str(tmp_path)) for a in argv] + ["--quiet"])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"alphas": "0.9"}, "alphas must be a number or a list of numbers, got '0.9'"),
        ({"sweep": "examples/sweep.toml", "policies": ["random"]}, "leave out policies"),
        ({"episodes": "3"}, "episodes must be an integer >= 1, got '3'"),
        ({"policies": [3]}, "policies must be a policy name or a list of names, got [3]"),
        ({"plot": "yes"}, "plot must be True or False, got 'yes'"),
        ({"episode_timeout": -1}, "episode_timeout must be a number of seconds > 0"),
        ({"overrides": {"v_max": 1e9}}, "v_max must be a number in (0, 100], got 1000000000.0"),
    ],
)
def test_run_checks_its_argument_types_and_conflicts(kwargs, message):
    with pytest.raises(ValueError) as err:
        run(**{"policies": ["random"], **kwargs})
    assert message in str(err.value)


def test_an_evaluation_checks_its_options_before_reading_them():
    with pytest.raises(ValueError, match=r"options must be a dict of policy options, got \[\("):
        Evaluation(policies=("random",), options=[("horizon", 4)])


@pytest.mark.parametrize(
    "kind", ["bool", "bool-list", "complex", "str", "datetime", "datetime64", "object", "none"]
)
def test_actions_that_are_not_real_numbers_fail_naming_the_agent(kind):
    from riskenv.episodes.loop import run_episode
    from riskenv.episodes.records import EpisodeTask

    sc = riskenv.scenarios.get("paper-3r2o").replace(max_steps=3)
    task = EpisodeTask("fault_policies:BadAction", 0.9, sc, 7, options=(("kind", kind),))
    error = run_episode(task).record.error
    assert error.startswith("ValueError: action for robot_0 must be real numbers (vx, vy) in m/s")
