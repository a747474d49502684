"""Many copies of the environment stepped as one batch (Gymnasium's vector API style).

:func:`vector_env` builds a :class:`VectorRiskNavEnv`: ``num_envs`` copies of
:class:`~riskenv.envs.navigation.RiskNavEnv`'s world whose observations, rewards, metrics and
episode ends are numpy arrays over every robot of every copy, with the physics of up
to 32 copies in one pymunk space (:mod:`riskenv.sim.vector_physics`).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode

from riskenv.checks import is_integer
from riskenv.envs.rewards import RewardWeights, reward_terms
from riskenv.envs.vector_obs import PaddedLayout
from riskenv.scenarios import presets
from riskenv.scenarios.placement import sample_layout
from riskenv.scenarios.scenario import Scenario, unknown_fields
from riskenv.scenarios.sensor import SensorConfig
from riskenv.sim.metrics import EpisodeMetrics
from riskenv.sim.vector_physics import ARENAS_PER_SPACE, ArenaGroup
from riskenv.sim.vector_record import BatchRecorder
from riskenv.sim.vector_streams import NoiseBlocks, copy_roots, episode_generators


class VectorRiskNavEnv:
    """``num_envs`` copies of the navigation world, stepped together.

    **Spaces** ``single_observation_space`` is one robot's observation
    (:mod:`riskenv.envs.observation`, in the padded layout of :mod:`riskenv.envs.vector_obs` when
    copies differ), ``single_action_space`` one robot's velocity command
    ``Box(-v_max, v_max, (2,))``; ``observation_space`` / ``action_space`` are the
    batch's, ``(num_envs, n_robots, …)``, with ``n_robots`` the largest team.

    **reset(seed=None)** returns ``(obs, infos)``, obs ``(num_envs, n_robots, obs_dim)``
    float32. ``seed``: an int (copy c starts ``SeedSequence(seed + c)``), one seed per
    copy, or ``None`` (each copy's next episode of its own stream); see
    :mod:`riskenv.sim.vector_streams`.

    **step(actions)** takes ``(num_envs, n_robots, 2)`` commands (m/s; clipped into the
    box, ``infos["action_clipped"]``; ignored for finished robots and padding) and
    returns ``obs, rewards, terminations, truncations, infos``, each ``(num_envs,
    n_robots)`` after obs. A robot is terminated on arrival and all of a copy's live
    robots are truncated at its ``max_steps``, as in ``RiskNavEnv``; entries of robots
    that were not live at the step's start (finished before, or padding) are 0 /
    ``False``, and ``infos["live"]`` marks the robots that acted.

    **Autoreset** same-step (``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``):
    once every robot of a copy is done, the copy resets within that step; ``obs[c]`` is
    the new episode's first observation, ``infos["final_obs"][c]`` the last one of the
    ended episode (``infos["_final_obs"][c]`` True) and ``infos["final_metrics"][c]``
    its :class:`~riskenv.sim.metrics.EpisodeMetrics` (``None`` for copies that did not end).

    **infos** (every step, arrays ``(num_envs, n_robots)`` unless said): ``robot_mask``
    (real robots; False marks padding of a smaller team), ``obstacle_mask``
    ``(num_envs, n_obstacles)``, ``live``, ``cost``, ``collisions``,
    ``distance_to_goal``, ``action_clipped``, ``reward_terms`` (dict of arrays).
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, scenarios: Sequence[Scenario], seed: int | None = None,
                 reward_weights: RewardWeights | None = None,
                 arenas_per_space: int = ARENAS_PER_SPACE) -> None:  # fmt: skip
        if not (is_integer(arenas_per_space) and 1 <= arenas_per_space <= ARENAS_PER_SPACE):
            raise ValueError(f"arenas_per_space must be an integer in [1, {ARENAS_PER_SPACE}], "
                             f"got {arenas_per_space!r}")  # fmt: skip
        self.arenas_per_space = int(arenas_per_space)
        self.scenarios = list(scenarios)
        v_max = sorted({s.v_max for s in self.scenarios})
        if len(v_max) != 1:
            raise ValueError(f"every copy must share one v_max (one action box), got {v_max}")
        other = [s.name for s in self.scenarios if s.sensor != SensorConfig()]
        if other:  # its batched sensing draws the paper's noise only
            raise ValueError(
                f"vector_env measures with the default (gaussian) sensor only, got "
                f"{other[0]!r}; run other sensors through riskenv.parallel_env"
            )
        self.num_envs = len(self.scenarios)
        self.reward_weights = reward_weights or RewardWeights()
        self.padded = pad = PaddedLayout(self.scenarios)
        self.n_robots, self.n_obstacles = pad.n_robots, pad.n_obstacles
        self.observation_layout = pad.layout
        self.single_observation_space = pad.space()
        v = np.float32(v_max[0])
        self.v_max = float(v_max[0])
        self.single_action_space = gymnasium.spaces.Box(-v, v, (2,), np.float32)
        b, n, m = self.num_envs, self.n_robots, self.n_obstacles
        self.observation_space = gymnasium.spaces.Box(
            np.broadcast_to(pad.low, (b, n, pad.size)), np.broadcast_to(pad.high, (b, n, pad.size))
        )
        self.action_space = gymnasium.spaces.Box(-v, v, (b, n, 2), np.float32)
        self._params()
        self.robot_mask = np.arange(n) < self._n[:, None]
        self.obstacle_mask = np.arange(m) < self._m[:, None]
        self._groups, self._where = self._make_groups()
        # pymunk's handlers keep each space alive (World.close): release them with the env
        self._finalizer = weakref.finalize(self, close_groups, self._groups)
        self.recorder = BatchRecorder(self._dt, self.robot_mask, self.obstacle_mask,
                                      int(self._max_steps.max()))  # fmt: skip
        self._motion = NoiseBlocks([(s.n_obstacles, 2) for s in self.scenarios])
        self._sensing = NoiseBlocks([(s.n_robots, s.n_obstacles, 2) for s in self.scenarios])
        self._roots: list[np.random.SeedSequence] = [None] * b
        self._seed = seed
        self._started = False

    def _params(self) -> None:
        sc = self.scenarios
        self._n = np.array([s.n_robots for s in sc])
        self._m = np.array([s.n_obstacles for s in sc])
        self._dt = np.array([s.dt for s in sc])
        self._max_steps = np.array([s.max_steps for s in sc])
        self._tolerance = np.array([s.goal_tolerance for s in sc])[:, None]
        self._sigma = np.array([s.sigma_meas for s in sc])[:, None, None, None]
        self._noise = np.array([s.obstacle_velocity_noise for s in sc])[:, None, None]
        self._max_speed = np.array([s.obstacle_max_speed for s in sc])[:, None]
        self._radius = np.array([s.obstacle_radius for s in sc])[:, None, None]
        self._size = np.array([s.workspace for s in sc])[:, None, :]

    def _make_groups(self) -> tuple[list[tuple[ArenaGroup, np.ndarray]], list[tuple[int, int]]]:
        """Copies sharing Δt and sub-steps, in spaces of up to ``arenas_per_space``."""
        keys = {}
        for c, s in enumerate(self.scenarios):
            keys.setdefault((s.dt, s.physics_substeps), []).append(c)
        groups, where = [], [(0, 0)] * self.num_envs
        for copies in keys.values():
            size = self.arenas_per_space
            for start in range(0, len(copies), size):
                chunk = np.array(copies[start : start + size])
                group = ArenaGroup([self.scenarios[c] for c in chunk], self.n_robots,
                                   self.n_obstacles)  # fmt: skip
                for a, c in enumerate(chunk):
                    where[c] = (len(groups), a)
                groups.append((group, chunk))
        return groups, where

    # ----------------------------------------------------------------------- episode

    def reset(self, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None) -> tuple[np.ndarray, dict]:  # fmt: skip
        """Start a new episode in every copy; see the class docstring for ``seed``."""
        if options:
            raise ValueError(f"reset() takes no options, got {options!r}")
        if not self._finalizer.alive:  # closed: fresh spaces
            self._groups, self._where = self._make_groups()
            self._finalizer = weakref.finalize(self, close_groups, self._groups)
        if seed is None and not self._started:
            seed = self._seed
        roots = copy_roots(seed, self.num_envs)
        for c, root in enumerate(roots):
            if root is not None:
                self._roots[c] = root
            elif self._roots[c] is None:
                self._roots[c] = np.random.SeedSequence()
        b, n, m = self.num_envs, self.n_robots, self.n_obstacles
        self.positions, self.velocities = np.zeros((b, n, 2)), np.zeros((b, n, 2))
        self.goals, self.distance = np.zeros((b, n, 2)), np.zeros((b, n))
        self.obstacles, self.obstacle_velocities = np.zeros((b, m, 2)), np.zeros((b, m, 2))
        self.measurements = np.zeros((b, n, m, 2))
        self.active = self.robot_mask.copy()
        self._started = True
        self._reset_copies(np.arange(b))
        return self._observations(), self._base_infos()

    def _reset_copies(self, copies: np.ndarray) -> None:
        for c in copies.tolist():
            sc = self.scenarios[c]
            place, motion, sensing = episode_generators(self._roots[c])
            layout = sample_layout(sc, place)[0]
            g, a = self._where[c]
            self._groups[g][0].reset_arena(a, layout)
            n, m = sc.n_robots, sc.n_obstacles
            self.positions[c] = 0.0
            self.positions[c, :n] = layout.starts
            self.goals[c, :n] = layout.goals
            self.obstacles[c, :m] = layout.obstacle_positions
            self.obstacle_velocities[c, :m] = layout.obstacle_velocities
            self._motion.restart(c, motion)
            self._sensing.restart(c, sensing)
        self.velocities[copies] = 0.0
        d = self.positions[copies] - self.goals[copies]
        self.distance[copies] = np.hypot(d[..., 0], d[..., 1])
        self.active[copies] = self.robot_mask[copies]
        self._measure(copies)
        self.recorder.reset(copies, self.positions[copies], self.obstacles[copies])

    def _measure(self, copies: np.ndarray) -> None:
        """z = p + σ·noise for every robot and obstacle of ``copies`` (:func:`measure`)."""
        noise = self._sensing.take(copies)
        self.measurements[copies] = self.obstacles[copies][:, None] + self._sigma[copies] * noise

    # -------------------------------------------------------------------------- step

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        """Advance every copy by Δt; see the class docstring."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        commands, clipped = self._commands(actions)
        live = self.active.copy()
        before = self.distance.copy()
        self._move_obstacles()
        touched, events = self._physics(commands)
        arrived = self._advance(live)
        terms = reward_terms(before, self.distance, arrived, touched, self.reward_weights)
        rewards = np.where(live, sum(terms.values()), 0.0)
        truncate = (self.recorder.steps >= self._max_steps)[:, None]
        terminations = live & arrived
        truncations = live & truncate & ~arrived
        self.active &= ~truncations
        infos = self._base_infos()
        infos.update(live=live, cost=np.where(live & touched, 1.0, 0.0),
                     collisions=np.where(live, events, 0), action_clipped=live & clipped,
                     distance_to_goal=self.distance.copy(),
                     reward_terms={k: np.where(live, v, 0.0)
                                   for k, v in terms.items()})  # fmt: skip
        obs = self._observations()
        self._autoreset(obs, infos)
        return obs, rewards, terminations, truncations, infos

    def _commands(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        shape = (self.num_envs, self.n_robots, 2)
        try:
            raw = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be an array of numbers of shape {shape}, "
                             f"got {type(actions).__name__}") from None  # fmt: skip
        if raw.shape != shape:
            raise ValueError(f"actions must have shape {shape} (num_envs, n_robots, 2), "
                             f"got {raw.shape}")  # fmt: skip
        bad = ~np.isfinite(raw).all(axis=2)
        if bad.any():
            c, i = (int(v) for v in np.argwhere(bad)[0])
            raise ValueError(f"actions must be finite, got {raw[c, i].tolist()} for copy {c} "
                             f"robot {i}")  # fmt: skip
        commands = np.clip(raw, -self.v_max, self.v_max)
        clipped = np.any(commands != raw, axis=2)
        commands[~self.active] = 0.0
        return commands, clipped

    def _move_obstacles(self) -> None:
        """:func:`~riskenv.sim.obstacles.obstacle_motion` of every copy (same arithmetic)."""
        if not self.n_obstacles:
            return
        v = self.obstacle_velocities + self._noise * self._motion.take()
        speed = np.hypot(v[..., 0], v[..., 1])
        too_fast = speed > self._max_speed
        scale = np.broadcast_to(self._max_speed, speed.shape)[too_fast] / speed[too_fast]
        v[too_fast] *= scale[:, None]
        ahead = self.obstacles + 2.0 * v * self._dt[:, None, None]
        leaving = ((ahead < self._radius) & (v < 0)) | (
            (ahead > self._size - self._radius) & (v > 0)
        )
        self.obstacle_velocities = np.where(leaving & self.obstacle_mask[..., None], -v, v)

    def _physics(self, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step every arena group; (B, N) touched and contacts begun per robot."""
        b, n = self.num_envs, self.n_robots
        touched, events = np.zeros((b, n), dtype=bool), np.zeros((b, n), dtype=int)
        self._after = np.zeros((b, n, 2))
        for group, copies in self._groups:
            group.step(np.concatenate([commands[copies], self.obstacle_velocities[copies]], axis=1))
            positions = group.positions()
            self.obstacles[copies] = positions[:, n:]
            self._after[copies] = positions[:, :n]
            touched[copies] = group.touched
            events[copies] = group.robot_events
        return touched, events

    def _advance(self, live: np.ndarray) -> np.ndarray:
        """Velocities, distances, arrivals (parked), measurements and the record."""
        positions = self._after
        self.velocities = (positions - self.positions) / self._dt[:, None, None]
        self.positions = positions.copy()
        d = positions - self.goals
        self.distance = np.hypot(d[..., 0], d[..., 1])
        arrived = self.active & (self.distance <= self._tolerance)
        for c, i in np.argwhere(arrived).tolist():
            g, a = self._where[c]
            self._groups[g][0].park(a, i)
        self.active &= ~arrived
        self.velocities[~self.active] = 0.0
        self._measure(np.arange(self.num_envs))
        self.recorder.record(self.positions, self.obstacles, arrived)
        return arrived

    def _autoreset(self, obs: np.ndarray, infos: dict) -> None:
        done = ~self.active.any(axis=1)
        infos["_final_obs"] = done
        infos["final_obs"] = np.where(done[:, None, None], obs, 0.0).astype(np.float32)
        metrics: list[EpisodeMetrics | None] = [None] * self.num_envs
        copies = np.flatnonzero(done)
        for c in copies.tolist():
            g, a = self._where[c]
            by_kind = self._groups[g][0].collisions_by_kind[a]
            metrics[c] = self.recorder.metrics(c, self.scenarios[c].n_robots, by_kind)
        infos["final_metrics"] = metrics
        if len(copies):
            self._reset_copies(copies)
            obs[copies] = self._observations()[copies]

    def _observations(self) -> np.ndarray:
        return self.padded.encode(self.positions, self.velocities, self.goals,
                                  self.measurements, self.robot_mask)  # fmt: skip

    def _base_infos(self) -> dict:
        return {"robot_mask": self.robot_mask.copy(), "obstacle_mask": self.obstacle_mask.copy()}

    def close(self) -> None:
        """Release every pymunk space; a closed env needs ``reset()`` before it steps."""
        self._finalizer()
        self._started = False


