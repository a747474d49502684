"""The warm starts of the MPC's solve (:attr:`controllers.mpc.MPCConfig.warm_starts`):
the commands each start begins from, and the tests that decide which starts run."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from controllers.cost import CostWeights, PlanningProblem, cost

WARM_STARTS = ("shifted", "goal", "stop", "left", "right")
"""The starts a solve may run from (:attr:`controllers.mpc.MPCConfig.warm_starts`)."""

SIDES = ("left", "right")
"""The side starts, which :attr:`controllers.mpc.MPCConfig.side_trigger` governs."""

SIDE_TRIGGERS = ("retreat", "penalised")
"""When the side starts run (:attr:`controllers.mpc.MPCConfig.side_trigger`)."""


def penalised(result: Any, problem: PlanningProblem, weights: CostWeights) -> bool:
    """Whether a solution pays any collision or wall penalty. Without one, its cost is
    that of the convex rest (goal, effort, smoothness), which lower-bounds the whole
    cost everywhere; so if the solve converged, another start cannot do better."""
    free = dataclasses.replace(weights, obstacle=0.0, robot=0.0, wall=0.0)
    return result.cost > cost(result.commands, problem, free) + 1e-12


def retreats(commands: np.ndarray, problem: PlanningProblem) -> bool:
    """Whether a plan's displacement over the horizon, Δt·Σ u_k, points away from the
    goal (a negative component along the way to it)."""
    return float(commands.sum(axis=0) @ (problem.goal - problem.position)) < 0.0


def warm_start(
    name: str, shifted: np.ndarray, problem: PlanningProblem, v_max: float
) -> np.ndarray:
    """The commands (N, 2) a solve starts from (:attr:`controllers.mpc.MPCConfig.warm_starts`)."""
    if name == "shifted":
        return shifted
    if name == "stop":
        return np.zeros_like(shifted)
    to_goal = problem.goal - problem.position
    if name == "left":  # across the way to the goal: turned by +90°
        to_goal = np.array([-to_goal[1], to_goal[0]])
    elif name == "right":  # turned by −90°
        to_goal = np.array([to_goal[1], -to_goal[0]])
    scale = v_max / max(float(np.abs(to_goal).max()), 1e-12)  # the faster axis at v_max
    return np.tile(to_goal * min(scale, 1.0 / problem.dt), (len(shifted), 1))
