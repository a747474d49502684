"""The features of :mod:`baselines.ppo.features` for every robot of a batch at once.

:class:`BatchFeatureEncoder` turns a :class:`riskenv.VectorRiskNavEnv`'s observations
``(B, N, obs_dim)`` into features ``(B, N, config.size)`` and the network's goal-frame
actions back into world velocities, with the same arithmetic and dtypes as
:class:`~baselines.ppo.features.FeatureEncoder` (float32 where it works on the float32
observation, float64 elsewhere), so the two agree to 1e-9
(``tests/test_ppo_batch_features.py``). Every count comes from the
:class:`~baselines.ppo.features.FeatureConfig`; padding (a smaller team or fewer
obstacles than the batch's largest) reads as missing neighbours.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from baselines.ppo.batch_belief import BatchBelief
from baselines.ppo.features import (
    CLEARANCE,
    CPA_CLEARANCE,
    CPA_TIME,
    GOAL,
    NEIGHBOUR,
    PRESENT,
    VELOCITY,
    WALLS,
    FeatureConfig,
)
from baselines.ppo.shaping import Shaping
from riskenv import Scenario


def goal_frames(position: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """:func:`~baselines.ppo.features.goal_frame` of (..., 2) positions and goals: (..., 2, 2)."""
    to_goal = goal.astype(float) - position.astype(float)
    distance = np.hypot(to_goal[..., 0], to_goal[..., 1])
    near = distance < 1e-9
    u = to_goal / np.where(near, 1.0, distance)[..., None]
    ux, uy = np.where(near, 1.0, u[..., 0]), np.where(near, 0.0, u[..., 1])
    return np.stack([np.stack([ux, uy], -1), np.stack([-uy, ux], -1)], -2)


def rotate(vectors: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """``vectors @ frame.T`` row by row: (B, N, K, 2) in the (B, N, 2, 2) frames."""
    x, y = vectors[..., 0], vectors[..., 1]
    f = frame[:, :, None]
    return np.stack([x * f[..., 0, 0] + y * f[..., 0, 1], x * f[..., 1, 0] + y * f[..., 1, 1]], -1)


def neighbour_block(rel: np.ndarray, vel: np.ndarray, own: np.ndarray, contact: np.ndarray,
                    valid: np.ndarray, slots: int, config: FeatureConfig,
                    v_max: float) -> np.ndarray:  # fmt: skip
    """:func:`~baselines.ppo.features.neighbour_rows` of every robot: (B, N, slots, 8) from
    (B, N, K, 2) ``rel`` and ``vel`` (/ v_max), (B, N, 2) ``own``, (B, 1) ``contact``
    and the (B, N, K) mask of real neighbours."""
    rows = np.zeros((*rel.shape[:2], slots, NEIGHBOUR))
    rows[..., [CLEARANCE, CPA_CLEARANCE]] = config.far
    rows[..., CPA_TIME] = 1.0
    if slots == 0 or rel.shape[2] == 0:
        return rows
    clearance = np.hypot(rel[..., 0], rel[..., 1]) - contact[:, :, None]
    clearance = np.where(valid, clearance, np.inf)
    order = np.argsort(clearance, axis=2, kind="stable")[..., :slots]
    k = order.shape[2]

    def take(a: np.ndarray) -> np.ndarray:
        index = order if a.ndim == 3 else order[..., None]
        return np.take_along_axis(a, index, axis=2)

    r, v, cl, present = take(rel), take(vel), take(clearance), take(valid)
    rv = (v - own[:, :, None]) * v_max
    speed2 = np.einsum("...j,...j->...", rv, rv)
    closing = -np.einsum("...j,...j->...", r, rv)
    t = np.clip(closing / np.maximum(speed2, 1e-12), 0.0, config.horizon)
    at = r + rv * t[..., None]
    distance = np.hypot(at[..., 0], at[..., 1])
    block = np.zeros((*rel.shape[:2], k, NEIGHBOUR))
    block[..., 0:2] = np.clip(r / config.scale, -2.0, 2.0)
    block[..., 2:4] = v
    block[..., CLEARANCE] = np.clip(cl / config.scale, -1.0, config.far)
    block[..., CPA_TIME] = t / config.horizon
    block[..., CPA_CLEARANCE] = np.clip((distance - contact[:, :, None]) / config.scale, -1.0,
                                        config.far)  # fmt: skip
    block[..., PRESENT] = 1.0
    rows[:, :, :k] = np.where(present[..., None], block, rows[:, :, :k])
    return rows


class BatchFeatureEncoder:
    """Features of every robot of a batch (one scenario per copy); each robot keeps its
    own obstacle belief. :meth:`reset` copies whose episodes start, :meth:`encode` once a
    step with the robots whose beliefs take the step's measurements."""

    def __init__(self, scenarios: Sequence[Scenario], config: FeatureConfig | None = None,
                 n_robots: int | None = None, n_obstacles: int | None = None) -> None:  # fmt: skip
        self.config = config if config is not None else FeatureConfig()
        self.scenarios = list(scenarios)
        self.n_robots = n_robots or max(s.n_robots for s in scenarios)
        self.n_obstacles = n_obstacles if n_obstacles is not None else max(
            s.n_obstacles for s in scenarios
        )  # fmt: skip
        v_max = {s.v_max for s in scenarios}
        if len(v_max) != 1:
            raise ValueError(f"every scenario must share one v_max, got {sorted(v_max)}")
        self.v_max = v_max.pop()
        self.belief = BatchBelief(self.scenarios, self.config.belief)
        n, m = self.n_robots, self.n_obstacles
        arr = np.array
        self._robot_mask = np.arange(n) < arr([s.n_robots for s in scenarios])[:, None]
        self._obstacle_mask = np.arange(m) < arr([s.n_obstacles for s in scenarios])[:, None]
        self._r_robot = arr([s.robot_radius for s in scenarios])
        self._r_obstacle = arr([s.obstacle_radius for s in scenarios])
        self._size32 = arr([s.workspace for s in scenarios], dtype=np.float32)
        self.frames = np.tile(np.eye(2), (len(scenarios), n, 1, 1))

    def reset(self, copies: np.ndarray) -> None:
        """Forget the beliefs of ``copies`` (a new episode)."""
        self.belief.reset(copies)

    def encode(self, obs: np.ndarray, robots: np.ndarray,
               copies: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """(k, N, size) float32 features of the (k, N, obs_dim) observations of ``copies``
        (default all, k = B); the beliefs of the (k, N) ``robots`` take this step's
        measurements first (rows of other robots use their last beliefs)."""
        c = np.arange(len(self.scenarios)) if copies is None else np.asarray(copies)
        m = self.n_obstacles
        position, velocity, goal = obs[..., 0:2], obs[..., 2:4], obs[..., 4:6]
        meas = np.zeros((len(self.scenarios), self.n_robots, m, 2), np.float32)
        meas[c] = obs[..., 6 : 6 + 2 * m].reshape(*obs.shape[:2], m, 2)
        others = obs[..., 6 + 2 * m :].reshape(*obs.shape[:2], self.n_robots - 1, 4)
        pick = np.zeros(self._robot_mask.shape, dtype=bool)
        pick[c] = robots & self._robot_mask[c]
        self.belief.update(meas, pick)
        frame = goal_frames(position, goal)
        self.frames[c] = np.where(robots[..., None, None], frame, self.frames[c])
        return self._features(c, position, velocity, goal, others, frame)

    def _features(self, c: np.ndarray, position: np.ndarray, velocity: np.ndarray,
                  goal: np.ndarray, others: np.ndarray,
                  frame: np.ndarray) -> np.ndarray:  # fmt: skip
        cfg, v_max = self.config, self.v_max
        to_goal = goal - position  # float32, as features() computes it
        distance = np.hypot(to_goal[..., 0], to_goal[..., 1]).astype(float)
        x, y = position[..., 0], position[..., 1]
        w, h = self._size32[c, 0:1], self._size32[c, 1:2]
        r32 = self._r_robot[c].astype(np.float32)[:, None, None]
        walls = np.stack([x, w - x, y, h - y], -1) - r32
        walls = np.clip(walls, 0.0, cfg.wall_range) / np.float32(cfg.wall_range)
        f = frame
        vx, vy = velocity[..., 0].astype(float), velocity[..., 1].astype(float)
        own = np.stack([f[..., 0, 0] * vx + f[..., 0, 1] * vy,
                        f[..., 1, 0] * vx + f[..., 1, 1] * vy], -1) / v_max  # fmt: skip
        belief = self.belief.mean[c]
        n, m = self.n_robots, self.n_obstacles
        valid_obstacles = np.broadcast_to(self._obstacle_mask[c][:, None, :], (len(c), n, m))
        count = self._robot_mask[c].sum(axis=1)
        valid_robots = np.arange(n - 1) < (count - 1)[:, None, None]
        obstacles = neighbour_block(
            rotate(belief[..., :2] - position[:, :, None].astype(float), f),
            rotate(belief[..., 2:], f) / v_max, own,
            (self._r_robot[c] + self._r_obstacle[c])[:, None], valid_obstacles,
            cfg.nearest_obstacles, cfg, v_max,
        )  # fmt: skip
        robots = neighbour_block(
            rotate((others[..., 0:2] - position[:, :, None]).astype(float), f),
            rotate(others[..., 2:4].astype(float), f) / v_max, own,
            (2 * self._r_robot[c])[:, None], valid_robots, cfg.nearest_robots, cfg, v_max,
        )  # fmt: skip
        b = len(c)
        parts = [np.minimum(distance / cfg.scale, 2.0)[..., None],
                 np.minimum(distance, 1.0)[..., None], f[..., 0, :], own, walls,
                 obstacles.reshape(b, n, -1), robots.reshape(b, n, -1)]  # fmt: skip
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def commands(self, actions: np.ndarray) -> np.ndarray:
        """(B, N, 2) goal-frame actions as world velocities (:func:`features.to_world`):
        ``actions @ frame`` in each robot's last frame, clipped into the box, float32."""
        a = np.asarray(actions, dtype=float)
        f = self.frames
        world = np.stack([a[..., 0] * f[..., 0, 0] + a[..., 1] * f[..., 1, 0],
                          a[..., 0] * f[..., 0, 1] + a[..., 1] * f[..., 1, 1]], -1)  # fmt: skip
        return np.clip(world, -self.v_max, self.v_max).astype(np.float32)


def proximity_penalties(
    features: np.ndarray, config: FeatureConfig, shaping: Shaping
) -> np.ndarray:
    """:func:`~baselines.ppo.shaping.proximity_penalty` of (K, size) feature rows: (K,)."""
    if shaping.weight == 0:
        return np.zeros(len(features))
    start = GOAL + VELOCITY + WALLS
    rows = features[:, start:].reshape(len(features), -1, NEIGHBOUR)
    clearance = rows[..., CLEARANCE] * config.scale  # float32, as the reference
    present = rows[..., PRESENT] > 0.5
    margins = np.where(np.arange(rows.shape[1]) < config.nearest_obstacles,
                       shaping.obstacle_margin, shaping.robot_margin)  # fmt: skip
    closeness = np.clip(margins - clearance, 0.0, None) / margins
    return -shaping.weight * np.where(present, closeness, 0.0).sum(axis=1)
