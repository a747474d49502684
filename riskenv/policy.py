"""The policy protocol that third-party controllers implement, and its helpers
(:mod:`riskenv.envs.policy`)."""

from riskenv.envs.policy import (
    Policy,
    Predictions,
    RandomPolicy,
    configure,
    obstacle_predictions,
    overlays,
    statistics,
)

__all__ = [
    "Policy",
    "Predictions",
    "RandomPolicy",
    "configure",
    "obstacle_predictions",
    "overlays",
    "statistics",
]
