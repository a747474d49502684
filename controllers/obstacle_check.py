"""The shield's obstacle look-ahead: keep a command's held path off the belief's obstacles.

The hard check of :mod:`controllers.safety` covers robots and walls, whose motion the
team knows. Obstacles are known only through each robot's belief, so no check on them
can be hard; what the shield can do is keep a robot from standing or driving where an
obstacle's predicted mean is about to be. In the learned policy's episodes every
robot–robot and robot–wall contact that the hard check left followed an obstacle
pushing a robot (into a wall, or into a robot parked at its goal), so keeping robots
off obstacles is what removes them.

A command u of robot i is rated by its *obstacle clearance* over the look-ahead of
``horizon`` steps: the robot holds u (sliding along the wall box, as the disc does when
it meets a wall) and each tracked obstacle follows the belief's predicted mean μ_k:

    c(u) = min over k = 1 … K and tracked j of |q_k(u) − μ_k,j| − (R_robot + R_obs + margin)

with q_k(u) = clip(p + k·Δt·u) into the box. A command with c ≥ 0 passes; one with c < 0,
or one that fails the hard check, is replaced by the candidate nearest to it (scaled
copies, stopping, and ``headings`` directions at full and half speed) that keeps c ≥ 0
and passes the hard check; when no candidate keeps c ≥ 0, the hard-safe one with the
largest c (the best escape).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from controllers.belief_config import BeliefConfig, belief_config
from riskenv.checks import is_integer, is_number


@dataclass(frozen=True)
class ObstacleCheckConfig:
    """Settings of the shield's obstacle look-ahead (module docstring).

    Attributes:
        enabled: rate commands against the obstacles (``False``: robots and walls only,
            the MPC's check alone).
        horizon: K, steps of the look-ahead (4: 0.8 s at Δt = 0.2 s, the distance an
            obstacle at 0.6 m/s closes in which a robot at 1 m/s gets 0.8 m clear).
        margin: m kept beyond the contact distance R_robot + R_obs from each predicted
            mean: about twice the belief's position error in the closed loop.
        headings: directions tried as escapes, evenly spaced, at v_max and v_max / 2.
        belief: the belief each robot keeps for the check (the ``mpc`` policy's default).
    """

    enabled: bool = True
    horizon: int = 4
    margin: float = 0.1
    headings: int = 16
    belief: BeliefConfig = field(default_factory=BeliefConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(
                f"shield obstacles enabled must be True or False, got {self.enabled!r}"
            )
        for key in ("horizon", "headings"):
            value = getattr(self, key)
            if not (is_integer(value) and value >= 1):
                raise ValueError(f"shield obstacles {key} must be an integer >= 1, got {value!r}")
        if not (is_number(self.margin) and math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"shield obstacles margin must be a number >= 0, got {self.margin!r}")
        object.__setattr__(self, "belief", belief_config(self.belief, "shield obstacles"))


def held_path(
    position: np.ndarray, command: np.ndarray, dt: float, horizon: int,
    lower: np.ndarray, upper: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """(K, 2) positions q_k = clip(p + k·Δt·u, lower, upper) for k = 1 … K."""
    steps = np.arange(1, horizon + 1)[:, None] * dt
    path = np.asarray(position, dtype=float) + steps * np.asarray(command, dtype=float)
    return np.clip(path, lower, upper)


@njit(cache=True)
def path_clearance(path: np.ndarray, means: np.ndarray, distance: float) -> float:
    """min over k and obstacles j of |path_k − means_k,j| − distance (m); ``means``
    (K, M, 2), NaN rows (no track) skipped; inf when no obstacle is tracked."""
    best = np.inf
    for k in range(path.shape[0]):
        for j in range(means.shape[1]):
            dx, dy = path[k, 0] - means[k, j, 0], path[k, 1] - means[k, j, 1]
            d = np.sqrt(dx * dx + dy * dy)
            if d == d:  # not NaN
                best = min(best, d - distance)
    return best


def escape_commands(v_max: float, headings: int) -> np.ndarray:
    """(2·headings, 2) commands: ``headings`` evenly spaced directions (the first along
    +x) at v_max, then the same at v_max / 2."""
    angles = 2 * np.pi * np.arange(headings) / headings
    unit = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return np.vstack([v_max * unit, 0.5 * v_max * unit])
