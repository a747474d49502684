"""What a misbehaving policy gives is written so that the directory reads back, and the
error names the policy (issue 20, classes 3 and 8)."""

import json
import math
from pathlib import Path

import fault_policies
import numpy as np
import pytest

from riskenv import report
from riskenv.episodes.records import EpisodeRecord, record_problem
from riskenv.evaluate import main, run
from riskenv.results.dataset import DatasetError, EpisodeLog, read_episodes
from riskenv.results.files import EPISODE_COLUMNS, ERRORS_DIR, csv_line, episode_stem, record_line

SHORT = ["--max-steps", "3", "--quiet"]
NAMED = "policy 'fault_policies:BadStatistics': "


def sound(**numbers):
    base = dict(mpc_solves=3, collisions=0, collisions_robot=0, collisions_obstacle=0,
                collisions_wall=0, solver_failures=0, safety_interventions=0,
                path_length_m=1.0)  # fmt: skip
    return EpisodeRecord("p", 0.9, "s", 1, True, **{**base, **numbers})


@pytest.mark.parametrize(
    ("numbers", "problem"),
    [
        ({"solver_failures": 1.5}, "solver_failures must be a whole count, got 1.5"),
        ({"collisions": -1}, "collisions must be a finite number >= 0 or empty, got -1.0"),
        ({"mean_solve_ms": math.inf}, "mean_solve_ms must be a finite number >= 0 or empty, got inf"),
        ({"mpc_solves": math.nan}, "mpc_solves is empty in an episode without an error"),
        ({"path_length_m": "1"}, "path_length_m must be a number, got '1'"),
        ({}, None),
    ],
)  # fmt: skip
def test_record_problem_names_the_cell(numbers, problem):
    assert record_problem(sound(**numbers)) == problem


def test_an_unsound_record_is_written_as_a_failed_one_that_reads_back(tmp_path):
    line = record_line(sound(solver_failures=0.5), tmp_path)
    (tmp_path / "episodes.csv").write_text(csv_line(EPISODE_COLUMNS) + line)
    [back] = read_episodes(tmp_path / "episodes.csv")
    assert back.error == (
        "InvalidRecord: policy 'p' gave a record that cannot be kept: "
        "solver_failures must be a whole count, got 0.5"
    )
    assert not back.success and math.isnan(back.mpc_solves)


def test_a_long_error_is_cut_in_the_csv_and_kept_whole_beside_it(tmp_path):
    record = EpisodeRecord("p", None, "s", 2, False, error="E: " + "x" * 5000)
    log = EpisodeLog(tmp_path / "episodes.csv")
    log.append(record)
    log.close()
    [back] = read_episodes(tmp_path / "episodes.csv")
    side = tmp_path / ERRORS_DIR / f"{episode_stem(record)}.txt"
    assert len(back.error) == 2000
    assert back.error.endswith(f"[cut: 5003 characters in all, see {ERRORS_DIR}/{side.name}]")
    assert side.read_text() == record.error + "\n"


def test_an_error_past_the_csv_field_limit_leaves_a_directory_that_resumes_and_reports(
    tmp_path, capsys
):
    out = str(tmp_path / "o")
    argv = ["--policy", "fault_policies:LongError", "--out", out, *SHORT]
    assert main(argv) == 1
    assert main([*argv, "--resume"]) == 1  # the failed episode runs again
    assert report.main([out]) == 0
    [record] = read_episodes(tmp_path / "o" / "episodes.csv")
    assert record.error.startswith("RuntimeError: xxxx") and "[cut: 2000" in record.error
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("fractional", "its statistics() cannot be recorded: solver_failures must be a whole "
         "count, got 1.5"),
        ("negative", "its statistics() cannot be recorded: solver_failures must be a finite "
         "number >= 0 or empty, got -2.0"),
        ("missing", "its statistics() cannot be recorded: solver_failures is empty in an "
         "episode without an error"),
        ("negative-time", "statistics() gave a solve time of -0.5 s; solve_times_s must be "
         "finite numbers >= 0"),
        ("nan-time", "statistics() gave a solve time of nan s; solve_times_s must be finite "
         "numbers >= 0"),
    ],
)  # fmt: skip
def test_bad_statistics_fail_their_episode_naming_the_policy(tmp_path, kind, message):
    result = run(policies=["fault_policies:BadStatistics"], options={"kind": kind},
                 overrides={"max_steps": 3}, out=tmp_path / "o")  # fmt: skip
    assert result.episodes[0].error.startswith(f"ValueError: {NAMED}{message} (at ")
    assert read_episodes(tmp_path / "o" / "episodes.csv")[0].error == result.episodes[0].error
    meta = json.loads((tmp_path / "o" / "results.json").read_text())["meta"]
    assert meta["failed_episodes"][0]["error"] == result.episodes[0].error


@pytest.mark.parametrize("workers", [None, 2])
def test_a_base_exception_of_a_policy_fails_its_episode_only(workers):
    result = run(policies=["fault_policies:RaisesBase", "random"], workers=workers,
                 overrides={"max_steps": 3})  # fmt: skip
    errors = [e.error for e in result.episodes]
    assert errors[0].startswith("Fatal: the policy gave up (at ") and errors[1] == ""


def test_os_exit_in_the_harness_process_fails_the_episode(capsys):
    assert main(["--policy", "fault_policies:Exits", "random", *SHORT]) == 1
    err = capsys.readouterr().err
    assert "failed: ProcessExit: the policy called os._exit(0), which would end the harness" in err
    line = next(i for i, text in enumerate(Path(fault_policies.__file__).read_text().splitlines(), 1)
                if "os._exit(self.code)" in text)  # fmt: skip
    assert f"(at {fault_policies.__file__}:{line})" in err  # the policy's line, not alarm.py's


def test_an_episodes_csv_that_is_not_utf8_is_named_with_its_line(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["--policy", "random", "--episodes", "2", "--out", str(out), *SHORT]) == 0
    path = out / "episodes.csv"
    data = path.read_bytes()
    at = data.index(b"random", data.index(b"\n", data.index(b"\n") + 1))  # on line 3
    path.write_bytes(data[:at] + b"\xff" + data[at + 1 :])
    with pytest.raises(
        DatasetError, match=rf"episodes.csv:3: not UTF-8 text \(byte 0xff at offset {at}\)"
    ):
        read_episodes(path)
    with pytest.raises(SystemExit) as stop:
        main(["--policy", "random", "--out", str(out), "--resume", *SHORT])
    assert stop.value.code == 2 and "not UTF-8 text" in capsys.readouterr().err


def test_report_that_cannot_write_prints_the_table_and_exits_1(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["--policy", "random", "--out", str(out), *SHORT]) == 0
    (out / "summary.csv").unlink()
    (out / "summary.csv").mkdir()  # cannot be replaced by a file: as a read-only directory
    capsys.readouterr()
    assert report.main([str(out)]) == 1
    captured = capsys.readouterr()
    assert "| random |" in captured.out
    assert captured.err.startswith("error: cannot write the summary or figures: Is a directory")


def test_numpy_numbers_are_plain_in_the_files(tmp_path):
    result = run(policies=["random"], overrides={"max_steps": np.int64(3)}, out=tmp_path / "o")
    assert result.rows[0]["scenario"] == "paper-3r2o[max_steps=3]"
