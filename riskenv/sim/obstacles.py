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


FLOAT_PATH_MAX = 8
"""Up to this many obstacles the environment steps the model with
:func:`obstacle_motion_floats` (numpy's cost per call dominates on tiny arrays); above,
with :func:`obstacle_motion`, the reference. Tests hold the two equal bit for bit."""

_SPEED_BAND = 1e-9
"""Relative band around ``max_speed²`` in which the float path decides a clamp with
numpy's own hypot (math.hypot can differ from it in the last bit)."""


def obstacle_motion_floats(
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
    """:func:`obstacle_motion` in plain floats, the same draws and the same doubles."""
    out, clamped, reflected, _ = _motion_rows(velocities, positions, rng, noise_std, max_speed,
                                              radius, workspace, dt)  # fmt: skip
    return ObstacleMotion(
        np.array(out, dtype=float).reshape(-1, 2),
        np.array(clamped, dtype=bool),
        np.array(reflected, dtype=bool).reshape(-1, 2),
    )


def obstacle_step_floats(
    velocities: np.ndarray,
    positions: np.ndarray,
    rng: np.random.Generator,
    *,
    noise_std: float,
    max_speed: float,
    radius: float,
    workspace: tuple[float, float],
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """What the environment needs of :func:`obstacle_motion_floats`: the velocities
    (m, 2) and the manoeuvres (m,) uint8 (:attr:`ObstacleMotion.manoeuvres`)."""
    out, _, _, flags = _motion_rows(velocities, positions, rng, noise_std, max_speed,
                                    radius, workspace, dt)  # fmt: skip
    return np.array(out, dtype=float).reshape(-1, 2), np.array(flags, dtype=np.uint8)


def _motion_rows(
    velocities: np.ndarray,
    positions: np.ndarray,
    rng: np.random.Generator,
    noise_std: float,
    max_speed: float,
    radius: float,
    workspace: tuple[float, float],
    dt: float,
) -> tuple[list, list, list, list]:
    """Per obstacle in plain floats: (vx, vy), clamped, (reflected x, y), manoeuvre flags."""
    noise = rng.standard_normal(velocities.shape).tolist()
    low, high = max_speed * max_speed * (1 - _SPEED_BAND), max_speed * max_speed * (1 + _SPEED_BAND)
    far_x, far_y = workspace[0] - radius, workspace[1] - radius
    out, clamped, reflected, flags = [], [], [], []
    rows = zip(velocities.tolist(), noise, positions.tolist(), strict=True)
    for (vx, vy), (zx, zy), (px, py) in rows:
        vx, vy = vx + noise_std * zx, vy + noise_std * zy
        square = vx * vx + vy * vy  # decides the clamp outside the band around max_speed²
        fast = square > low and (square > high or float(np.hypot(vx, vy)) > max_speed)
        if fast:
            scale = max_speed / float(np.hypot(vx, vy))
            vx, vy = vx * scale, vy * scale
        ax, ay = px + 2.0 * vx * dt, py + 2.0 * vy * dt
        flip_x = (ax < radius and vx < 0) or (ax > far_x and vx > 0)
        flip_y = (ay < radius and vy < 0) or (ay > far_y and vy > 0)
        out.append((-vx if flip_x else vx, -vy if flip_y else vy))
        clamped.append(fast)
        reflected.append((flip_x, flip_y))
        flags.append((REFLECTION if flip_x or flip_y else 0) + (SPEED_CLAMP if fast else 0))
    return out, clamped, reflected, flags


def next_velocities(velocities: np.ndarray, positions: np.ndarray, rng: np.random.Generator,
                    **model: float) -> np.ndarray:  # fmt: skip
    """The velocities alone of :func:`obstacle_motion` (same keyword arguments)."""
    return obstacle_motion(velocities, positions, rng, **model).velocities
