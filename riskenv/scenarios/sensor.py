"""The sensor model of a scenario: how robots measure obstacles (a frozen config).

``model="gaussian"`` (default) is the paper's ``z = p + N(0, σ_meas² I)`` (§3.3), with
``σ_meas`` the scenario's ``sigma_meas``. ``model="range_bearing"`` measures the range
``d`` and bearing ``θ`` of the obstacle's centre from the robot's centre, each with
Gaussian noise: ``σ_r = sigma_range + sigma_range_per_m · d`` and ``σ_b =
sigma_bearing``. Either model can be limited in range, blocked by other discs,
miss detections at random and deliver them late (see :class:`SensorConfig`). The
drawing is in :mod:`riskenv.sim.sensing`; :func:`range_bearing_covariance` is the
measurement covariance both the simulator's tests and the belief use.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from riskenv.checks import from_fields, is_integer, is_number

MODELS = ("gaussian", "range_bearing")
"""Sensor noise models."""


@dataclass(frozen=True)
class SensorConfig:
    """How each robot measures each obstacle at each step.

    Attributes:
        model: ``"gaussian"`` (the paper's isotropic noise, σ = the scenario's
            ``sigma_meas``) or ``"range_bearing"`` (range and bearing noise).
        sigma_range: σ_r at zero range, m (``range_bearing`` only).
        sigma_range_per_m: growth of σ_r per metre of range, m/m: σ_r = sigma_range +
            sigma_range_per_m · d (``range_bearing`` only).
        sigma_bearing: σ_b, the bearing noise in rad (``range_bearing`` only).
        max_range: an obstacle whose centre is farther than this from the robot's
            centre is not measured (m; ``inf``: no limit).
        occlusion: an obstacle is not measured when the segment from the robot's
            centre to its centre passes strictly inside another disc (a robot or an
            obstacle); a tangent segment does not block.
        p_miss: probability that a measurement is missed, independently per robot,
            obstacle and step, in [0, 1).
        latency_steps: L ≥ 0: the measurement delivered at step t was taken at step
            t − L (the obstacle's and the robot's positions then); none before step L.
    """

    model: str = "gaussian"
    sigma_range: float = 0.1
    sigma_range_per_m: float = 0.05
    sigma_bearing: float = 0.05
    max_range: float = math.inf
    occlusion: bool = False
    p_miss: float = 0.0
    latency_steps: int = 0

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"sensor model must be one of {MODELS}, got {self.model!r}")
        for key in ("sigma_range", "sigma_range_per_m", "sigma_bearing"):
            value = getattr(self, key)
            if not (is_number(value) and 0 <= value <= 1e3):
                raise ValueError(f"sensor {key} must be a number in [0, 1000], got {value!r}")
            object.__setattr__(self, key, float(value))
        r = self.max_range
        if not (is_number(r) or r == math.inf) or isinstance(r, bool) or not r > 0:
            raise ValueError(f"sensor max_range must be a number > 0 (or inf), got {r!r}")
        object.__setattr__(self, "max_range", float(r))
        if not isinstance(self.occlusion, bool):
            raise ValueError(f"sensor occlusion must be true or false, got {self.occlusion!r}")
        if not (is_number(self.p_miss) and 0 <= self.p_miss < 1):
            raise ValueError(f"sensor p_miss must be a number in [0, 1), got {self.p_miss!r}")
        object.__setattr__(self, "p_miss", float(self.p_miss))
        if not (is_integer(self.latency_steps) and self.latency_steps >= 0):
            raise ValueError(
                f"sensor latency_steps must be an integer >= 0, got {self.latency_steps!r}"
            )
        object.__setattr__(self, "latency_steps", int(self.latency_steps))

    @property
    def can_miss(self) -> bool:
        """Whether some obstacle can go unmeasured at some step (then the observation
        carries a measured flag per obstacle)."""
        return (
            self.max_range < math.inf or self.occlusion or self.p_miss > 0
            or self.latency_steps > 0
        )  # fmt: skip

    def label(self) -> str:
        """The fields that differ from the default, as ``{model="range_bearing",...}``."""
        default = SensorConfig()
        parts = [
            f"{f.name}={_toml(getattr(self, f.name))}"
            for f in fields(self)
            if getattr(self, f.name) != getattr(default, f.name)
        ]
        return "{" + ",".join(parts) + "}"

    def noise_scale(self, sigma_meas: float, distance: float) -> float:
        """The largest noise standard deviation at ``distance`` m (for bounds)."""
        if self.model == "gaussian":
            return float(sigma_meas)
        sigma_r = self.sigma_range + self.sigma_range_per_m * distance
        return float(max(sigma_r, distance * self.sigma_bearing))


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return "inf" if value == math.inf else repr(value)


def sensor_config(value: Any) -> SensorConfig:
    """``value`` as a :class:`SensorConfig`: one itself or a mapping of its fields (as
    ``--set 'sensor={model="range_bearing"}'`` gives); else ``ValueError``."""
    if isinstance(value, SensorConfig):
        return value
    if isinstance(value, Mapping):
        return from_fields(value, SensorConfig, "sensor", noun="key")
    raise ValueError(f"sensor must be a SensorConfig or a mapping of its keys, got {value!r}")


def range_bearing_covariance(
    offset: np.ndarray, sigma_range: float, sigma_range_per_m: float, sigma_bearing: float
) -> np.ndarray:
    """The linearised covariance of a range–bearing measurement of a point at
    ``offset`` (..., 2) m from the sensor: σ_r² u uᵀ + (d σ_b)² n nᵀ with d = |offset|,
    u = offset / d and n ⊥ u; shape (..., 2, 2)."""
    offset = np.asarray(offset, dtype=float)
    d = np.hypot(offset[..., 0], offset[..., 1])
    safe = np.where(d > 0, d, 1.0)
    ux, uy = (
        np.where(d > 0, offset[..., 0] / safe, 1.0),
        np.where(d > 0, offset[..., 1] / safe, 0.0),
    )
    var_r = (sigma_range + sigma_range_per_m * d) ** 2
    var_t = (d * sigma_bearing) ** 2
    cov = np.empty((*d.shape, 2, 2))
    cov[..., 0, 0] = var_r * ux * ux + var_t * uy * uy
    cov[..., 1, 1] = var_r * uy * uy + var_t * ux * ux
    cov[..., 0, 1] = cov[..., 1, 0] = (var_r - var_t) * ux * uy
    return cov
