"""Fine-tuning: ``--init CHECKPOINT`` starts a run from a checkpoint's network."""

import json

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecNormalize

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.__main__ import main as ppo_main
from baselines.ppo.features import FeatureConfig
from baselines.ppo.training import (
    InitError,
    TrainConfig,
    make_model,
    make_vec_env,
    train,
    warm_start,
)

TINY = dict(copies=1, n_steps=64, batch_size=96, n_epochs=1, net_arch=(16,), eval_episodes=1)


@pytest.fixture(scope="module")
def start(tmp_path_factory):
    """A 1000-step run on paper-3r2o with seed 5: the checkpoint to start from."""
    out = tmp_path_factory.mktemp("start")
    config = TrainConfig(scenarios=("paper-3r2o",), timesteps=1000, eval_every=1000, seed=5,
                         **TINY)  # fmt: skip
    train(config, out, command="the start", progress=False)
    return out


def weights(model):
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


def fresh(config):
    env = make_vec_env(config)
    return make_model(config, env), env


def test_warm_start_loads_the_checkpoint_network_over_random_weights(start):
    config = TrainConfig(scenarios=("paper-3r2o",), init=str(start), **TINY)
    model, env = fresh(config)
    before = weights(model)
    loaded = warm_start(model, env, config)
    env.close()
    saved = weights(checkpoints.load(start).model)
    for got, want in zip(weights(model), saved, strict=True):
        np.testing.assert_array_equal(got, want)
    assert not all(np.array_equal(a, b) for a, b in zip(before, saved, strict=True))
    assert loaded.meta["training"]["command"] == "the start"
    assert loaded.meta["training"]["config"]["seed"] == 5


def test_a_fine_tuned_checkpoint_records_how_its_start_was_trained(start, tmp_path):
    config = TrainConfig(scenarios=("paper-3r2o",), timesteps=500, eval_every=500,
                         init=start, **TINY)  # fmt: skip
    train(config, tmp_path, command="the fine-tuning", progress=False)
    training = json.loads((tmp_path / checkpoints.META).read_text())["training"]
    assert training["command"] == "the fine-tuning"
    assert training["config"]["init"] == str(start)  # a Path is recorded as its string
    assert training["init"]["command"] == "the start"
    assert training["stage"] == 1 and training["timesteps"] >= 500
    before = training["init"]["total_timesteps"]
    assert training["total_timesteps"] == before + training["timesteps"]
    assert training["total_wall_time_s"] > training["init"]["total_wall_time_s"]


def test_a_fine_tuned_curve_continues_its_start(start, tmp_path):
    config = TrainConfig(scenarios=("paper-3r2o",), timesteps=500, eval_every=250,
                         init=start, **TINY)  # fmt: skip
    train(config, tmp_path, progress=False)
    started_at = checkpoints.load(start).meta["training"]["total_timesteps"]
    first = checkpoints.read_curve(
        start / checkpoints.CURVE, up_to=started_at
    )  # not what came after
    curve = checkpoints.read_curve(tmp_path / checkpoints.CURVE)
    assert str(curve[: len(first)]) == str(first)  # NaN != NaN: compare as text
    assert {p["stage"] for p in first} == {0}
    later = curve[len(first) :]
    assert later and {p["stage"] for p in later} == {1}
    steps = [p["timesteps"] for p in curve]
    assert steps == sorted(steps) and later[0]["timesteps"] > first[-1]["timesteps"]
    assert (tmp_path / "curve.png").read_bytes()[:4] == b"\x89PNG"


def test_the_cli_refuses_a_start_with_another_network_naming_it(start, tmp_path, capsys):
    code = ppo_main(["train", "--init", str(start), "--scenario", "paper-3r2o", "--net-arch",
                     "128", "128", "--timesteps", "100", "--out", str(tmp_path), "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and f"--init checkpoint {str(start)!r} has another network" in err
    assert "net_arch [128, 128]" in err and not (tmp_path / checkpoints.MODEL).exists()


def test_a_start_with_other_features_is_refused_naming_both(start):
    other = FeatureConfig(horizon=2.0)
    config = TrainConfig(scenarios=("paper-3r2o",), init=str(start), features=other, **TINY)
    with pytest.raises(InitError, match=r"has features .*horizon=3.0.*, this run .*horizon=2.0"):
        warm_start(*fresh(config), config)


def test_a_normalised_run_cannot_start_from_an_unnormalised_checkpoint(start):
    config = TrainConfig(scenarios=("paper-3r2o",), init=str(start), normalize=True, **TINY)
    env = VecNormalize(make_vec_env(config))
    with pytest.raises(InitError, match="has normalize=False, this run normalize=True"):
        warm_start(make_model(config, env), env, config)


def test_a_missing_start_exits_2_naming_the_path(tmp_path, capsys):
    missing = tmp_path / "nothing"
    code = ppo_main(["train", "--init", str(missing), "--scenario", "paper-3r2o",
                     "--timesteps", "100", "--out", str(tmp_path / "out"), "--quiet"])  # fmt: skip
    assert code == 2
    assert f"--init: PPO checkpoint {str(missing)!r} does not exist" in capsys.readouterr().err
