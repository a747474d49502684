"""Training on the single-agent view: one ego robot per env, the others driven by a policy.

Each env is ``gymnasium.make("riskenv/SingleRobotNav-v0", scenario=..., others=...)``
wrapped in :class:`FeatureObservation`, so the network sees the same features as in
multi-robot training and a checkpoint of either kind acts through ``PPOPolicy``.
SB3's ``DummyVecEnv`` handles these envs the standard way (seeds ``seed + i``,
``TimeLimit.truncated`` from Gymnasium's ``truncated``).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from baselines.ppo.config import TrainConfig
from baselines.ppo.features import FeatureConfig, FeatureEncoder
from riskenv import RewardWeights
from riskenv.envs.single_agent import ENV_ID, SingleRobotNavEnv


class FeatureObservation(gymnasium.Wrapper):
    """The ego's observation replaced by its features (its belief is reset with the env),
    its action read in its goal frame, as in multi-robot training."""

    def __init__(self, env: gymnasium.Env, config: FeatureConfig | None = None) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, SingleRobotNavEnv):
            raise ValueError(f"FeatureObservation wraps a SingleRobotNavEnv, got {base!r}")
        self.encoder = FeatureEncoder(base.scenario, config)
        self.robot = int(base.ego.rsplit("_", 1)[1])
        self.observation_space = self.encoder.config.space()

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        self.encoder.reset()
        observation, info = self.env.reset(**kwargs)
        return self.encoder.encode(self.robot, observation), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        command = self.encoder.command(self.robot, np.asarray(action, dtype=np.float32))
        observation, reward, terminated, truncated, info = self.env.step(command)
        return self.encoder.encode(self.robot, observation), reward, terminated, truncated, info


def make_single_agent_vec_env(config: TrainConfig) -> VecEnv:
    """``config.copies`` monitored single-agent envs per training scenario."""

    def factory(name: str):
        def make() -> gymnasium.Env:
            weights = RewardWeights(collision=config.collision_weight)
            env = gymnasium.make(ENV_ID, scenario=name, others=config.others,
                                 reward_weights=weights)  # fmt: skip
            return FeatureObservation(env, config.features)

        return make

    makers = [factory(name) for name in config.scenarios for _ in range(config.copies)]
    return VecMonitor(DummyVecEnv(makers))
