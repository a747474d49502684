"""The episode recorder: ground truth in, the paper's columns out (paper §3.6).

Fed by the environment every step with true positions and contact events, it is
independent of the policy. Distances are centre to centre, sampled at every control
step (the paper's definition); collisions are physics contacts, so one that begins and
ends between two control steps is still counted.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import asdict, dataclass

import numpy as np

from riskenv.checks import is_number
from riskenv.sim.world import CollisionEvent

COLLISION_KINDS: tuple[str, ...] = ("robot", "obstacle", "wall")
"""The kinds of the other party of a contact, as coded in ``trajectory()["collisions"]``."""


def min_pair_distance(points: np.ndarray) -> float:
    """Smallest distance between two of ``points`` (k, 2), k >= 2."""
    d = points[:, None, :] - points[None, :, :]
    sq = np.einsum("ijk,ijk->ij", d, d)
    np.fill_diagonal(sq, np.inf)
    return float(np.sqrt(sq.min()))


def min_cross_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between a point of ``a`` (k, 2) and one of ``b`` (l, 2)."""
    d = a[:, None, :] - b[None, :, :]
    return float(np.sqrt(np.einsum("ijk,ijk->ij", d, d).min()))


FLOAT_PAIRS_MAX = 40
"""Up to this many robot–robot and robot–obstacle pairs the recorder finds its minimum
distances with :func:`min_squared_distances` in plain floats (numpy's cost per call
dominates on tiny arrays); above, with one numpy distance matrix as
:func:`min_pair_distance` and :func:`min_cross_distance` do. The same doubles."""


def min_squared_distances(
    robots: list[list[float]], obstacles: list[list[float]]
) -> tuple[float, float]:
    """Smallest squared robot–robot and robot–obstacle centre distance (inf where there
    is no pair), from (x, y) lists; squares as ``min_pair_distance`` sums them."""
    rr = ro = math.inf
    for i, (x, y) in enumerate(robots):
        for u, v in robots[i + 1 :]:
            dx, dy = x - u, y - v
            square = dx * dx + dy * dy
            if square < rr:
                rr = square
        for u, v in obstacles:
            dx, dy = x - u, y - v
            square = dx * dx + dy * dy
            if square < ro:
                ro = square
    return rr, ro


def after_obstacle_hit(collisions: np.ndarray, window: float = 1.0) -> np.ndarray:
    """(k,) bool per row of ``trajectory()["collisions"]`` (time, robot, kind, other): a
    robot–robot or robot–wall contact that began within ``window`` s after an obstacle
    hit one of its robots (at the same time or before). Such a robot was pushed: its
    planner's check covers its own commands, not an obstacle's push (docs/safety.md)."""
    collisions = np.asarray(collisions, dtype=float)
    if collisions.size == 0:
        collisions = collisions.reshape(0, 4)
    if collisions.ndim != 2 or collisions.shape[1] != 4:
        raise ValueError(f"collisions must be (k, 4) rows, got shape {collisions.shape}")
    if not (is_number(window) and math.isfinite(window) and window >= 0):
        raise ValueError(f"window must be a finite number of seconds >= 0, got {window!r}")
    obstacle, robot = COLLISION_KINDS.index("obstacle"), COLLISION_KINDS.index("robot")
    hits = collisions[collisions[:, 2] == obstacle]
    out = np.zeros(len(collisions), dtype=bool)
    for k, (time, who, kind, other) in enumerate(collisions):
        if kind == obstacle:
            continue
        robots = {who, other} if kind == robot else {who}
        lag = time - hits[np.isin(hits[:, 1], list(robots)), 0]
        out[k] = bool(((lag >= 0) & (lag <= window)).any())
    return out


@dataclass(frozen=True)
class EpisodeMetrics:
    """One episode's results. ``nan`` where a quantity is undefined.

    success: every robot reached its goal and no collision happened (a harness adds
        its own conditions, such as no solver failure).
    time_to_finish_s: simulated time at which the last robot arrived (nan if not all did).
    min_d_rr_m / min_d_ro_m: smallest robot–robot / robot–obstacle centre distance.
    control_cycles: control steps taken (the paper's "MPC solves" is this count).
    collisions: contact events between a robot and anything, and per kind of the other
        party in ``collisions_robot``, ``collisions_obstacle``, ``collisions_wall``.
    path_length_m: distance each robot travelled; arrival_time_s: when each arrived.
    """

    success: bool
    time_to_finish_s: float
    min_d_rr_m: float
    min_d_ro_m: float
    control_cycles: int
    collisions: int
    collisions_robot: int
    collisions_obstacle: int
    collisions_wall: int
    path_length_m: tuple[float, ...]
    arrival_time_s: tuple[float, ...]

    def as_dict(self) -> dict:
        """A plain dict (tuples as lists), for JSON and CSV writers."""
        out = asdict(self)
        out["path_length_m"] = list(self.path_length_m)
        out["arrival_time_s"] = list(self.arrival_time_s)
        return out


