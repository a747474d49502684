"""The episode recorder of :mod:`riskenv.sim.metrics` for every copy of a batch at once.

It keeps what :class:`~riskenv.sim.metrics.EpisodeMetrics` needs and no trajectory: the
running smallest robot–robot and robot–obstacle distances, each robot's per-step
displacement (summed at the episode's end with the same numpy reduction as
:meth:`EpisodeRecorder.metrics`, so path lengths are the same doubles), arrival times
and collision counts. Arrays are ``(copies, robots)`` padded to the batch's largest
team, with ``robot_mask`` / ``obstacle_mask`` marking real discs.
"""

from __future__ import annotations

import math

import numpy as np

from riskenv.sim.metrics import EpisodeMetrics


def pair_sq_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(B, K, L) squared distances between the points a (B, K, 2) and b (B, L, 2),
    summed as :func:`riskenv.sim.metrics.min_pair_distance` sums them (einsum)."""
    d = a[:, :, None, :] - b[:, None, :, :]
    return np.einsum("bijk,bijk->bij", d, d)


class BatchRecorder:
    """Ground truth of every copy's current episode; :meth:`metrics` of one copy."""

    def __init__(self, dt: np.ndarray, robot_mask: np.ndarray, obstacle_mask: np.ndarray,
                 max_steps: int) -> None:  # fmt: skip
        copies, n = robot_mask.shape
        self.dt = np.asarray(dt, dtype=float)
        self.robot_mask, self.obstacle_mask = robot_mask, obstacle_mask
        pair_ok = robot_mask[:, :, None] & robot_mask[:, None, :] & ~np.eye(n, dtype=bool)
        self._rr_void = ~pair_ok  # pairs that do not count: padding and i == i
        self._ro_void = ~(robot_mask[:, :, None] & obstacle_mask[:, None, :])
        self.steps = np.zeros(copies, dtype=int)
        self.min_rr = np.full(copies, math.inf)
        self.min_ro = np.full(copies, math.inf)
        self.arrival = np.full((copies, n), math.nan)
        self.displacement = np.zeros((copies, max_steps, n))
        self._last = np.zeros((copies, n, 2))

    def reset(self, copies: np.ndarray, robots: np.ndarray, obstacles: np.ndarray) -> None:
        """Start episodes of ``copies`` at their true positions (k, N, 2), (k, M, 2)."""
        self.steps[copies] = 0
        self.min_rr[copies] = math.inf
        self.min_ro[copies] = math.inf
        self.arrival[copies] = math.nan
        self._last[copies] = robots
        self._observe(copies, robots, obstacles)

    def _observe(self, copies: np.ndarray, robots: np.ndarray, obstacles: np.ndarray) -> None:
        if robots.shape[1] > 1:
            sq = pair_sq_distances(robots, robots)
            sq[self._rr_void[copies]] = math.inf
            self.min_rr[copies] = np.minimum(self.min_rr[copies], np.sqrt(sq.min(axis=(1, 2))))
        if obstacles.shape[1]:
            sq = pair_sq_distances(robots, obstacles)
            sq[self._ro_void[copies]] = math.inf
            self.min_ro[copies] = np.minimum(self.min_ro[copies], np.sqrt(sq.min(axis=(1, 2))))

    def record(self, robots: np.ndarray, obstacles: np.ndarray, arrived: np.ndarray) -> None:
        """One control step of every copy: positions after it and robots that arrived."""
        every = np.arange(len(robots))
        step = robots - self._last
        self.displacement[every, self.steps] = np.hypot(step[..., 0], step[..., 1])
        self._last = robots.copy()
        self.steps += 1
        self._observe(every, robots, obstacles)
        new = arrived & np.isnan(self.arrival)
        if new.any():
            c, i = np.nonzero(new)
            self.arrival[c, i] = [
                round(s * d, 9) for s, d in zip(self.steps[c], self.dt[c], strict=False)
            ]

    def metrics(self, copy: int, n_robots: int, by_kind: np.ndarray) -> EpisodeMetrics:
        """Copy ``copy``'s episode so far; ``by_kind`` its (3,) collision counts per
        kind of the other party (robot, obstacle, wall)."""
        steps = int(self.steps[copy])
        moved = np.ascontiguousarray(self.displacement[copy, :steps, :n_robots])
        path = moved.sum(axis=0) if steps else np.zeros(n_robots)
        arrival = self.arrival[copy, :n_robots]
        all_arrived = bool(np.all(~np.isnan(arrival)))
        count = int(by_kind.sum())
        rr, ro = float(self.min_rr[copy]), float(self.min_ro[copy])
        return EpisodeMetrics(
            success=all_arrived and not count,
            time_to_finish_s=float(np.max(arrival)) if all_arrived else math.nan,
            min_d_rr_m=rr if math.isfinite(rr) else math.nan,
            min_d_ro_m=ro if math.isfinite(ro) else math.nan,
            control_cycles=steps,
            collisions=count,
            collisions_robot=int(by_kind[0]),
            collisions_obstacle=int(by_kind[1]),
            collisions_wall=int(by_kind[2]),
            path_length_m=tuple(float(v) for v in path),
            arrival_time_s=tuple(float(v) for v in arrival),
        )
