"""Why training uses our own VecEnv: SuperSuit's documented recipe, checked on riskenv.

``black_death_v3 → pettingzoo_env_to_vec_env_v1 → concat_vec_envs_v1`` runs the
environment (its API holds), but gets wrong what PPO needs and
:class:`~baselines.ppo.vec_env.RobotSlotsVecEnv` gets right. If one of these tests
fails after a SuperSuit upgrade, SuperSuit has fixed that defect: revisit the adapter.
"""

import numpy as np
import pytest
import supersuit as ss
from conftest import fixed_env
from stable_baselines3 import PPO

import riskenv
from baselines.ppo.vec_env import RobotSlotsVecEnv


def supersuit_recipe(env, copies=2):
    vec = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(env))
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")


def test_ppo_seed_fails_on_the_recipe_and_works_on_ours():
    venv = supersuit_recipe(riskenv.parallel_env("paper-3r2o", max_steps=5))
    with pytest.raises(AttributeError, match="'ConcatVecEnv' object has no attribute 'seed'"):
        PPO("MlpPolicy", venv, seed=0, device="cpu")
    ours = RobotSlotsVecEnv([riskenv.scenarios.get("paper-3r2o")] * 2)
    assert PPO("MlpPolicy", ours, seed=0, device="cpu").seed == 0


def test_a_time_out_reaches_sb3_without_timelimit_truncated_and_a_step_late():
    venv = supersuit_recipe(riskenv.parallel_env("paper-3r2o", max_steps=5), copies=1)
    venv.reset()
    dones = []
    for _ in range(6):
        _, _, done, infos = venv.step(np.zeros((3, 2), np.float32))
        dones.append(bool(done.all()))
        assert not any("TimeLimit.truncated" in info for info in infos)
    assert dones == [False] * 5 + [True]  # the env truncated on step 5
    ours = RobotSlotsVecEnv([riskenv.scenarios.get("paper-3r2o").replace(max_steps=5)])
    ours.reset()
    ends = [ours.step(np.zeros((3, 2), np.float32))[2].all() for _ in range(5)]
    assert ends == [False] * 4 + [True]


def test_a_robot_that_arrives_early_gets_no_episode_boundary_on_the_recipe():
    # robot_0 starts 0.3 m from its goal and arrives on step 2; robot_1 drives on.
    def env():
        return fixed_env([(2.0, 2.0), (2.0, 8.0)], [(2.3, 2.0), (8.0, 8.0)], max_steps=10)

    venv = supersuit_recipe(env(), copies=1)
    venv.reset()
    command = np.array([[1.0, 0.0], [0.0, 0.0]], np.float32)
    boundary = [venv.step(command)[2][0] for _ in range(5)]
    assert not any(boundary)  # its slot runs on with zero observations
    ours = RobotSlotsVecEnv([env().scenario])
    ours.reset()
    assert [bool(ours.step(command)[2][0]) for _ in range(2)] == [False, True]
