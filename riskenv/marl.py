"""The environment for multi-agent RL libraries beyond stable-baselines3: TorchRL
(:mod:`riskenv.envs.marl`)."""

from riskenv.envs.marl import INFO_KEYS, REWARD_TERMS, FlatInfos, torchrl_env

__all__ = ["INFO_KEYS", "REWARD_TERMS", "FlatInfos", "torchrl_env"]
