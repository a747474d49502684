"""The evaluation harness's output files: results.json, episodes.csv, trajectories,
figures and their permissions."""

import csv
import json
import os
import re

import numpy as np
import pytest
from test_evaluate import CI_KEYS, DOCUMENTED_ROW_KEYS, FAST, TAGGED

import riskenv
from riskenv.evaluate import main, run


def no_nan(name):
    raise AssertionError(f"results.json must be strict JSON, found {name}")


def test_output_files_get_the_usual_permissions(tmp_path):
    run(policies=["random"], overrides=FAST, out=tmp_path)
    mask = os.umask(0)
    os.umask(mask)
    for name in ("results.json", "episodes.csv"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~mask


def test_cli_out_writes_results_episodes_and_trajectories(tmp_path, capsys):
    argv = ["--policy", "random", TAGGED, "--alpha", "0.9", "--episodes", "2", "--max-steps", "30",
            "--out", str(tmp_path), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    data = json.loads((tmp_path / "results.json").read_text(), parse_constant=no_nan)
    assert set(data) == {"rows", "meta"}
    assert [set(r) for r in data["rows"]] == [DOCUMENTED_ROW_KEYS | CI_KEYS] * 2
    random_row, tagged_row = data["rows"]
    assert random_row["alpha"] is None and random_row["mean_solve_ms"] is None  # NaN → null
    assert tagged_row["alpha"] == 0.9 and tagged_row["mean_solve_ms"] == pytest.approx(0.9)
    meta = data["meta"]
    assert meta["seeds"] == [7, 8] and meta["command"].endswith(
        "--max-steps 30 --out " + str(tmp_path) + " --quiet"
    )
    assert meta["versions"]["riskenv"] == riskenv.__version__ and meta["overrides"] == FAST

    with open(tmp_path / "episodes.csv", newline="") as f:
        episodes = list(csv.DictReader(f))
    assert len(episodes) == 4
    assert {"seed", "success", *(DOCUMENTED_ROW_KEYS - {"episodes", "success_rate"})} <= set(
        episodes[0]
    )
    assert [(e["policy"], e["seed"]) for e in episodes] == [
        ("random", "7"), ("random", "8"), (TAGGED, "7"), (TAGGED, "8"),
    ]  # fmt: skip
    assert episodes[0]["mean_solve_ms"] == "" and episodes[0]["mpc_solves"] == "30"
    assert float(episodes[2]["mean_solve_ms"]) == pytest.approx(0.9)

    files = sorted(p.name for p in (tmp_path / "trajectories").iterdir())
    stems = [re.sub(r"-[0-9a-f]{8}\.npz$", "", re.sub(r"~[0-9a-f]{8}", "~", f)) for f in files]
    assert stems == [
        "random_anone_paper-3r2o-max_steps-30-~_s7", "random_anone_paper-3r2o-max_steps-30-~_s8",
        "test_evaluate-Tagged~_a0.9_paper-3r2o-max_steps-30-~_s7", "test_evaluate-Tagged~_a0.9_paper-3r2o-max_steps-30-~_s8",
    ]  # fmt: skip
    with np.load(tmp_path / "trajectories" / files[2]) as npz:
        assert set(npz.files) == {
            "time", "robots", "obstacles", "goals", "arrival_time", "manoeuvres",
            "collisions", "discs",
        }  # fmt: skip
        assert npz["manoeuvres"].shape == (31, 2) and npz["manoeuvres"].dtype == np.uint8
        assert npz["robots"].shape == (31, 3, 2) and npz["obstacles"].shape == (31, 2, 2)
        assert npz["goals"].shape == (3, 2) and npz["time"][-1] == pytest.approx(6.0)
        assert npz["discs"].shape == (3, 3)  # the discs offered at the start: x, y, radius
        np.testing.assert_allclose(npz["discs"][:, :2], npz["robots"][0], atol=1e-5)
        np.testing.assert_allclose(npz["discs"][:, 2], 0.9)
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]  # renamed into place
    assert "| Policy" in capsys.readouterr().out


def test_cli_plot_writes_the_trajectory_trade_off_and_comparison_figures(tmp_path):
    argv = ["--policy", TAGGED, "random", "--alpha", "0.9", "0.99", "--max-steps", "30",
            "--out", str(tmp_path), "--plot", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert [unhashed(p) for p in pngs] == [
        "comparison_paper-3r2o-max_steps-30-~.png",
        "tradeoff_paper-3r2o-max_steps-30-~.png",
        "trajectory_random_anone_paper-3r2o-max_steps-30-~_s7.png",
        "trajectory_test_evaluate-Tagged~_a0.99_paper-3r2o-max_steps-30-~_s7.png",
        "trajectory_test_evaluate-Tagged~_a0.9_paper-3r2o-max_steps-30-~_s7.png",
    ]
    for name in pngs:
        data = (tmp_path / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000


def test_one_alpha_and_one_policy_write_no_trade_off_or_comparison_figure(tmp_path):
    run(policies=[TAGGED], overrides=FAST, out=tmp_path, plot=True)
    assert [unhashed(p.name) for p in tmp_path.glob("*.png")] == [
        "trajectory_test_evaluate-Tagged~_a0.95_paper-3r2o-max_steps-30-~_s7.png"
    ]


def unhashed(name):
    """A file name without the hashes that make it unique (riskenv.results.table.episode_stem)."""
    return re.sub(r"-[0-9a-f]{8}(\.\w+)$", r"\1", re.sub(r"~[0-9a-f]{8}", "~", name))


@pytest.mark.parametrize("sweep", [False, True])
def test_each_policy_row_is_built_once_before_its_episodes(tmp_path, monkeypatch, sweep):
    # a policy whose constructor is costly (PPO loads its checkpoint) is built once per
    # row to check it and resolve its options, then once per episode; --out adds none
    from sweep_policies import Built

    monkeypatch.setattr(Built, "BUILT", [])
    if sweep:
        path = tmp_path / "grid.toml"
        path.write_text(
            'alphas = [0.9]\nseeds = {start = 3, count = 2}\n[[policy]]\nname = "sweep_policies:Built"\n'
            '[[scenario]]\nname = "paper-3r2o"\noverrides = {max_steps = 3}\n'
        )
        run(sweep=str(path), out=tmp_path / "out", progress=False)
    else:
        run(policies=["sweep_policies:Built"], alphas=[0.9], seed=3, episodes=2,
            overrides={"max_steps": 3}, out=tmp_path / "out", progress=False)  # fmt: skip
    assert len(Built.BUILT) == 1 + 2
