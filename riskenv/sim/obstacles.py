"""Obstacle motion: constant velocity with Gaussian process noise, reflecting off walls.

The true obstacle state is hidden from policies (paper §3.3); only the environment and
the metrics recorder see it. Pure function, so the model is easy to test by hand.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

REFLECTION = 1
SPEED_CLAMP = 2
ROBOT_CONTACT = 4
OBSTACLE_CONTACT = 8
"""Manoeuvres: the events that break an obstacle's constant velocity, as bit flags
(REFLECTION, SPEED_CLAMP, ROBOT_CONTACT, OBSTACLE_CONTACT).

A wall reflection and a speed clamp are decided by :func:`obstacle_motion`; a contact
with a robot or another obstacle by the physics (:class:`riskenv.sim.world.World`). The
ground-truth record holds them per obstacle and step (:mod:`riskenv.sim.metrics`); no
observation does."""

MANOEUVRES: dict[int, str] = {
    REFLECTION: "wall reflection",
    SPEED_CLAMP: "speed clamp",
    ROBOT_CONTACT: "contact with a robot",
    OBSTACLE_CONTACT: "contact with another obstacle",
}


class ObstacleMotion(NamedTuple):
    """One step of the motion model: the new velocities (m, 2) m/s and, per obstacle,
    whether the speed was clamped (m,) and which components were reflected (m, 2)."""

    velocities: np.ndarray
    clamped: np.ndarray
    reflected: np.ndarray

    @property
    def manoeuvres(self) -> np.ndarray:
        """(m,) bit flags of :data:`REFLECTION` and :data:`SPEED_CLAMP`."""
        reflected = self.reflected
        return REFLECTION * (reflected[:, 0] | reflected[:, 1]) + SPEED_CLAMP * self.clamped


def obstacle_motion(
    velocities: np.ndarray,
    positions: np.ndarray,
    rng: np.random.Generator,
    *,
    noise_std: float,
    max_speed: float,
    radius: float,
    workspace: tuple[float, float],
    dt: float,
) -> ObstacleMotion:
    """The obstacles' velocities for the next Δt, shape (m, 2) m/s, and what broke
    their constant velocity.

    1. Process noise: ``v += N(0, noise_std² I)`` (a random walk of the velocity: the
       constant-velocity model with white acceleration noise).
    2. A speed above ``max_speed`` is scaled back to ``max_speed``.
    3. Reflection: a velocity component that would carry the disc into a wall within
       the next two ``dt`` is reversed, so obstacles bounce off walls without touching
       them (two steps ahead, because the physics lets a disc coast for a sub-step at
       its old velocity before it takes the new one).
    """
    v = velocities + noise_std * rng.standard_normal(velocities.shape)
    speed = np.hypot(v[:, 0], v[:, 1])
    too_fast = speed > max_speed
    if too_fast.any():
        v[too_fast] *= (max_speed / speed[too_fast])[:, None]
    ahead = positions + 2.0 * v * dt
    far = np.array((workspace[0] - radius, workspace[1] - radius))
    leaving = ((ahead < radius) & (v < 0)) | ((ahead > far) & (v > 0))
    return ObstacleMotion(np.where(leaving, -v, v), too_fast, leaving)


def next_velocities(velocities: np.ndarray, positions: np.ndarray, rng: np.random.Generator,
                    **model: float) -> np.ndarray:  # fmt: skip
    """The velocities alone of :func:`obstacle_motion` (same keyword arguments)."""
    return obstacle_motion(velocities, positions, rng, **model).velocities
