"""A training-only reward term: keep a margin around what the robot believes is near.

The environment's reward punishes a contact only when it happens (−10 per step of
contact), a sparse signal under σ_meas = 0.25 m noise. PPO learns avoidance much
faster with a dense term that grows as the robot closes in on a neighbour, the
shaping CADRL uses, here read off the robot's own features (its Kalman belief of
the obstacles and the other robots' observed positions), so it needs nothing the
policy cannot see::

    proximity = −weight · Σ_neighbours max(0, margin − clearance) / margin

with ``obstacle_margin`` around obstacles and ``robot_margin`` around robots (m).
It is added by the multi-robot training VecEnv; ``--single-agent`` training and
every evaluation use the environment's own reward and metrics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.ppo.features import (
    CLEARANCE,
    GOAL,
    NEIGHBOUR,
    PRESENT,
    VELOCITY,
    WALLS,
    FeatureConfig,
)
from riskenv.checks import is_number


@dataclass(frozen=True)
class Shaping:
    """Weights of the proximity term (``weight=0`` turns it off).

    weight: penalty per step for a neighbour touching (clearance 0).
    obstacle_margin / robot_margin: clearance (m) below which the penalty starts.
    """

    weight: float = 2.0
    obstacle_margin: float = 0.8
    robot_margin: float = 0.3

    def __post_init__(self) -> None:
        if not (is_number(self.weight) and self.weight >= 0):
            raise ValueError(f"weight must be a number >= 0, got {self.weight!r}")
        for key in ("obstacle_margin", "robot_margin"):
            value = getattr(self, key)
            if not (is_number(value) and value > 0):
                raise ValueError(f"{key} must be a number > 0, got {value!r}")


def proximity_penalty(features: np.ndarray, config: FeatureConfig, shaping: Shaping) -> float:
    """The (non-positive) proximity term of one robot's feature vector."""
    if shaping.weight == 0:
        return 0.0
    start = GOAL + VELOCITY + WALLS
    rows = features[start:].reshape(-1, NEIGHBOUR)
    clearance = rows[:, CLEARANCE] * config.scale
    present = rows[:, PRESENT] > 0.5
    margins = np.where(
        np.arange(len(rows)) < config.nearest_obstacles,
        shaping.obstacle_margin,
        shaping.robot_margin,
    )
    closeness = np.clip(margins - clearance, 0.0, None) / margins
    return -shaping.weight * float(np.sum(closeness[present]))
