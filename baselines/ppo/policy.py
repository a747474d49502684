"""``PPOPolicy`` (policy name ``ppo``): a trained PPO network driving every robot.

Each robot encodes its own observation into :mod:`features <baselines.ppo.features>`
(with its own Kalman belief of the obstacles) and the one shared network maps them to
velocity commands in the robot's goal frame, turned into world velocities, as the
other controllers do through the harness. Commands are the network's mean
(``deterministic=True``, the default), or a sample of its Gaussian drawn from a
generator seeded by ``reset(env, seed)``; either way clipped into the action box, as
stable-baselines3's ``predict`` does (and again after the rotation to world axes).
With ``shield=True`` every command then passes the hard check of the ``mpc`` policy
(:class:`controllers.shield.Shield`), which fails a command that would bring two
robots into contact or a robot past a wall, and, unless ``shield_obstacles=False``, the
obstacle look-ahead on the ``mpc`` policy's belief (:mod:`controllers.obstacle_check`;
another with ``shield_belief``), which fails one that runs into an obstacle's predicted
path. A command that passes is
unchanged; one that fails is replaced by the nearest candidate that passes (scaled
down, stopped or turned; without the look-ahead: scaled down or stopped).

Building a ``PPOPolicy`` sets torch to one intra-op thread for the process
(``torch.set_num_threads(1)``, as training does): the network is a few small layers
and the harness parallelises over worker processes, and on a busy 2-core machine
torch's thread pool made each forward pass some 30 times slower.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.features import FeatureEncoder
from controllers.belief import BeliefConfig, belief_config
from controllers.obstacle_check import ObstacleCheckConfig
from controllers.shield import CommandShield
from riskenv import RiskNavEnv


@dataclass(frozen=True)
class PPOSettings:
    """How a :class:`PPOPolicy` acts, as ``policies.json`` records it (the checkpoint is
    recorded as given, and fingerprinted): the options, with the look-ahead's belief
    resolved (``None`` without the look-ahead), so that a run records what ran."""

    deterministic: bool
    shield: bool
    shield_obstacles: bool
    shield_belief: BeliefConfig | None


class PPOPolicy:
    """Acts with a PPO checkpoint (default: the one shipped in the package).

    Args:
        checkpoint: a checkpoint directory (or its ``model.zip``); ``None`` takes
            :func:`baselines.ppo.checkpoint.shipped`.
        deterministic: act with the mean of the policy's Gaussian (default) or sample it.
        shield: pass every command through :class:`controllers.shield.Shield` (the
            hard check of :mod:`controllers.safety`, default settings).
        shield_obstacles: with ``shield``, also the obstacle look-ahead
            (:mod:`controllers.obstacle_check`, default settings); ``False``: robots and
            walls only.
        shield_belief: with the look-ahead, its belief: a :class:`BeliefConfig` or a
            mapping of its fields (``--option 'shield_belief={contacts="push"}'``);
            ``None`` (default): the ``mpc`` policy's default belief.
    """

    OPTIONS = ("checkpoint", "deterministic", "shield", "shield_obstacles", "shield_belief")

    def __init__(
        self,
        checkpoint: str | os.PathLike[str] | None = None,
        deterministic: bool = True,
        shield: bool = False,
        shield_obstacles: bool = True,
        shield_belief: BeliefConfig | Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(deterministic, bool):
            raise ValueError(f"deterministic must be True or False, got {deterministic!r}")
        if not isinstance(shield, bool):
            raise ValueError(f"shield must be True or False, got {shield!r}")
        if not isinstance(shield_obstacles, bool):
            raise ValueError(f"shield_obstacles must be True or False, got {shield_obstacles!r}")
        looks = shield and shield_obstacles  # the obstacle look-ahead runs
        if shield_belief is not None and not looks:
            raise ValueError(
                "shield_belief is the belief of the shield's obstacle look-ahead, so it "
                f"needs shield=True and shield_obstacles=True; got shield={shield!r}, "
                f"shield_obstacles={shield_obstacles!r}"
            )
        look = ObstacleCheckConfig(
            enabled=shield_obstacles,
            belief=BeliefConfig()
            if shield_belief is None
            else belief_config(shield_belief, "ppo shield_belief: the shield"),
        )
        self._shield = CommandShield(obstacles=look) if shield else None
        self.config = PPOSettings(deterministic, shield, shield_obstacles,
                                  look.belief if looks else None)  # fmt: skip
        torch.set_num_threads(1)  # the module doc says why
        path = checkpoints.shipped() if checkpoint is None else checkpoint
        self.checkpoint = checkpoints.load_shared(path)
        self.deterministic = deterministic
        self._encoder: FeatureEncoder | None = None
        self._rng = np.random.default_rng()
        self._times: list[float] = []

    def reset(self, env: RiskNavEnv, seed: int | None = None) -> None:
        scenario = env.unwrapped.scenario
        if not math.isclose(scenario.v_max, self.checkpoint.v_max, rel_tol=1e-6):
            raise ValueError(
                f"PPO checkpoint {str(self.checkpoint.path)!r} was trained for v_max "
                f"{self.checkpoint.v_max} m/s, the scenario has v_max {scenario.v_max}"
            )
        self._encoder = FeatureEncoder(scenario, self.checkpoint.features)
        self._rng = np.random.default_rng(seed)
        self._times = []
        if self._shield is not None:
            self._shield.reset(env)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self._encoder is None:
            raise RuntimeError("call reset(env, seed) before act()")
        if not observations:
            return {}
        start = time.perf_counter()
        actions = self.actions(self._encoder.encode_all(observations))
        commands = self._encoder.commands(list(observations), actions)
        self._times.append((time.perf_counter() - start) / len(observations))
        if self._shield is not None:  # not timed: the network's time, as before
            commands = self._shield.filter(observations, commands)
        return commands

    def actions(self, features: np.ndarray) -> np.ndarray:
        """(K, 2) float32 goal-frame commands for (K, size) features (normalised first if
        trained so), clipped into the action box."""
        ckpt = self.checkpoint
        if ckpt.normalizer is not None:
            features = ckpt.normalizer.normalize_obs(features)
        policy = ckpt.model.policy
        with torch.no_grad():
            obs = torch.as_tensor(features, dtype=torch.float32)
            distribution = policy.get_distribution(obs).distribution
            mean = distribution.mean.numpy()
            std = distribution.stddev.numpy()
        action = mean if self.deterministic else mean + std * self._rng.standard_normal(mean.shape)
        v = ckpt.v_max
        return np.clip(action, -v, v).astype(np.float32)

    def statistics(self) -> dict[str, Any]:
        """``solve_times_s``: network time per robot and step (features included); with
        the shield, its counts (:meth:`controllers.shield.CommandShield.statistics`)."""
        shield = self._shield.statistics() if self._shield is not None else {}
        return {"solve_times_s": list(self._times), **shield}
