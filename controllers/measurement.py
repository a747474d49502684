"""The belief's measurement model: the covariance R of each measurement, from the sensor.

The scenario's sensor (:mod:`riskenv.scenarios.sensor`) is prior knowledge of the
robot, like Δt or σ_meas. ``"gaussian"``: R = σ_meas² I. ``"range_bearing"``: R is the
linearised covariance σ_r² u uᵀ + (d σ_b)² n nᵀ at the obstacle's predicted position
(:func:`riskenv.scenarios.sensor.range_bearing_covariance`), seen from where the robot
was when the measurement was taken (``latency_steps`` ago).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from riskenv.scenarios.sensor import SensorConfig, range_bearing_covariance


@dataclass(frozen=True)
class MeasurementModel:
    """What the belief knows of the sensor: its config and the Gaussian model's σ_meas."""

    sensor: SensorConfig
    sigma_meas: float

    @property
    def needs_observer(self) -> bool:
        """Whether R depends on where the robot is (range–bearing)."""
        return self.sensor.model == "range_bearing"

    def covariances(self, points: np.ndarray, observer: np.ndarray | None) -> np.ndarray:
        """R (M, 2, 2) of measurements of obstacles at ``points`` (M, 2) taken from
        ``observer`` (2,) m (unused by the Gaussian model)."""
        m = len(points)
        if not self.needs_observer:
            return np.broadcast_to(self.sigma_meas**2 * np.eye(2), (m, 2, 2))
        c = self.sensor
        offset = np.asarray(points, dtype=float) - np.asarray(observer, dtype=float)
        return range_bearing_covariance(offset, c.sigma_range, c.sigma_range_per_m, c.sigma_bearing)


class ObserverHistory:
    """The robot's own positions of the last L + 1 steps: where a measurement that is
    L steps late was taken from."""

    def __init__(self, latency: int) -> None:
        self.latency = int(latency)
        self._positions: deque[np.ndarray] = deque(maxlen=self.latency + 1)

    def reset(self) -> None:
        """Forget every position."""
        self._positions.clear()

    def push(self, position: np.ndarray | None) -> np.ndarray | None:
        """Record this step's position; return the one L steps ago (the oldest kept)."""
        if position is None:
            return None
        self._positions.append(np.array(position, dtype=float))
        return self._positions[0]
