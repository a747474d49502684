"""The global state, for centralised critics (PettingZoo's ``state()``, as MPE provides).

One flat float32 vector of ground truth, world frame, metres and m/s::

    [7i : 7i+7]          robot i = 0 … N-1: x, y, vx, vy, goal x, goal y, parked (0/1)
    [7N + 4j : 7N+4j+4]  obstacle j = 0 … M-1: true x, y, vx, vy

Unlike an observation it holds the obstacles' true states: it is for training a
critic (centralised training, decentralised execution), never for a policy to act on.
Bounds are those of the observation (:class:`~riskenv.envs.observation.ObservationLayout`):
the walls for positions, ±2× the largest closing speed for velocities; values are
clipped into them, which in practice never acts.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from riskenv.scenarios.scenario import Scenario

ROBOT_FIELDS = 7
OBSTACLE_FIELDS = 4


def state_bounds(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 vectors of the state box of ``scenario``."""
    w, h = scenario.workspace
    v = 2.0 * scenario.max_relative_speed
    robot_lo, robot_hi = [0, 0, -v, -v, 0, 0, 0], [w, h, v, v, w, h, 1]
    obstacle_lo, obstacle_hi = [0, 0, -v, -v], [w, h, v, v]
    low = robot_lo * scenario.n_robots + obstacle_lo * scenario.n_obstacles
    high = robot_hi * scenario.n_robots + obstacle_hi * scenario.n_obstacles
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


def state_space(scenario: Scenario) -> spaces.Box:
    """The ``Box`` of the state: 7N + 4M numbers."""
    return spaces.Box(*state_bounds(scenario), dtype=np.float32)


def encode_state(
    scenario: Scenario,
    positions: np.ndarray,
    velocities: np.ndarray,
    goals: np.ndarray,
    parked: np.ndarray,
    obstacle_positions: np.ndarray,
    obstacle_velocities: np.ndarray,
) -> np.ndarray:
    """The state vector from robots' (N, 2) positions, velocities, goals and (N,) parked
    flags, and obstacles' (M, 2) true positions and velocities; clipped to the bounds."""
    robots = np.column_stack([positions, velocities, goals, np.asarray(parked, dtype=float)])
    obstacles = np.column_stack([obstacle_positions, obstacle_velocities]).reshape(-1)
    vector = np.concatenate([robots.reshape(-1), obstacles]).astype(np.float32)
    return np.clip(vector, *state_bounds(scenario), out=vector)
