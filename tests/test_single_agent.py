"""The single-agent Gymnasium view: registration, the API checkers, seeding, episode end."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import riskenv
from riskenv.envs.single_agent import ENV_ID, SingleRobotNavEnv


def test_it_is_registered_with_gymnasium():
    env = gymnasium.make(ENV_ID, scenario="paper-5r4o", ego=2)
    assert isinstance(env.unwrapped, SingleRobotNavEnv)
    assert env.unwrapped.ego == "robot_2" and env.unwrapped.scenario.n_robots == 5
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and "distance_to_goal" in info


@pytest.mark.parametrize("scenario", ["paper-3r2o", "crossing"])
def test_it_passes_gymnasiums_and_sb3s_checkers(scenario):
    gymnasium_check_env(SingleRobotNavEnv(scenario), skip_render_check=True)
    sb3_check_env(SingleRobotNavEnv(scenario), warn=True)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match=r"ego must be a robot index in 0 … 2, got 3"):
        SingleRobotNavEnv("paper-3r2o", ego=3)
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        SingleRobotNavEnv("paper-3r2o", others="nope")
    with pytest.raises(ValueError, match="unknown scenario 'nowhere'"):
        SingleRobotNavEnv("nowhere")


def rollout(env, seed, steps=40):
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(np.array([0.5, 0.2], np.float32))
        seen.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return seen


def test_a_seed_replays_the_episode_and_others_differ():
    first = rollout(SingleRobotNavEnv("paper-3r2o"), 4)
    again = rollout(SingleRobotNavEnv("paper-3r2o"), 4)
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert not np.array_equal(first[0], rollout(SingleRobotNavEnv("paper-3r2o"), 5)[0])


def test_the_ego_starts_as_its_agent_in_the_parallel_env():
    env = SingleRobotNavEnv("paper-3r2o", ego=2, others="random")
    obs, _ = env.reset(seed=9)
    reference, _ = riskenv.parallel_env("paper-3r2o").reset(seed=9)
    np.testing.assert_array_equal(obs, reference["robot_2"])


def test_the_episode_ends_when_the_ego_arrives_and_then_needs_a_reset():
    env = SingleRobotNavEnv("paper-3r2o", ego=1)
    obs, _ = env.reset(seed=2)
    layout = env.parallel.observation_layout
    for _ in range(env.scenario.max_steps):
        seen = layout.decode(obs)
        to_goal = seen.goal - seen.position
        step = (
            to_goal / max(np.linalg.norm(to_goal), 1e-9) * min(1.0, np.linalg.norm(to_goal) / 0.2)
        )
        obs, _, terminated, truncated, info = env.step(step.astype(np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["distance_to_goal"] <= env.scenario.goal_tolerance
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2, np.float32))


def test_a_time_out_truncates():
    env = gymnasium.make(ENV_ID, scenario="paper-3r2o", max_steps=3)
    env.reset(seed=0)
    ends = [env.step(np.zeros(2, np.float32))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]


def test_gymnasium_makes_it_in_a_fresh_interpreter_without_importing_riskenv_first():
    """Gymnasium >= 1.0 has no plugin entry points (they were removed for 1.0); its own
    "module:env-id" form imports the module that registers the id."""
    import subprocess
    import sys

    script = (
        "import sys, gymnasium\n"
        "assert 'riskenv' not in sys.modules\n"
        "env = gymnasium.make('riskenv:riskenv/SingleRobotNav-v0', scenario='paper-5r4o', ego=1)\n"
        "obs, info = env.reset(seed=3)\n"
        "print(type(env.unwrapped).__name__, env.unwrapped.ego, obs.shape)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["SingleRobotNavEnv", "robot_1", "(30,)"]
