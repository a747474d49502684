"""The per-agent observation vector: its layout, an encoder and a decoder.

Robot ``i`` observes one flat float32 vector, world frame, metres and m/s::

    [0:2]            own position p_i
    [2:4]            own velocity (displacement over the last Δt, divided by Δt;
                     zero once the robot is parked)
    [4:6]            own goal g_i
    [6:6+2M]         measurement z_ij of each obstacle j = 0 … M-1, (x, y) each
    [6+2M:6+2M+4(N-1)]  each other robot k ≠ i in increasing index: (x, y, vx, vy)
    [.. : .. + M]    only when the scenario's sensor can miss (``riskenv_v1``): 1.0 if
                     obstacle j was measured this step, else 0.0 (its z_ij is then the
                     last one delivered, or 0 before the first)

Controllers use :meth:`ObservationLayout.decode` and never index raw offsets. The
vector holds no obstacle ground truth. Bounds and their (practically never active)
clipping: see :class:`ObservationLayout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:
    from riskenv.scenarios.scenario import Scenario


@dataclass(frozen=True)
class Observation:
    """A decoded observation; arrays are views of the vector (leading batch dims kept)."""

    position: np.ndarray  # (..., 2)
    velocity: np.ndarray  # (..., 2)
    goal: np.ndarray  # (..., 2)
    obstacle_measurements: np.ndarray  # (..., M, 2)
    other_positions: np.ndarray  # (..., N-1, 2)
    other_velocities: np.ndarray  # (..., N-1, 2)
    measured: np.ndarray  # (..., M) bool: obstacle j measured this step (all without flags)


@dataclass(frozen=True)
class ObservationLayout:
    """Offsets and bounds of the observation of a world with ``n_robots`` and ``n_obstacles``.

    Bounds: positions and goals lie in the walls' rectangle ``[0, w] x [0, h]``;
    velocities in ``±velocity_bound``; measurements in the rectangle grown by
    ``measurement_margin`` on every side. :meth:`encode` clips into these bounds, which
    only matters in cases that do not occur in practice: a measurement beyond 10 σ_meas
    (probability about 1e-23 per sample) or a physics glitch flinging a disc faster
    than twice the largest closing speed.
    """

    n_robots: int
    n_obstacles: int
    workspace: tuple[float, float] | None = None  # None: positions unbounded
    velocity_bound: float = math.inf
    measurement_margin: float = math.inf
    flags: bool = False  # the M measured flags at the end (sensors that can miss)

    @classmethod
    def for_scenario(cls, scenario: Scenario) -> ObservationLayout:
        """The layout of ``scenario``'s observations, with its bounds."""
        return cls(
            scenario.n_robots,
            scenario.n_obstacles,
            scenario.workspace,
            velocity_bound=2.0 * scenario.max_relative_speed,
            measurement_margin=10.0
            * scenario.sensor.noise_scale(scenario.sigma_meas, math.hypot(*scenario.workspace)),
            flags=scenario.sensor.can_miss,
        )

    @property
    def size(self) -> int:
        """Length of the vector: 6 + 2M + 4(N-1), + M with flags."""
        flags = self.n_obstacles if self.flags else 0
        return 6 + 2 * self.n_obstacles + 4 * (self.n_robots - 1) + flags

    @cached_property
    def _gather(self) -> np.ndarray:
        """(N, size) indices into the flattened rows of robots' own parts (position,
        velocity, goal, measurements, flags) that make each robot's vector."""
        n, m = self.n_robots, self.n_obstacles
        head, width = 6 + 2 * m, 6 + 2 * m + (m if self.flags else 0)
        rows = []
        for i in range(n):
            others = [k * width + c for k in range(n) if k != i for c in range(4)]
            flags = list(range(i * width + head, (i + 1) * width))
            rows.append(list(range(i * width, i * width + head)) + others + flags)
        return np.array(rows, dtype=np.intp).reshape(n, self.size)

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 vectors of the observation box."""
        v, g = self.velocity_bound, self.measurement_margin
        if self.workspace is None:
            w = h = math.inf
            pos_lo, pos_hi = [-w, -h], [w, h]
        else:
            w, h = self.workspace
            pos_lo, pos_hi = [0.0, 0.0], [w, h]
        vel_lo, vel_hi = [-v, -v], [v, v]
        low = pos_lo + vel_lo + pos_lo + [-g, -g] * self.n_obstacles
        high = pos_hi + vel_hi + pos_hi + [w + g, h + g] * self.n_obstacles
        low += (pos_lo + vel_lo) * (self.n_robots - 1)
        high += (pos_hi + vel_hi) * (self.n_robots - 1)
        if self.flags:
            low, high = low + [0.0] * self.n_obstacles, high + [1.0] * self.n_obstacles
        return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)

    def space(self) -> spaces.Box:
        """The observation ``Box`` (a new object each call)."""
        low, high = self.bounds
        return spaces.Box(low, high, dtype=np.float32)

    def encode(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        goals: np.ndarray,
        measurements: np.ndarray,
        measured: np.ndarray | None = None,
    ) -> np.ndarray:
        """Every robot's observation at once: (N, size) float32.

        ``positions``, ``velocities``, ``goals``: (N, 2); ``measurements``: (N, M, 2);
        ``measured``: (N, M) bool, needed with flags (ignored without).
        """
        n, m = self.n_robots, self.n_obstacles
        parts = [positions, velocities, goals, measurements.reshape(n, 2 * m)]
        if self.flags:
            if measured is None:
                raise ValueError("this layout has measured flags: pass measured (N, M)")
            parts.append(np.asarray(measured, dtype=float).reshape(n, m))
        own = np.concatenate(parts, axis=1, dtype=np.float32)  # robot i's own parts, row i
        low, high = self.bounds
        return np.minimum(np.maximum(own.take(self._gather), low), high)  # np.clip, unwrapped

    def decode(self, obs: np.ndarray) -> Observation:
        """Split an observation (``(size,)`` or ``(..., size)``) into named arrays."""
        obs = np.asarray(obs)
        if obs.shape[-1:] != (self.size,):
            raise ValueError(
                f"observation must end in length {self.size} for {self.n_robots} robots and "
                f"{self.n_obstacles} obstacles, got shape {obs.shape}"
            )
        lead = obs.shape[:-1]
        m2 = 6 + 2 * self.n_obstacles
        meas = obs[..., 6:m2].reshape(*lead, self.n_obstacles, 2)
        m4 = m2 + 4 * (self.n_robots - 1)
        others = obs[..., m2:m4].reshape(*lead, self.n_robots - 1, 4)
        if self.flags:
            measured = obs[..., m4:] > 0.5
        else:
            measured = np.ones((*lead, self.n_obstacles), dtype=bool)
        return Observation(
            position=obs[..., 0:2],
            velocity=obs[..., 2:4],
            goal=obs[..., 4:6],
            obstacle_measurements=meas,
            other_positions=others[..., 0:2],
            other_velocities=others[..., 2:4],
            measured=measured,
        )
