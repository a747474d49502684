"""Observations of a batch of copies in one padded layout.

Every copy's robots are encoded in the layout of the batch's largest team and obstacle
count, ``ObservationLayout(N_max, M_max)``: a copy with fewer obstacles or robots reads
zeros in the slots it lacks (``infos["obstacle_mask"]`` and ``infos["robot_mask"]``
say which are real), and a padded robot's whole row is zero. For a batch of one
scenario the layout is that scenario's and each row equals
:meth:`ObservationLayout.encode`'s. Each copy is clipped into its own scenario's
bounds; padded entries into [0, 0].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from riskenv.envs.observation import ObservationLayout
from riskenv.scenarios.scenario import Scenario


class PaddedLayout:
    """The batch's observation layout, per-copy bounds and a batched encoder."""

    def __init__(self, scenarios: Sequence[Scenario]) -> None:
        n = max(s.n_robots for s in scenarios)
        m = max(s.n_obstacles for s in scenarios)
        self.n_robots, self.n_obstacles = n, m
        same = len(set(scenarios)) == 1
        self.layout = ObservationLayout.for_scenario(scenarios[0]) if same else (
            ObservationLayout(n, m)
        )  # fmt: skip
        self.size = self.layout.size
        self.others = np.array([[k for k in range(n) if k != i] for i in range(n)], dtype=int)
        self.others = self.others.reshape(n, n - 1)
        bounds = {s: self._bounds(s) for s in set(scenarios)}
        self.low = np.stack([bounds[s][0] for s in scenarios])[:, None, :]
        self.high = np.stack([bounds[s][1] for s in scenarios])[:, None, :]

    def _bounds(self, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
        """Copy bounds in the padded layout: the scenario's, [0, 0] where padded."""
        low, high = ObservationLayout.for_scenario(scenario).bounds
        out = [np.zeros(self.size, np.float32), np.zeros(self.size, np.float32)]
        m2, big_m2 = 2 * scenario.n_obstacles, 2 * self.n_obstacles
        others = 4 * (scenario.n_robots - 1)
        for full, part in zip(out, (low, high), strict=True):
            full[: 6 + m2] = part[: 6 + m2]
            full[6 + big_m2 : 6 + big_m2 + others] = part[6 + m2 :]
        return out[0], out[1]

    def space(self) -> spaces.Box:
        """One robot's observation ``Box``: the union of the copies' bounds."""
        return spaces.Box(self.low.min(axis=(0, 1)), self.high.max(axis=(0, 1)), dtype=np.float32)

    def encode(self, positions: np.ndarray, velocities: np.ndarray, goals: np.ndarray,
               measurements: np.ndarray, robot_mask: np.ndarray) -> np.ndarray:  # fmt: skip
        """(B, N, size) float32 from (B, N, 2) arrays and (B, N, M, 2) measurements, as
        :meth:`ObservationLayout.encode` builds each copy's (padding zero)."""
        b, n, m = len(positions), self.n_robots, self.n_obstacles
        others = np.concatenate(
            [positions[:, self.others], velocities[:, self.others]], axis=3
        )  # (B, N, N-1, 4)
        parts = [positions, velocities, goals, measurements.reshape(b, n, 2 * m),
                 others.reshape(b, n, -1)]  # fmt: skip
        vectors = np.concatenate(parts, axis=2).astype(np.float32)
        vectors[~robot_mask] = 0.0
        return np.clip(vectors, self.low, self.high, out=vectors)
