"""Results fit for a person: a short repr, and scenarios named by their overrides."""

import csv
import json
import re

import pytest

import riskenv
from riskenv import scenarios
from riskenv.evaluate import run

FAST = {"max_steps": 6}


def test_the_repr_is_the_counts_then_the_table():
    results = run(policies=["random"], episodes=2, overrides=FAST)
    first, *table = repr(results).splitlines()
    assert first == "<Results: 1 rows, 2 episodes, 0 failed, 2 run now>"
    assert "\n".join(table) == results.table()
    assert len(repr(results)) < 2_000  # not the trajectories (print(run(...)) was 100s of KB)


def test_the_repr_counts_resumed_episodes_and_files(tmp_path):
    run(policies=["random"], episodes=2, overrides=FAST, out=tmp_path)
    again = run(policies=["random"], episodes=3, overrides=FAST, out=tmp_path, resume=True)
    first = repr(again).splitlines()[0]
    assert first == "<Results: 1 rows, 3 episodes, 0 failed, 1 run now, 2 resumed, 2 files written>"


def test_a_scenario_with_overrides_is_named_by_them_everywhere(tmp_path):
    results = run(policies=["random"], overrides={"sigma_meas": 0.5, "max_steps": 6}, out=tmp_path)
    name = "paper-3r2o[sigma_meas=0.5,max_steps=6]"
    assert results.rows[0]["scenario"] == results.scenario.name == name
    assert f"| random | {name} |" in results.table()
    with open(tmp_path / "episodes.csv", newline="") as f:
        assert [r["scenario"] for r in csv.DictReader(f)] == [name]
    with open(tmp_path / "summary.csv", newline="") as f:
        assert [r["scenario"] for r in csv.DictReader(f)] == [name]
    meta = json.loads((tmp_path / "results.json").read_text())["meta"]
    assert list(meta["scenarios"]) == [name] and meta["scenarios"][name]["sigma_meas"] == 0.5
    assert list(json.loads((tmp_path / "scenarios.json").read_text())) == [name]
    (npz,) = (tmp_path / "trajectories").iterdir()
    assert re.fullmatch(
        r"random_anone_paper-3r2o-sigma_meas-0\.5-max_steps-6-~[0-9a-f]{8}_s7-[0-9a-f]{8}"
        r"\.npz",
        npz.name,
    )  # a slug and hashes: no two rows share a file


def test_the_name_lists_every_difference_from_the_preset_once():
    base = scenarios.get("paper-3r2o")
    short = scenarios.overridden(base, {"max_steps": 30})
    assert short.name == "paper-3r2o[max_steps=30]"
    assert scenarios.overridden(short, {"sigma_meas": 0.5}).name == "paper-3r2o[sigma_meas=0.5,max_steps=30]"  # fmt: skip
    assert scenarios.overridden(short, {"max_steps": 40}).name == "paper-3r2o[max_steps=40]"
    assert scenarios.overridden(short, {"max_steps": 300}).name == "paper-3r2o"  # the preset's
    assert scenarios.overridden(base, {"seed": 3}).name == "paper-3r2o"  # seeds are per episode
    assert scenarios.overridden(base, {"max_steps": 30, "name": "mine"}).name == "mine"
    wide = scenarios.overridden(scenarios.get("crossing"), {"workspace": (14, 14)})
    assert wide.name == "crossing[workspace=(14.0,14.0)]"
    assert (
        riskenv.parallel_env("circle-20", max_steps=50).scenario.name == "circle-20[max_steps=50]"
    )
    with pytest.raises(ValueError, match=r"unknown scenario field\(s\) 'sigma'"):
        scenarios.overridden(base, {"sigma": 0.5})
