"""The :class:`Scenario`: every number of a world, in one frozen dataclass.

Defaults are the paper's (``../shared/SPEC.md``: radii, Δt, v_max, σ_meas). Controllers
read these values from the scenario the environment was built from, never from
constants of their own. Units: metres, seconds, m/s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from riskenv.checks import is_integer, is_number
from riskenv.scenarios.placement import Placement, RandomPlacement
from riskenv.scenarios.sensor import SensorConfig, sensor_config

MAX_STEPS_CEILING = 1_000_000
"""The largest ``max_steps``: the recorder keeps every step of an episode in memory
(see :mod:`riskenv.sim.metrics`), so this bounds an episode's memory."""
MAX_SUBSTEPS = 1000
"""The largest ``physics_substeps``."""
INTEGER_RANGES = {
    "n_robots": (1, 1000),
    "n_obstacles": (0, 1000),
    "max_steps": (1, MAX_STEPS_CEILING),
    "physics_substeps": (1, MAX_SUBSTEPS),
    "seed": (0, 2**63 - 1),
}
"""Inclusive (low, high) of the integer fields."""
NUMBER_RANGES = {
    "robot_radius": (0.0, 1e3, True),
    "obstacle_radius": (0.0, 1e3, True),
    "v_max": (0.0, 100.0, True),
    "dt": (1e-3, 10.0, False),
    "goal_tolerance": (0.0, 1e3, True),
    "obstacle_velocity_noise": (0.0, 100.0, False),
    "obstacle_max_speed": (0.0, 100.0, False),
    "sigma_meas": (0.0, 1e3, False),
}
"""(low, high, low excluded) of the number fields."""


