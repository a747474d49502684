"""tools/compare.py: success with Wilson intervals and contacts by kind, from episodes.csv."""

import csv

import pytest

from tools import compare

FIELDS = ("policy", "scenario", "seed", "success", "time_to_finish_s", "collisions_robot",
          "collisions_obstacle", "collisions_wall", "error")  # fmt: skip


def write(directory, rows):
    directory.mkdir()
    with open(directory / "episodes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        writer.writerows(dict(zip(FIELDS, row, strict=True)) for row in rows)
    return directory


def test_wilson_matches_hand_values():
    low, high = compare.wilson(0, 30)  # z²/(n + z²) with z = 1.95996
    assert low == 0 and high == pytest.approx(0.11351, abs=1e-5)
    low, high = compare.wilson(43, 50)
    assert (low, high) == (pytest.approx(0.7381, abs=1e-4), pytest.approx(0.9305, abs=1e-4))


def test_the_table_counts_contacts_by_kind_and_shows_failed_episodes(tmp_path):
    d = write(tmp_path / "run", [
        ("ppo", "paper-3r2o", 1, "True", "10.0", 0, 0, 0, ""),
        ("ppo", "paper-3r2o", 2, "False", "nan", 1, 2, 0, ""),
        ("ppo", "paper-3r2o", 3, "True", "12.0", 0, 0, 1, ""),
        ("ppo", "paper-3r2o", 4, "False", "nan", 0, 0, 0, "ValueError: boom"),
        ("mpc", "paper-3r2o", 1, "True", "9.0", 0, 0, 0, ""),
    ])  # fmt: skip
    lines = compare.table([d]).splitlines()
    low, high = compare.wilson(2, 3)
    assert lines[2] == (f"| ppo | paper-3r2o | 66.7% [{100 * low:.1f}, {100 * high:.1f}] "
                        "| 1 / 2 / 1 | 11.00 ± 12.71 | 3 (1 failed) |")  # fmt: skip
    assert lines[3].startswith("| mpc | paper-3r2o | 100.0% [") and "| 9.00 ± nan | 1 |" in lines[3]


def test_a_directory_without_episodes_is_named(tmp_path):
    with pytest.raises(SystemExit, match=f"{tmp_path} has no episodes.csv"):
        compare.table([tmp_path])
