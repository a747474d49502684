"""Behaviour cloning (baselines/ppo/recording.py, cloning.py, ``python -m baselines.ppo imitate``)."""

import json

import numpy as np
import pytest

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo import recording
from baselines.ppo.__main__ import main as ppo_main
from baselines.ppo.cloning import WIDE, ImitateConfig, fit
from baselines.ppo.extractor import extractor_of
from baselines.ppo.features import FeatureConfig, goal_frame
from baselines.ppo.policy import PPOPolicy
from baselines.ppo.training import make_model, make_vec_env
from riskenv import RiskNavEnv, scenarios

LONE = ("random-1r0o",)  # one robot, no obstacles: the expert drives straight to the goal


class TowardAndLeft:
    """An expert commanding 0.5 m/s toward the goal plus 0.25 m/s to its left."""

    def reset(self, env, seed=None):
        self.layout = env.unwrapped.observation_layout

    def act(self, observations):
        out = {}
        for agent, obs in observations.items():
            seen = self.layout.decode(obs)
            u = (seen.goal - seen.position) / np.hypot(*(seen.goal - seen.position))
            out[agent] = (0.5 * u + 0.25 * np.array([-u[1], u[0]])).astype(np.float32)
        return out


def test_the_recorder_labels_the_expert_command_in_the_goal_frame():
    env = RiskNavEnv(scenarios.get("circle-3"))
    obs, _ = env.reset(seed=1)
    recorder = recording.ExpertRecorder(TowardAndLeft(), WIDE)
    recorder.reset(env, 1)
    commands = recorder.act(obs)
    np.testing.assert_allclose(recorder.actions[0], [[0.5, 0.25]] * 3, atol=1e-6)
    assert recorder.features[0].shape == (3, WIDE.size)
    seen = env.observation_layout.decode(obs["robot_2"])
    frame = goal_frame(seen.position, seen.goal)
    np.testing.assert_allclose(frame.T @ recorder.actions[0][2], commands["robot_2"], atol=1e-6)


@pytest.fixture(scope="module")
def lone():
    """mpc driving a lone robot to its goal: about 600 labelled steps."""
    return recording.record(600, seed=0, names=LONE, config=WIDE)


def test_a_recorded_dataset_holds_whole_episodes_of_the_plan(lone, tmp_path):
    n = len(lone["actions"])
    assert n >= 600 and lone["features"].shape == (n, WIDE.size)
    assert list(np.unique(lone["episode"])) == list(range(len(lone["seeds"])))
    assert set(lone["scenarios"]) == set(LONE) and lone["success"].all()
    assert np.abs(lone["actions"]).max() <= 1.0
    first = recording.episode_plan(0, 0, LONE)
    assert (str(lone["scenarios"][0]), int(lone["seeds"][0])) == first
    path = recording.save(tmp_path / "d.npz", lone)
    again = recording.load(path, WIDE)
    np.testing.assert_array_equal(again["features"], lone["features"])
    with pytest.raises(ValueError, match=r"^dataset '.*d.npz' has features FeatureConfig\("):
        recording.load(path, FeatureConfig())


def test_the_mix_draws_every_family_within_its_ranges():
    names = [recording.episode_plan(3, i)[0] for i in range(300)]
    assert {n.split("-")[0] for n in names} == {"random", "circle", "crossing"}
    robots = [scenarios.get(n).n_robots for n in names if not n.startswith("crossing")]
    obstacles = [scenarios.get(n).n_obstacles for n in names if n.startswith("random")]
    assert (min(robots), max(robots)) == (2, 8) and (min(obstacles), max(obstacles)) == (0, 6)
    assert names == [recording.episode_plan(3, i)[0] for i in range(300)]  # seeded


def test_the_dataset_does_not_depend_on_the_number_of_workers():
    one = recording.record(150, seed=4, names=("circle-2",), config=WIDE)
    two = recording.record(150, seed=4, names=("circle-2",), config=WIDE, workers=2)
    for key in ("features", "actions", "episode", "seeds"):
        np.testing.assert_array_equal(one[key], two[key])


def model_for(config):
    train = config.train_config()
    env = make_vec_env(train)
    model = make_model(train, env)
    env.close()
    return model


