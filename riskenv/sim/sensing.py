"""Obstacle sensing: each robot measures the obstacles through the scenario's sensor.

The paper's model (§3.3, :func:`measure`) is ``z = p + N(0, σ_meas² I)``,
independently per robot, obstacle and step. :class:`Sensor` adds what
:class:`~riskenv.scenarios.sensor.SensorConfig` asks for: range–bearing noise
(:func:`range_bearing_measure`), a range limit, occlusion (:func:`occluded`), random
misses and latency. Every draw comes from the sensing stream, and the same draws are
made whatever the geometry (one normal pair per robot and obstacle, then one uniform
each when ``p_miss > 0``), so seeded replay is exact. Robots see the other robots
exactly (the paper neglects self-localisation error).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from riskenv.scenarios.sensor import SensorConfig


def measure(
    obstacle_positions: np.ndarray, n_robots: int, sigma: float, rng: np.random.Generator
) -> np.ndarray:
    """Measurements ``z[i, j]`` of obstacle ``j`` by robot ``i``, shape (n, m, 2) m."""
    noise = rng.standard_normal((n_robots, *obstacle_positions.shape))
    return obstacle_positions[None, :, :] + sigma * noise


def range_bearing_measure(
    robots: np.ndarray, obstacles: np.ndarray, config: SensorConfig, noise: np.ndarray
) -> np.ndarray:
    """Range–bearing measurements (n, m, 2) of obstacles (m, 2) from robots (n, 2), given
    standard normal ``noise`` (n, m, 2): [..., 0] the range's, [..., 1] the bearing's.
    z = o + (d + σ_r ε_r)(cos(θ + σ_b ε_b), sin(θ + σ_b ε_b))."""
    offset = obstacles[None, :, :] - robots[:, None, :]
    d = np.hypot(offset[..., 0], offset[..., 1])
    theta = np.arctan2(offset[..., 1], offset[..., 0])
    sigma_r = config.sigma_range + config.sigma_range_per_m * d
    r = d + sigma_r * noise[..., 0]
    b = theta + config.sigma_bearing * noise[..., 1]
    return robots[:, None, :] + np.stack([r * np.cos(b), r * np.sin(b)], axis=-1)


def occluded(
    robots: np.ndarray, obstacles: np.ndarray, robot_radius: float, obstacle_radius: float
) -> np.ndarray:
    """(n, m) bool: the segment from robot i's centre to obstacle j's centre passes
    strictly inside another disc (any other robot or obstacle; tangent does not block)."""
    n, m = len(robots), len(obstacles)
    discs = np.concatenate([robots, obstacles])  # (K, 2)
    radii = np.concatenate([np.full(n, robot_radius), np.full(m, obstacle_radius)])
    a = robots[:, None, None, :]  # (n, 1, 1, 2)
    ab = obstacles[None, :, None, :] - a  # (n, m, 1, 2)
    aq = discs[None, None, :, :] - a  # (n, 1, K, 2)
    length2 = np.sum(ab * ab, axis=-1)
    safe = np.where(length2 > 0, length2, 1.0)
    s = np.clip(np.sum(aq * ab, axis=-1) / safe, 0.0, 1.0)  # (n, m, K)
    gap = aq - s[..., None] * ab
    inside = np.sum(gap * gap, axis=-1) < radii**2  # (n, m, K)
    own = np.zeros((n, m, n + m), dtype=bool)
    own[np.arange(n), :, np.arange(n)] = True  # the observer itself
    own[:, np.arange(m), n + np.arange(m)] = True  # the target itself
    return np.any(inside & ~own, axis=-1)


class Sensor:
    """One episode's measurements of the scenario's sensor: :meth:`reset`, then
    :meth:`observe` once per step; it holds the latency queue and the last
    measurement delivered per robot and obstacle."""

    def __init__(
        self, config: SensorConfig, sigma_meas: float, robot_radius: float, obstacle_radius: float
    ) -> None:
        self.config, self.sigma_meas = config, float(sigma_meas)
        self.radii = (float(robot_radius), float(obstacle_radius))

    def reset(self, robots: np.ndarray, obstacles: np.ndarray, rng: np.random.Generator) -> None:
        """Forget the last episode and take step 0's measurements."""
        self._rng = rng
        self._queue: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self.measurements = np.zeros((len(robots), *obstacles.shape))
        self.measured = np.zeros((len(robots), len(obstacles)), dtype=bool)
        c = self.config
        # A sensor that takes every measurement: one read-only all-True mask for every step.
        self._perfect = c.p_miss == 0 and c.max_range == np.inf and not c.occlusion
        self._all = np.ones((len(robots), len(obstacles)), dtype=bool)
        self._all.flags.writeable = False
        self.observe(robots, obstacles)

    def capture(self, robots: np.ndarray, obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """This step's draws: measurements (n, m, 2) and which were taken (n, m)."""
        c, rng = self.config, self._rng
        n, m = len(robots), len(obstacles)
        if c.model == "gaussian":
            z = measure(obstacles, n, self.sigma_meas, rng)
        else:
            z = range_bearing_measure(robots, obstacles, c, rng.standard_normal((n, m, 2)))
        if self._perfect:
            return z, self._all
        taken = np.ones((n, m), dtype=bool)
        if c.p_miss > 0:
            taken &= rng.random((n, m)) >= c.p_miss
        if c.max_range < np.inf:
            offset = obstacles[None, :, :] - robots[:, None, :]
            taken &= np.hypot(offset[..., 0], offset[..., 1]) <= c.max_range
        if c.occlusion:
            taken &= ~occluded(robots, obstacles, *self.radii)
        return z, taken

    def observe(self, robots: np.ndarray, obstacles: np.ndarray) -> None:
        """Capture this step and deliver the capture of L steps ago (none before step L):
        ``measurements`` keeps the last delivered value, ``measured`` says which are new."""
        if not self.config.latency_steps:  # delivered at once, no queue
            z, taken = self.capture(robots, obstacles)
        else:
            self._queue.append(self.capture(robots, obstacles))
            if len(self._queue) <= self.config.latency_steps:
                self.measured = np.zeros_like(self.measured)
                return
            z, taken = self._queue.popleft()
        if taken is self._all or taken.all():
            self.measurements = z
        else:
            self.measurements = np.where(taken[..., None], z, self.measurements)
        self.measured = taken
