"""The multi-robot environment as a stable-baselines3 ``VecEnv``: one slot per robot.

Why not SuperSuit's ``black_death_v3 → pettingzoo_env_to_vec_env_v1 →
concat_vec_envs_v1``? Checked on riskenv with SuperSuit 3.11 and stable-baselines3
2.9 (``tests/test_ppo_supersuit.py`` keeps checking), that recipe gets three things
wrong for PPO, and none can be fixed by a thin wrapper around its output:

1. a time-out reaches SB3 as a plain ``done``, without ``TimeLimit.truncated``, and
   one step late, after an extra step on zero observations, so the value of the
   truncated state is never bootstrapped;
2. a robot that finishes before the others gets no episode boundary: its slot runs
   on with zero observations until the whole copy ends;
3. ``PPO(seed=...)`` raises ``AttributeError`` (its ``ConcatVecEnv`` has no
   ``seed``), and SB3's ``reset()`` passes no seed, so runs cannot be reproduced.

:class:`RobotSlotsVecEnv` is the small adapter that gets them right. Every copy of the
environment contributes one slot per robot, and copies may be different scenarios
(a 3-robot and a 5-robot room, say): the observation of a slot is the robot's
:mod:`features <baselines.ppo.features>`, the same size whatever the scenario, and
its action is the robot's command in its goal frame
(:meth:`~baselines.ppo.features.FeatureEncoder.command`).

A slot's episode is its robot's: it ends when the robot arrives (``done``, terminal),
or at the time limit (``done`` with ``TimeLimit.truncated`` and the
``terminal_observation``). A slot whose robot has finished while others still drive is
*idle*: each step it returns a zero observation, reward 0 and ``done`` with
``infos[i]["idle"] = True``: a one-step episode of return 0 whose action is never
applied. Its advantage, −V(0) before PPO's advantage normalisation, is zero-mean
noise, not bias (SB3 has no per-slot mask to leave such steps out of the loss), and
its steps count toward ``total_timesteps``. :class:`SlotMonitor` keeps idle steps out
of the episode statistics. When every robot of a copy has finished, the copy resets
and continues its own seed stream.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from baselines.ppo.features import FeatureConfig, FeatureEncoder
from baselines.ppo.shaping import Shaping, proximity_penalty
from riskenv import RewardWeights, RiskNavEnv, Scenario


class RobotSlotsVecEnv(VecEnv):
    """Copies of the environment, one SB3 slot per robot of each copy.

    Args:
        scenarios: one scenario per copy (repeat a scenario for several copies of it).
        config: the features every slot observes.
        reward_weights: the environment's reward weights.
        shaping: the training-only proximity term added to each slot's reward
            (:mod:`baselines.ppo.shaping`; ``None``: the environment's reward alone).
    """

    def __init__(
        self,
        scenarios: Sequence[Scenario],
        config: FeatureConfig | None = None,
        reward_weights: RewardWeights | None = None,
        shaping: Shaping | None = None,
    ) -> None:
        scenarios = list(scenarios)
        if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
            raise ValueError(f"scenarios must be a non-empty list of Scenario, got {scenarios!r}")
        v_max = {s.v_max for s in scenarios}
        if len(v_max) != 1:
            raise ValueError(f"every scenario must share one v_max (one action box), got {v_max}")
        self.config = config if config is not None else FeatureConfig()
        self.shaping = shaping
        self.envs = [RiskNavEnv(s, reward_weights=reward_weights) for s in scenarios]
        self.encoders = [FeatureEncoder(s, self.config) for s in scenarios]
        self.slots = [(c, i) for c, e in enumerate(self.envs) for i in range(e.scenario.n_robots)]
        self._first = [k for k, (_, i) in enumerate(self.slots) if i == 0]
        v = np.float32(v_max.pop())
        action_space = self.envs[0].action_space("robot_0")
        super().__init__(len(self.slots), self.config.space(), action_space)
        assert float(action_space.high[0]) == v
        self._copy_seeds: list[int | None] = [None] * len(self.envs)
        self._actions: np.ndarray | None = None
        self._collided = np.zeros(len(self.slots), dtype=bool)

    @property
    def n_copies(self) -> int:
        """How many copies of the environment run side by side."""
        return len(self.envs)

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Give every copy its own seed, drawn from ``seed``; used at the next :meth:`reset`.

        ``seed=None`` draws fresh entropy. Returns the copies' seeds.
        """
        children = np.random.SeedSequence(seed).spawn(self.n_copies)
        self._copy_seeds = [int(c.generate_state(1)[0]) for c in children]
        return list(self._copy_seeds)

    def reset(self) -> np.ndarray:
        """Reset every copy (with the seeds of :meth:`seed`, once); the slots' features."""
        obs = np.zeros((self.num_envs, *self.observation_space.shape), np.float32)
        for c in range(self.n_copies):
            self._reset_copy(c, obs, self._copy_seeds[c])
        self._copy_seeds = [None] * self.n_copies
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def _reset_copy(self, c: int, obs: np.ndarray, seed: int | None) -> None:
        observations, _ = self.envs[c].reset(seed=seed)
        self.encoders[c].reset()
        start = self._first[c]
        for i, agent in enumerate(self.envs[c].possible_agents):
            obs[start + i] = self.encoders[c].encode(i, observations[agent])
            self._collided[start + i] = False

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, *self.action_space.shape):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 2), one per slot, got {actions.shape}"
            )
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        n = self.num_envs
        obs = np.zeros((n, *self.observation_space.shape), np.float32)
        rewards = np.zeros(n, np.float32)
        dones = np.zeros(n, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        for c, env in enumerate(self.envs):
            start, live = self._first[c], env.agents
            encoder = self.encoders[c]
            actions = {
                a: encoder.command(i, self._actions[start + i])
                for i, a in enumerate(env.possible_agents)
                if a in live
            }
            observations, rew, term, trunc, info = env.step(actions)
            for i, agent in enumerate(env.possible_agents):
                k = start + i
                if agent not in rew:  # finished earlier: idle
                    dones[k] = True
                    zero = np.zeros(self.observation_space.shape, np.float32)
                    infos[k] = {"idle": True, "terminal_observation": zero,
                                "TimeLimit.truncated": False}  # fmt: skip
                    continue
                rewards[k] = rew[agent]
                self._collided[k] |= info[agent]["collisions"] > 0
                features = self.encoders[c].encode(i, observations[agent])
                if self.shaping is not None:
                    rewards[k] += proximity_penalty(features, self.config, self.shaping)
                infos[k] = dict(info[agent])
                if term[agent] or trunc[agent]:
                    dones[k] = True
                    infos[k]["terminal_observation"] = features
                    infos[k]["TimeLimit.truncated"] = bool(trunc[agent] and not term[agent])
                    infos[k]["is_success"] = bool(term[agent] and not self._collided[k])
                else:
                    obs[k] = features
            if not env.agents:
                self._reset_copy(c, obs, None)
        self._actions = None
        return obs, rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _copies(self, indices: Any) -> list[int]:
        """The copy of each slot in ``indices`` (SB3's int, list or ``None`` for all)."""
        return [self.slots[k][0] for k in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of the copy each slot belongs to."""
        return [getattr(self.envs[c], attr_name) for c in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set the attribute on the copies the slots belong to (a copy is shared by its robots)."""
        for c in set(self._copies(indices)):
            setattr(self.envs[c], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call the method on the copy of each slot (once per slot)."""
        return [
            getattr(self.envs[c], method_name)(*method_args, **method_kwargs)
            for c in self._copies(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """Copies are bare PettingZoo environments: never wrapped by a Gymnasium wrapper."""
        return [False for _ in self._get_indices(indices)]


class SlotMonitor(VecMonitor):
    """``VecMonitor`` that records the robots' episodes, not the idle steps of finished slots.

    ``infos[i]["episode"]`` (return ``r``, length ``l``, wall time ``t``) appears at the
    end of each robot's episode, as SB3's loggers expect; idle steps add nothing.
    """

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, dones, infos = self.venv.step_wait()
        idle = np.array([bool(info.get("idle")) for info in infos])
        self.episode_returns += np.where(idle, 0.0, rewards)
        self.episode_lengths += ~idle
        infos = list(infos)
        for k in np.flatnonzero(dones & ~idle):
            info = dict(infos[k])
            episode = {
                "r": float(self.episode_returns[k]),
                "l": int(self.episode_lengths[k]),
                "t": round(time.time() - self.t_start, 6),
            }
            episode.update({key: info[key] for key in self.info_keywords})
            info["episode"] = episode
            infos[k] = info
            self.episode_count += 1
            self.episode_returns[k] = 0.0
            self.episode_lengths[k] = 0
            if self.results_writer:
                self.results_writer.write_row(episode)
        return obs, rewards, dones, infos
