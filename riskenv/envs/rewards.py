"""Rewards for learning, all in one place: a dict of named terms with weights.

Per robot and step::

    progress   = w_progress · (d_goal before − d_goal after)   (m of progress)
    goal       = w_goal     · 1[arrived this step]
    collision  = w_collision · 1[touched anything this step]
    time       = w_time                                        (every step)
    reward     = progress + goal + collision + time

The safety cost of the Safety-Gymnasium convention is separate, in
``infos[agent]["cost"]``: 1.0 on a step with a collision, else 0.0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (documented defaults).

    progress: per metre of distance to the goal closed (so a straight run to a goal
        d metres away earns d). goal: once, on arrival. collision: per step with a
        contact (negative). time: per step, a small push to finish (negative).
    """

    progress: float = 1.0
    goal: float = 10.0
    collision: float = -10.0
    time: float = -0.01


def reward_terms(
    distance_before: np.ndarray,
    distance_after: np.ndarray,
    arrived: np.ndarray,
    collided: np.ndarray,
    weights: RewardWeights,
) -> dict[str, np.ndarray]:
    """The weighted terms for every robot, each an ``(n,)`` array; they sum to the reward."""
    return {
        "progress": weights.progress * (distance_before - distance_after),
        "goal": weights.goal * arrived.astype(float),
        "collision": weights.collision * collided.astype(float),
        "time": np.full(distance_after.shape, weights.time),
    }


TERMS = ("progress", "goal", "collision", "time")
"""The names of the terms, in the order of :func:`reward_terms`' dict."""


def reward_term_rows(
    distance_before: list[float],
    distance_after: list[float],
    arrived: list[bool],
    collided: list[bool],
    weights: RewardWeights,
) -> list[tuple[float, float, float, float]]:
    """:func:`reward_terms` per robot in plain floats, one tuple of the :data:`TERMS` per
    robot: the same doubles, without numpy's cost per call on tiny arrays."""
    progress, goal, collision = weights.progress, weights.goal, weights.collision
    time = float(weights.time)
    return [
        (progress * (b - a), goal * float(hit), collision * float(touch), time)
        for b, a, hit, touch in zip(distance_before, distance_after, arrived, collided, strict=True)
    ]