class EpisodeRecorder:
    """Accumulates one episode's ground truth; :meth:`metrics` summarises it."""

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)
        self._robots: list[np.ndarray] = []
        self._obstacles: list[np.ndarray] = []
        self.events: list[CollisionEvent] = []

    def reset(
        self, robot_positions: np.ndarray, obstacle_positions: np.ndarray, goals: np.ndarray
    ) -> None:
        """Start an episode at the given true positions, (n, 2) and (m, 2) m."""
        n = len(robot_positions)
        self.goals = np.array(goals, dtype=float)
        self._robots, self._obstacles, self.events = [], [], []
        self._manoeuvres = [np.zeros(len(obstacle_positions), dtype=np.uint8)]
        self._arrival = np.full(n, math.nan)
        self._min_rr = self._min_ro = math.inf
        self._observe(robot_positions, obstacle_positions)

    def record(
        self,
        robot_positions: np.ndarray,
        obstacle_positions: np.ndarray,
        arrived: np.ndarray,
        events: Iterable[CollisionEvent] = (),
        manoeuvres: np.ndarray | None = None,
    ) -> None:
        """Add one control step: positions after it, robots that arrived in it, contacts,
        and the obstacles' manoeuvres in it ((m,) bit flags of :mod:`riskenv.sim.obstacles`)."""
        self._observe(robot_positions, obstacle_positions)
        m = len(obstacle_positions)
        flags = np.zeros(m, dtype=np.uint8) if manoeuvres is None else manoeuvres
        self._manoeuvres.append(np.array(flags, dtype=np.uint8).reshape(m))
        arrived = np.asarray(arrived, dtype=bool)
        if np.count_nonzero(arrived):  # arrived.any(), without its reduction's cost
            new = arrived & np.isnan(self._arrival)
            self._arrival[new] = round(self.steps * self.dt, 9)  # 6.8, not 6.800000000000001
        self.events.extend(events)

    def _observe(self, robots: np.ndarray, obstacles: np.ndarray) -> None:
        robots, obstacles = np.array(robots, dtype=float), np.array(obstacles, dtype=float)
        self._robots.append(robots)
        self._obstacles.append(obstacles)
        n, m = len(robots), len(obstacles)
        if n * (n - 1) // 2 + n * m <= FLOAT_PAIRS_MAX:
            rr, ro = min_squared_distances(robots.tolist(), obstacles.tolist())
            if n > 1:
                self._min_rr = min(self._min_rr, math.sqrt(rr))
            if n and m:
                self._min_ro = min(self._min_ro, math.sqrt(ro))
        elif n > 1 or (n and m):
            # min_pair_distance and min_cross_distance at once: each robot to every disc
            offset = robots[:, None, :] - np.concatenate([robots, obstacles])
            sq = np.einsum("ijk,ijk->ij", offset, offset)
            if n > 1:
                sq.ravel()[: n * sq.shape[1] : sq.shape[1] + 1] = np.inf  # not a robot to itself
                self._min_rr = min(self._min_rr, math.sqrt(sq[:, :n].min()))
            if len(obstacles):
                self._min_ro = min(self._min_ro, math.sqrt(sq[:, n:].min()))

    @property
    def steps(self) -> int:
        """Control steps recorded since reset."""
        return len(self._robots) - 1

    def metrics(self) -> EpisodeMetrics:
        """The episode's columns so far."""
        robots = np.stack(self._robots)
        path = np.hypot(*np.diff(robots, axis=0).transpose(2, 0, 1)).sum(axis=0)
        all_arrived = bool(np.all(~np.isnan(self._arrival)))
        kinds = Counter(e.other_kind for e in self.events)
        return EpisodeMetrics(
            success=all_arrived and not self.events,
            time_to_finish_s=float(np.max(self._arrival)) if all_arrived else math.nan,
            min_d_rr_m=self._min_rr if math.isfinite(self._min_rr) else math.nan,
            min_d_ro_m=self._min_ro if math.isfinite(self._min_ro) else math.nan,
            control_cycles=self.steps,
            collisions=len(self.events),
            collisions_robot=kinds["robot"],
            collisions_obstacle=kinds["obstacle"],
            collisions_wall=kinds["wall"],
            path_length_m=tuple(float(v) for v in path),
            arrival_time_s=tuple(float(v) for v in self._arrival),
        )

    def trajectory(self) -> dict[str, np.ndarray]:
        """Arrays for saving and plotting: time (T+1,), robots (T+1, n, 2),
        obstacles (T+1, m, 2), goals (n, 2), arrival_time (n,), manoeuvres (T+1, m)
        uint8: row t holds the bit flags (:data:`riskenv.sim.obstacles.MANOEUVRES`) of what
        broke obstacle j's constant velocity in the step that ended at time[t] (row 0 is
        zero), and collisions (k, 4), one row per contact event: time (s), robot, kind of
        the other party (:data:`COLLISION_KINDS` index: 0 robot, 1 obstacle, 2 wall), its
        index (-1: wall). Ground truth, for evaluation only."""
        robots = np.stack(self._robots)
        events = [(e.time, e.robot, COLLISION_KINDS.index(e.other_kind), e.other)
                  for e in self.events]  # fmt: skip
        return {
            "time": np.round(np.arange(len(robots)) * self.dt, 9),
            "robots": robots,
            "obstacles": np.stack(self._obstacles),
            "goals": self.goals.copy(),
            "arrival_time": self._arrival.copy(),
            "manoeuvres": np.stack(self._manoeuvres),
            "collisions": np.asarray(events, dtype=float).reshape(-1, 4),
        }