def test_the_cloning_loss_falls_on_a_tiny_dataset(lone):
    config = ImitateConfig(epochs=6, batch_size=64, validation=0.2, eval_episodes=0)
    curve = fit(model_for(config), lone, config)
    losses = [p["train_loss"] for p in curve]
    assert losses[-1] < 0.3 * losses[0]
    held = [p["validation_loss"] for p in curve]
    assert np.isfinite(held).all() and held[-1] < 0.3 * held[0]


def test_a_cloned_network_steers_toward_the_goal_on_an_empty_scene(lone, tmp_path):
    ppo_main(["imitate", "--out", str(tmp_path), "--dataset", str(recording.save(
        tmp_path / "lone.npz", lone)), "--epochs", "30", "--batch-size", "64",
        "--eval-episodes", "0", "--quiet"])  # fmt: skip
    policy = PPOPolicy(checkpoint=tmp_path)
    scenario = scenarios.get("random-1r0o")
    for seed in (11, 12, 13):  # not the recorded episodes' seeds
        env = RiskNavEnv(scenario)
        obs, _ = env.reset(seed=seed)
        policy.reset(env, seed)
        seen = env.observation_layout.decode(obs["robot_0"])
        first = policy.act(obs)["robot_0"]
        u = (seen.goal - seen.position) / np.hypot(*(seen.goal - seen.position))
        assert first @ u > 0.9 * np.hypot(*first) and np.hypot(*first) > 0.5
        while env.agents:
            obs, *_ = env.step(policy.act({a: obs[a] for a in env.agents}))
        assert env.episode_metrics().success


def test_imitate_writes_a_checkpoint_that_train_init_fine_tunes(tmp_path):
    cloned, tuned = tmp_path / "cloned", tmp_path / "tuned"
    argv = ["imitate", "--out", str(cloned), "--scenario", "circle-2", "--steps", "100",
            "--workers", "1", "--epochs", "2", "--eval-scenario", "circle-2",
            "--eval-episodes", "1", "--quiet", "--width", "16", "--net-arch", "16"]  # fmt: skip
    assert ppo_main(argv) == 0
    ckpt = checkpoints.load(cloned)
    assert ckpt.features == WIDE and extractor_of(ckpt.model.policy) == "deepsets"
    meta = json.loads((cloned / checkpoints.META).read_text())
    assert meta["training"]["command"] == "python -m baselines.ppo " + " ".join(argv)
    assert meta["training"]["imitation"]["samples"] >= 100
    assert meta["training"]["evaluation"]["scenario"] == "circle-2"
    assert (cloned / "dataset.npz").is_file()
    code = ppo_main(["train", "--init", str(cloned), "--out", str(tuned), "--scenario", "circle-2",
                     "--copies", "1", "--n-steps", "16", "--batch-size", "32", "--n-epochs", "2",
                     "--timesteps", "32", "--eval-every", "32", "--eval-episodes", "1", "--quiet"])  # fmt: skip
    assert code == 0
    fine = checkpoints.load(tuned)
    assert fine.features == WIDE and extractor_of(fine.model.policy) == "deepsets"
    assert fine.meta["training"]["init"]["method"] == "behaviour cloning"
    assert fine.meta["training"]["stage"] == 1
    assert fine.meta["training"]["config"]["n_epochs"] == 2 and fine.model.n_epochs == 2


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"steps": 0}, r"^steps must be an integer >= 1, got 0$"),
        ({"validation": 1.0}, r"^validation must be a number in \[0, 1\), got 1.0$"),
        ({"scenarios": ("nowhere",)}, r"^unknown scenario 'nowhere'"),
        ({"features": FeatureConfig(nearest_robots=0)}, r"^nearest_robots must be an integer >= 1"),
    ],
)
def test_bad_settings_are_refused_by_name(fields, message):
    with pytest.raises(ValueError, match=message):
        ImitateConfig(**fields)


def test_a_missing_dataset_is_refused_naming_it(tmp_path):
    with pytest.raises(ValueError, match=r"^dataset '.*nothing.npz' cannot be loaded: "):
        recording.load(tmp_path / "nothing.npz")