def close_groups(groups: list[tuple[ArenaGroup, np.ndarray]]) -> None:
    """Release the pymunk spaces of ``groups`` (idempotent)."""
    for group, _ in groups:
        group.close()


def vector_env(
    scenario: str | Scenario | Sequence[str | Scenario] = "paper-3r2o",
    num_envs: int = 1,
    *,
    seed: int | None = None,
    reward_weights: RewardWeights | None = None,
    arenas_per_space: int = ARENAS_PER_SPACE,
    **overrides: Any,
) -> VectorRiskNavEnv:
    """``num_envs`` copies of a scenario (a name or :class:`Scenario`), or of one
    scenario per copy (a sequence of ``num_envs`` of them: mixed batches), each with the
    Scenario fields in ``overrides`` replaced, stepped as one batch.

    ``arenas_per_space``: copies sharing one pymunk space (1–32). With 1 every episode
    is bit for bit ``parallel_env``'s; with more (faster), a disc touching two things at
    once may have its contacts solved in another order, which changes its path by
    rounding and, rarely, an episode's metrics (their distributions agree:
    ``benchmarks/bench_vec_env.py --agreement``)."""
    if not (is_integer(num_envs) and num_envs > 0):
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    unknown = unknown_fields(
        overrides, "vector_env() option", "seed, reward_weights, arenas_per_space"
    )
    if unknown:
        raise ValueError(unknown)
    if isinstance(scenario, str | Scenario):
        items = [scenario] * num_envs
    elif isinstance(scenario, Sequence):
        items = list(scenario)
        if len(items) != num_envs:
            raise ValueError(f"scenario must be one name or Scenario, or {num_envs} of them "
                             f"(one per copy), got {len(items)}")  # fmt: skip
    else:
        raise ValueError(f"scenario must be a name, a Scenario or a sequence of them, "
                         f"got {scenario!r}")  # fmt: skip
    built: dict[Any, Scenario] = {}
    for item in items:
        if item not in built:
            base = presets.get(item) if isinstance(item, str) else item
            if not isinstance(base, Scenario):
                raise ValueError(f"scenario must be a name or a Scenario, got {item!r}")
            built[item] = presets.overridden(base, dict(overrides))
    return VectorRiskNavEnv(
        [built[i] for i in items],
        seed=seed,
        reward_weights=reward_weights,
        arenas_per_space=arenas_per_space,
    )