@dataclass(frozen=True)
class Scenario:
    """One family of episodes: geometry, counts, motion and sensing models, limits.

    Attributes:
        name: label used in tables and file names.
        n_robots: number of controlled robots (agents ``robot_0 … robot_{n-1}``).
        n_obstacles: number of moving obstacles, seen only through noisy measurements.
        workspace: (width, height) of the walled rectangle, lower-left corner at (0, 0).
        placement: rule drawing starts, goals and obstacle starts each episode.
        robot_radius: R_robot = 0.25 m (paper §3.2).
        obstacle_radius: R_obs = 0.35 m (paper §3.2).
        v_max: per-axis velocity bound, |u_x|, |u_y| <= v_max = 1.0 m/s (paper eq. 2).
        dt: control interval Δt = 0.2 s (paper §3.2).
        obstacle_speed: range of an obstacle's initial speed, drawn uniformly (m/s).
        obstacle_velocity_noise: process noise, the standard deviation per axis of the
            Gaussian velocity increment an obstacle receives every Δt (m/s).
        obstacle_max_speed: an obstacle whose noisy speed exceeds this is slowed back
            to it (the random walk of the velocity would otherwise grow without bound).
        sigma_meas: measurement noise σ_meas = 0.25 m per axis (paper §3.3).
        goal_tolerance: a robot whose centre is within this distance of its goal has
            arrived: it is terminated and parked (m).
        max_steps: episode length limit in control steps (truncation).
        physics_substeps: physics sub-steps per Δt; enough that no disc moves more than
            a robot radius relative to another in one sub-step (checked).
        seed: the seed evaluations use by default (the paper's runs use 7).
        sensor: how robots measure obstacles (:class:`~riskenv.scenarios.sensor.SensorConfig`,
            or a mapping of its keys); the default is the paper's Gaussian noise with
            ``sigma_meas``, every obstacle measured at every step.

    Ranges, checked at construction (``ValueError`` naming the field, the value and
    the range), which keep the world meaningful and every number finite:
    ``name`` a string of 1–200 characters without control characters; ``n_robots``
    1–1000; ``n_obstacles`` 0–1000; each side of ``workspace`` in (0, 10⁴] m; the radii
    in (0, 10³] m; ``v_max`` in (0, 100] m/s; ``dt`` in [10⁻³, 10] s;
    ``obstacle_velocity_noise`` and ``obstacle_max_speed`` in [0, 100] m/s, with
    ``obstacle_speed`` inside [0, ``obstacle_max_speed``]; ``sigma_meas`` in [0, 10³] m;
    ``goal_tolerance`` in (0, 10³] m; ``max_steps`` 1–:data:`MAX_STEPS_CEILING`;
    ``physics_substeps`` 1–:data:`MAX_SUBSTEPS` (and enough, see above); ``seed``
    0–2⁶³−1; ``sensor.latency_steps`` below ``max_steps``.
    """

    name: str = "custom"
    n_robots: int = 3
    n_obstacles: int = 2
    workspace: tuple[float, float] = (10.0, 10.0)
    placement: Placement = field(default_factory=RandomPlacement)
    robot_radius: float = 0.25
    obstacle_radius: float = 0.35
    v_max: float = 1.0
    dt: float = 0.2
    obstacle_speed: tuple[float, float] = (0.2, 0.4)
    obstacle_velocity_noise: float = 0.02
    obstacle_max_speed: float = 0.6
    sigma_meas: float = 0.25
    goal_tolerance: float = 0.1
    max_steps: int = 300
    physics_substeps: int = 8
    seed: int = 7
    sensor: SensorConfig = field(default_factory=SensorConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensor", sensor_config(self.sensor))
        name_ok = isinstance(self.name, str) and 0 < len(self.name) <= 200
        name_ok = name_ok and self.name.isprintable()
        _require(name_ok, "name", self.name, "a string of 1 to 200 printable characters")
        for key, (low, high) in INTEGER_RANGES.items():
            value = getattr(self, key)
            ok = is_integer(value) and low <= value <= high
            _require(ok, key, value, f"an integer in [{low}, {high}]")
            object.__setattr__(self, key, int(value))
        if self.sensor.latency_steps >= self.max_steps:
            raise ValueError(
                f"scenario sensor latency_steps must be below max_steps {self.max_steps}, "
                f"got {self.sensor.latency_steps}"
            )
        for key, (low, high, open_low) in NUMBER_RANGES.items():
            value = getattr(self, key)
            ok = is_number(value) and (value > low if open_low else value >= low) and value <= high
            bracket = "(" if open_low else "["
            _require(ok, key, value, f"a number in {bracket}{low:g}, {high:g}]")
        w_ok = _pair(self.workspace) and all(_positive(v) and v <= 1e4 for v in self.workspace)
        _require(w_ok, "workspace", self.workspace, "(width, height), each in (0, 10000] m")
        lo_hi = _pair(self.obstacle_speed) and 0 <= self.obstacle_speed[0] <= self.obstacle_speed[1]
        _require(lo_hi, "obstacle_speed", self.obstacle_speed, "(low, high) with 0 <= low <= high")
        for key in ("workspace", "obstacle_speed"):  # frozen and hashable: store tuples
            object.__setattr__(self, key, tuple(float(v) for v in getattr(self, key)))
        if self.obstacle_speed[1] > self.obstacle_max_speed:
            raise ValueError(
                f"obstacle_speed upper bound {self.obstacle_speed[1]} exceeds "
                f"obstacle_max_speed {self.obstacle_max_speed}"
            )

        def closes_in(n: int) -> float:
            return _closing_speed(self.v_max, self.obstacle_max_speed, n) * self.dt / n

        step = closes_in(self.physics_substeps)
        if step > self.robot_radius:
            enough = (n for n in range(3, MAX_SUBSTEPS + 1) if closes_in(n) <= self.robot_radius)
            need = next(enough, None)
            if need is None:
                raise ValueError(
                    f"v_max={self.v_max} m/s with dt={self.dt} s moves discs by more than "
                    f"robot_radius {self.robot_radius} m per sub-step even with "
                    f"{MAX_SUBSTEPS} sub-steps: lower v_max or dt, or enlarge the robots"
                )
            raise ValueError(
                f"physics_substeps={self.physics_substeps} lets discs close in by {step:.3f} m "
                f"per sub-step, more than robot_radius {self.robot_radius} m, so they could "
                f"pass through each other: use physics_substeps >= {need}"
            )
        if not (hasattr(self.placement, "sample") and hasattr(self.placement, "check")):
            raise ValueError(f"placement must be a placement rule, got {self.placement!r}")
        self.placement.check(self)

    @property
    def max_relative_speed(self) -> float:
        """Largest closing speed of two discs within a step (m/s): two robots head-on on
        the diagonal, each up to n/(n−2) faster than commanded inside the step (see
        :mod:`riskenv.sim.world`)."""
        return _closing_speed(self.v_max, self.obstacle_max_speed, self.physics_substeps)

    @property
    def geometry(self) -> tuple[tuple[float, float], float, float, tuple[int, int]]:
        """(workspace, robot_radius, obstacle_radius, (n_robots, n_obstacles))."""
        return (
            self.workspace,
            self.robot_radius,
            self.obstacle_radius,
            (
                self.n_robots,
                self.n_obstacles,
            ),
        )

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes`` applied and validated; unknown keys raise ``ValueError``."""
        unknown = unknown_fields(changes, "scenario field")
        if unknown:
            raise ValueError(unknown)
        return dataclasses.replace(self, **changes)


def _closing_speed(v_max: float, obstacle_max_speed: float, substeps: int) -> float:
    robot = math.sqrt(2) * v_max
    overshoot = substeps / (substeps - 2) if substeps > 2 else math.inf
    return overshoot * max(2 * robot, robot + obstacle_max_speed)


def field_names() -> tuple[str, ...]:
    """Names of the :class:`Scenario` fields, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(Scenario))


def unknown_fields(keys: Any, what: str, also: str = "") -> str:
    """The error message for keys that are not Scenario fields, or ``""`` if all are."""
    unknown = sorted(set(keys) - set(field_names()))
    if not unknown:
        return ""
    known = ", ".join(field_names())
    known = f"{also} and the Scenario fields: {known}" if also else f"known fields: {known}"
    return f"unknown {what}(s) {', '.join(map(repr, unknown))}; {known}"


def _positive(value: Any) -> bool:
    return is_number(value) and value > 0


def _pair(value: Any) -> bool:
    return isinstance(value, tuple | list) and len(value) == 2 and all(is_number(v) for v in value)


def _require(ok: bool, key: str, value: Any, expected: str) -> None:
    if not ok:
        raise ValueError(f"scenario {key} must be {expected}, got {value!r}")
