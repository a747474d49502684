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

from baselines.ppo.batch_features import BatchFeatureEncoder, proximity_penalties
from baselines.ppo.features import FeatureConfig
from baselines.ppo.shaping import Shaping
from riskenv import RewardWeights, Scenario, VectorRiskNavEnv
from riskenv.sim.vector_physics import ARENAS_PER_SPACE

INFO_KEYS = ("cost", "distance_to_goal", "collisions", "action_clipped")
"""Per-robot entries of the batch's infos copied into each slot's info."""


class CopyView:
    """One copy of the batch as ``get_attr`` / ``env_method`` see it: its scenario, its
    agents and the ones still live."""

    render_mode = None  # copies do not render

    def __init__(self, batch: VectorRiskNavEnv, copy: int) -> None:
        self._batch, self._copy = batch, copy
        self.scenario = batch.scenarios[copy]
        self.possible_agents = [f"robot_{i}" for i in range(self.scenario.n_robots)]

    @property
    def agents(self) -> list[str]:
        """The copy's robots still driving."""
        live = self._batch.active[self._copy]
        return [a for i, a in enumerate(self.possible_agents) if live[i]]


class RobotSlotsVecEnv(VecEnv):
    """Copies of the environment, one SB3 slot per robot of each copy.

    Args:
        scenarios: one scenario per copy (repeat a scenario for several copies of it).
        config: the features every slot observes.
        reward_weights: the environment's reward weights.
        shaping: the training-only proximity term added to each slot's reward
            (:mod:`baselines.ppo.shaping`; ``None``: the environment's reward alone).
        arenas_per_space: copies sharing one pymunk space (:func:`riskenv.vector_env`;
            1 replays ``RiskNavEnv`` bit for bit, more is faster).
    """

    def __init__(
        self,
        scenarios: Sequence[Scenario],
        config: FeatureConfig | None = None,
        reward_weights: RewardWeights | None = None,
        shaping: Shaping | None = None,
        arenas_per_space: int = ARENAS_PER_SPACE,
    ) -> None:
        scenarios = list(scenarios)
        if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
            raise ValueError(f"scenarios must be a non-empty list of Scenario, got {scenarios!r}")
        v_max = {s.v_max for s in scenarios}
        if len(v_max) != 1:
            raise ValueError(f"every scenario must share one v_max (one action box), got {v_max}")
        self.config = config if config is not None else FeatureConfig()
        self.shaping = shaping
        self._reward_weights, self._arenas_per_space = reward_weights, arenas_per_space
        self._build(scenarios)
        super().__init__(len(self.slots), self.config.space(), self.batch.single_action_space)
        self._actions: np.ndarray | None = None

    def _build(self, scenarios: list[Scenario]) -> None:
        """The batch of copies, their encoder and the slot map."""
        self.batch = VectorRiskNavEnv(
            scenarios, reward_weights=self._reward_weights, arenas_per_space=self._arenas_per_space
        )
        self.encoder = BatchFeatureEncoder(scenarios, self.config)
        self.envs = [CopyView(self.batch, c) for c in range(len(scenarios))]
        self.slots = [(c, i) for c, s in enumerate(scenarios) for i in range(s.n_robots)]
        self._copy = np.array([c for c, _ in self.slots])
        self._robot = np.array([i for _, i in self.slots])
        self._first = [k for k, (_, i) in enumerate(self.slots) if i == 0]
        self._copy_seeds: list[int | None] = [None] * len(scenarios)
        self._collided = np.zeros(len(self.slots), dtype=bool)

    def replace(self, scenarios: Sequence[Scenario]) -> None:
        """Swap the copies for ``scenarios`` with as many robots in all (a curriculum's
        next level: SB3's buffers keep their width); :meth:`seed` and :meth:`reset` next."""
        scenarios = list(scenarios)
        if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
            raise ValueError(f"scenarios must be a non-empty list of Scenario, got {scenarios!r}")
        robots = sum(s.n_robots for s in scenarios)
        if robots != self.num_envs:
            raise ValueError(
                f"the new scenarios have {robots} robots, the env {self.num_envs} slots"
            )
        if {s.v_max for s in scenarios} != {self.batch.scenarios[0].v_max}:
            raise ValueError("the new scenarios must share the env's v_max (one action box)")
        self.batch.close()
        self._build(scenarios)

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
        observations, _ = self.batch.reset(seed=self._copy_seeds)
        self._copy_seeds = [None] * self.n_copies
        every = np.arange(self.n_copies)
        self.encoder.reset(every)
        features = self.encoder.encode(observations, self.batch.robot_mask)
        self._collided[:] = False
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return features[self._copy, self._robot]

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
        batch, encoder = self.batch, self.encoder
        goal_frame = np.zeros((batch.num_envs, batch.n_robots, 2))
        goal_frame[self._copy, self._robot] = self._actions
        observations, rew, term, trunc, info = batch.step(encoder.commands(goal_frame))
        self._actions = None
        ended = info["_final_obs"]
        last = np.where(ended[:, None, None], info["final_obs"], observations)
        live = info["live"]
        features = encoder.encode(last, live)
        restarted = np.flatnonzero(ended)
        if len(restarted):
            encoder.reset(restarted)
            fresh = encoder.encode(observations[restarted], batch.robot_mask[restarted], restarted)
        slot_live = live[self._copy, self._robot]
        slot_features = features[self._copy, self._robot]
        rewards = np.where(slot_live, rew[self._copy, self._robot], 0.0).astype(np.float32)
        if self.shaping is not None:
            penalty = proximity_penalties(slot_features, self.config, self.shaping)
            rewards += np.where(slot_live, penalty, 0.0).astype(np.float32)
        finished = (term | trunc)[self._copy, self._robot]
        dones = ~slot_live | finished
        obs = np.where((slot_live & ~finished)[:, None], slot_features, 0.0).astype(np.float32)
        if len(restarted):
            again = np.isin(self._copy, restarted)
            obs[again] = fresh[np.searchsorted(restarted, self._copy[again]), self._robot[again]]
        infos = self._infos(info, slot_live, finished, term, trunc, slot_features)
        if len(restarted):
            self._collided[np.isin(self._copy, restarted)] = False
        return obs, rewards, dones, infos

    def _infos(self, info: dict, live: np.ndarray, finished: np.ndarray, term: np.ndarray,
               trunc: np.ndarray, features: np.ndarray) -> list[dict[str, Any]]:  # fmt: skip
        """Each slot's info dict, as ``RiskNavEnv`` gives its robot's, plus the slot keys."""
        at = (self._copy, self._robot)
        columns = [info[key][at].tolist() for key in INFO_KEYS]
        term_keys = list(info["reward_terms"])
        term_columns = [info["reward_terms"][key][at].tolist() for key in term_keys]
        self._collided |= live & (info["collisions"][at] > 0)
        success = (term[at] & ~self._collided).tolist()
        timeout = (trunc[at] & ~term[at]).tolist()
        zero = np.zeros(self.observation_space.shape, np.float32)
        infos: list[dict[str, Any]] = []
        by_slot, terms_by_slot = zip(*columns, strict=True), zip(*term_columns, strict=True)
        rows = zip(live.tolist(), finished.tolist(), by_slot, terms_by_slot, strict=True)
        for k, (is_live, is_finished, row, term_row) in enumerate(rows):
            if not is_live:
                infos.append({"idle": True, "terminal_observation": zero,
                              "TimeLimit.truncated": False})  # fmt: skip
                continue
            entry = dict(zip(INFO_KEYS, row, strict=True))
            entry["reward_terms"] = dict(zip(term_keys, term_row, strict=True))
            if is_finished:
                entry["terminal_observation"] = features[k]
                entry["TimeLimit.truncated"] = timeout[k]
                entry["is_success"] = success[k]
            infos.append(entry)
        return infos

    def close(self) -> None:
        self.batch.close()

    def _copies(self, indices: Any) -> list[int]:
        """The copy of each slot in ``indices`` (SB3's int, list or ``None`` for all)."""
        return [self.slots[k][0] for k in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of the copy each slot belongs to (its :class:`CopyView`)."""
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
        """Copies are views of one batch: never wrapped by a Gymnasium wrapper."""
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
