"""Training end to end: a smoke run writes a checkpoint that acts through the harness."""

import json

import numpy as np
import pytest

import riskenv
from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.__main__ import main as ppo_main
from baselines.ppo.policy import PPOPolicy
from baselines.ppo.training import EvalAndCheckpoint, TrainConfig, train
from riskenv import evaluate

TINY = dict(copies=1, n_steps=64, batch_size=96, n_epochs=1, net_arch=(16,), eval_episodes=1)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """A 3000-step run on paper-3r2o, evaluated every 1500 steps."""
    out = tmp_path_factory.mktemp("smoke")
    config = TrainConfig(scenarios=("paper-3r2o",), timesteps=3000, eval_every=1500, **TINY)
    train(config, out, command="smoke", progress=False)
    return out


def test_a_smoke_run_writes_a_checkpoint_with_how_it_was_trained(smoke):
    for name in ("model.zip", "checkpoint.json", "curve.csv", "curve.png", "last/model.zip"):
        assert (smoke / name).is_file(), name
    assert (smoke / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta = json.loads((smoke / "checkpoint.json").read_text())
    assert meta["format"] == checkpoints.FORMAT and meta["normalize"] is False
    training = meta["training"]
    assert training["command"] == "smoke" and training["config"]["seed"] == 0
    assert {"torch", "stable-baselines3", "riskenv"} <= set(training["versions"])
    curve = (smoke / "curve.csv").read_text().splitlines()
    steps = [int(line.split(",")[0]) for line in curve[1:]]
    assert curve[0].startswith("timesteps,") and steps == sorted(steps) and steps[0] >= 1500
    assert meta["training"]["evaluation"]["scenario"] == "paper-3r2o"
    last = json.loads((smoke / "last" / "checkpoint.json").read_text())["training"]
    final = curve[-1].split(",")
    assert last["timesteps"] == int(final[0])  # last/ holds the newest, with its validation
    assert last["evaluation"]["success_rate"] == float(final[2])


def test_the_smoke_checkpoint_acts_through_the_harness(smoke):
    results = evaluate.run(["ppo"], options={"checkpoint": str(smoke)}, episodes=2,
                           overrides={"max_steps": 15})  # fmt: skip
    label = f'ppo[checkpoint="{smoke}"]'  # another checkpoint is another row
    assert [row["policy"] for row in results.rows] == [label]
    assert len(results.episodes) == 2 and not any(r.error for r in results.episodes)
    assert results.meta["options"] == {label: {"checkpoint": str(smoke)}}


def test_a_checkpoint_path_object_is_recorded_as_its_string(smoke, tmp_path):
    results = evaluate.run(["ppo"], options={"checkpoint": smoke}, out=tmp_path,
                           overrides={"max_steps": 3})  # fmt: skip
    assert (tmp_path / "results.json").is_file()
    assert results.rows[0]["policy"] == f'ppo[checkpoint="{smoke}"]'


def test_the_harness_cli_takes_a_checkpoint(smoke, capsys):
    code = evaluate.main(["--policy", "ppo", "--checkpoint", str(smoke), "--max-steps", "5",
                          "--quiet"])  # fmt: skip
    assert code == 0 and f'| ppo[checkpoint="{smoke}"] |' in capsys.readouterr().out


def test_training_reproduces_with_its_seed(smoke, tmp_path):
    config = TrainConfig(scenarios=("paper-3r2o",), timesteps=3000, eval_every=1500, **TINY)
    train(config, tmp_path, command="again", progress=False)
    first, again = PPOPolicy(smoke).checkpoint.model, PPOPolicy(tmp_path).checkpoint.model
    for a, b in zip(first.policy.parameters(), again.policy.parameters(), strict=True):
        np.testing.assert_array_equal(a.detach().numpy(), b.detach().numpy())


def test_the_cli_trains_the_single_agent_view_with_normalisation(tmp_path):
    out = tmp_path / "single"
    code = ppo_main(["train", "--single-agent", "--normalize", "--scenario", "paper-3r2o",
                     "--timesteps", "1200", "--copies", "2", "--eval-every", "1200",
                     "--eval-episodes", "1", "--seed", "3", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0 and (out / checkpoints.NORMALIZER).is_file()
    loaded = checkpoints.load(out)
    assert loaded.normalizer is not None and loaded.normalizer.training is False
    assert loaded.meta["training"]["config"]["single_agent"] is True
    results = evaluate.run(["ppo"], options={"checkpoint": str(out)}, overrides={"max_steps": 5})
    assert not results.episodes[0].error


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--scenario", "nowhere"], "unknown scenario 'nowhere'"),
        (["--timesteps", "0"], "timesteps must be an integer >= 1, got 0"),
        (["--copies", "-2"], "copies must be an integer >= 1, got -2"),
        (["--n-epochs", "0"], "n_epochs must be an integer >= 1, got 0"),
        (["--seed", "-1"], "seed must be an integer >= 0, got -1"),
        (["--single-agent", "--others", "nosuch"], "unknown policy 'nosuch'"),
        (["--collision-weight", "5"], "collision_weight must be a number <= 0, got 5.0"),
        (["--proximity-weight", "-1"], "weight must be a number >= 0, got -1.0"),
        (
            ["--scenario", "paper-3r2o", "--eval-scenario", "crossing", "--batch-size", "0"],
            "batch_size must be an integer >= 1, got 0",
        ),
    ],
)
def test_bad_training_arguments_exit_2_naming_the_value(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exited:
        ppo_main(["train", "--out", str(tmp_path / "x"), *argv])
    assert exited.value.code == 2 and message in capsys.readouterr().err


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit):
        ppo_main(["train", "--out", str(tmp_path / "file")])
    assert "exists and is not a directory" in capsys.readouterr().err


def test_scenarios_with_different_speeds_are_refused_up_front(monkeypatch):
    fast = riskenv.scenarios.get("paper-3r2o").replace(name="fast-3r2o", v_max=2.0)
    monkeypatch.setitem(riskenv.scenarios._PRESETS, "fast-3r2o", lambda: fast)
    with pytest.raises(ValueError, match="every scenario must share one v_max"):
        TrainConfig(scenarios=("paper-3r2o", "fast-3r2o"))


def test_evaluations_happen_once_per_crossing_even_below_one_vector_step(tmp_path):
    config = TrainConfig(scenarios=("paper-3r2o",), eval_every=10)
    callback = EvalAndCheckpoint(config, tmp_path, "")
    calls = []
    callback.evaluate = lambda: calls.append(callback.num_timesteps)
    for step in range(1, 6):  # 36 slots: 36 robot-steps per vector step
        callback.num_timesteps = 36 * step
        callback._on_step()
    assert calls == [36, 72, 108, 144, 180] and callback.next_eval == 190


def test_model_selection_takes_the_worst_scene():
    from baselines.ppo.training import worst_of

    per_scene = {
        "paper-3r2o": {"success_rate": 0.9, "collision_rate": 0.05, "mean_time_s": 9.0},
        "circle-8": {"success_rate": 0.4, "collision_rate": 0.5, "mean_time_s": float("nan")},
        "crossing": {"success_rate": 0.7, "collision_rate": 0.2, "mean_time_s": 11.0},
    }
    assert worst_of(per_scene) == {"success_rate": 0.4, "collision_rate": 0.5, "mean_time_s": 10.0}


def test_validation_scenes_default_to_the_evaluation_scene():
    assert TrainConfig().validation_scenes == ("paper-3r2o",)
    assert TrainConfig(eval_scenario="crossing").validation_scenes == ("crossing",)
    chosen = TrainConfig(validate=["circle-8", "random-8r6o"])
    assert chosen.validation_scenes == ("circle-8", "random-8r6o")
    assert chosen.evaluated_on == "circle-8"
    with pytest.raises(ValueError, match="unknown scenario 'nowhere'"):
        TrainConfig(validate=("nowhere",))
