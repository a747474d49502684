"""Noisy obstacle sensing: each robot measures every obstacle's position (paper §3.3).

``z = p + N(0, σ_meas² I)``, independently per robot, obstacle and step. Robots see the
other robots exactly (the paper neglects self-localisation error).
"""

from __future__ import annotations

import numpy as np


def measure(
    obstacle_positions: np.ndarray, n_robots: int, sigma: float, rng: np.random.Generator
) -> np.ndarray:
    """Measurements ``z[i, j]`` of obstacle ``j`` by robot ``i``, shape (n, m, 2) m."""
    noise = rng.standard_normal((n_robots, *obstacle_positions.shape))
    return obstacle_positions[None, :, :] + sigma * noise
