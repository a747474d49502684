"""Patterned placements: crossing lanes (the paper presets), a circle swap, two streams.

Each pattern fixes nominal starts and goals, adds a seeded uniform jitter, and samples
obstacles in a region where they cross the robots' paths. ``check`` fails up front if
the nominal pattern itself overlaps or leaves the workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from riskenv.scenarios.placement import (
    Arena,
    Layout,
    PlacementError,
    check_layout,
    place_obstacles,
)


def _check_pattern(
    scenario: Arena, starts: np.ndarray, goals: np.ndarray, jitter: float, what: str
) -> None:
    """Fail with a clear message if the nominal robot pattern, jittered, may not fit.

    A jitter of ±j per axis moves a point by at most j·√2, so the pattern is checked
    with discs grown by that much: a pattern that passes never overlaps when jittered.
    """
    empty = np.empty((0, 2))
    probe = Layout(starts, goals, empty, empty)
    grown = scenario.robot_radius + jitter * math.sqrt(2)
    try:
        check_layout(probe, scenario.workspace, grown, 0.0, (scenario.n_robots, 0))
    except PlacementError as err:
        raise PlacementError(
            f"the {what} pattern does not fit {scenario.n_robots} robots in the "
            f"{scenario.workspace[0]} x {scenario.workspace[1]} m workspace: {err}"
        ) from None


OBSTACLE_FILL_LIMIT = 0.45
"""Largest share of a pattern's grown obstacle box that its obstacles may fill."""


def _check_obstacle_room(
    scenario: Arena, box: tuple[np.ndarray, np.ndarray], clearance: float
) -> None:
    """Fail up front if the obstacles' discs (radius R_obs + clearance/2) would fill more
    than :data:`OBSTACLE_FILL_LIMIT` of their box grown by that radius: rejection
    sampling jams near 0.55."""
    m = scenario.n_obstacles
    if m == 0:
        return
    reach = scenario.obstacle_radius + clearance / 2
    low, high = box
    room = float(np.prod(np.maximum(high - low, 0.0) + 2 * reach))
    need = m * math.pi * reach**2
    if np.any(high < low) or need > OBSTACLE_FILL_LIMIT * room:
        raise PlacementError(
            f"{m} obstacles cannot be sampled without overlap in their box "
            f"{np.round(low, 2).tolist()}–{np.round(high, 2).tolist()} m (they need "
            f"{need:.1f} m² of {room:.1f} m²): place fewer obstacles or enlarge the workspace"
        )


def _sample_pattern(
    scenario: Arena,
    rng: np.random.Generator,
    nominal: tuple[np.ndarray, np.ndarray],
    jitter: float,
    obstacle_box: tuple[np.ndarray, np.ndarray],
    obstacle_clearance: float,
    max_tries: int,
    heading: float | None = None,
    spread: float = math.pi,
) -> Layout:
    """Jitter the nominal robot pattern and sample obstacles around it."""
    starts, goals = nominal
    if jitter > 0:
        starts = starts + rng.uniform(-jitter, jitter, starts.shape)
        goals = goals + rng.uniform(-jitter, jitter, goals.shape)
    positions, velocities = place_obstacles(
        scenario, rng, starts, obstacle_box, obstacle_clearance, max_tries, heading, spread
    )
    layout = Layout(starts, goals, positions, velocities)
    check_layout(layout, *scenario.geometry)
    return layout


def _box(scenario: Arena, fx: tuple[float, float], fy: tuple[float, float]) -> tuple:
    """The box spanning fractions ``fx`` × ``fy`` of the workspace, shrunk by R_obs."""
    w, h = scenario.workspace
    r = scenario.obstacle_radius
    low = np.array([max(fx[0] * w, r), max(fy[0] * h, r)])
    high = np.array([min(fx[1] * w, w - r), min(fy[1] * h, h - r)])
    return low, high


class _Pattern:
    """What every pattern shares: check the nominal pattern, jitter it, add obstacles.

    Subclasses are frozen dataclasses with ``jitter``, ``obstacle_clearance`` and
    ``max_tries`` fields and a ``_nominal(scenario) -> (starts, goals)`` method.
    """

    _label = "pattern"

    def _obstacle_box(self, scenario: Arena) -> tuple[np.ndarray, np.ndarray]:
        return _box(scenario, (0.25, 0.75), (0.25, 0.75))  # the central square

    def _heading(self) -> tuple[float | None, float]:
        return None, math.pi  # uniform headings

    def check(self, scenario: Arena) -> None:
        starts, goals = self._nominal(scenario)
        _check_pattern(scenario, starts, goals, self.jitter, self._label)
        _check_obstacle_room(scenario, self._obstacle_box(scenario), self.obstacle_clearance)

    def sample(self, scenario: Arena, rng: np.random.Generator) -> Layout:
        return _sample_pattern(
            scenario, rng, self._nominal(scenario), self.jitter, self._obstacle_box(scenario),
            self.obstacle_clearance, self.max_tries, *self._heading(),
        )  # fmt: skip


@dataclass(frozen=True)
class LanesPlacement(_Pattern):
    """Robots cross the workspace left to right in reversed order, so paths cross.

    Robot ``i`` starts at ``x = margin`` at the ``i``-th of ``n`` evenly spaced heights
    and goes to ``x = width - margin`` at the ``(n-1-i)``-th, so every path crosses the
    centre. Obstacles start in the central box ``band_x`` × ``band_y`` (fractions of
    the width and height), where the lanes cross, and move up or down (heading ±90°
    within ``spread`` rad), across the lanes. Starts and goals get a uniform jitter of
    ±``jitter`` m per axis.
    """

    margin: float = 1.5
    jitter: float = 0.3
    band_x: tuple[float, float] = (0.35, 0.65)
    band_y: tuple[float, float] = (0.25, 0.75)
    spread: float = math.pi / 6
    obstacle_clearance: float = 1.0
    max_tries: int = 1000

    def _nominal(self, scenario: Arena) -> tuple[np.ndarray, np.ndarray]:
        n = scenario.n_robots
        w, h = scenario.workspace
        ys = h * np.arange(1, n + 1) / (n + 1)
        starts = np.column_stack([np.full(n, self.margin), ys])
        goals = np.column_stack([np.full(n, w - self.margin), ys[::-1]])
        return starts, goals

    _label = "lanes"

    def _obstacle_box(self, scenario: Arena) -> tuple[np.ndarray, np.ndarray]:
        return _box(scenario, self.band_x, self.band_y)

    def _heading(self) -> tuple[float | None, float]:
        return math.pi / 2, self.spread  # up or down, across the lanes


@dataclass(frozen=True)
class CirclePlacement(_Pattern):
    """Robots evenly spaced on a circle about the workspace centre swap antipodal points.

    ``radius`` in metres; ``None`` uses 40% of the shorter workspace side. Obstacles, if
    any, start in the central square of half the workspace with uniform headings.
    """

    radius: float | None = None
    jitter: float = 0.0
    obstacle_clearance: float = 1.0
    max_tries: int = 1000

    def _nominal(self, scenario: Arena) -> tuple[np.ndarray, np.ndarray]:
        n = scenario.n_robots
        centre = np.asarray(scenario.workspace, dtype=float) / 2
        radius = self.radius if self.radius is not None else 0.4 * min(scenario.workspace)
        angles = 2 * math.pi * np.arange(n) / n
        ring = radius * np.column_stack([np.cos(angles), np.sin(angles)])
        return centre + ring, centre - ring

    _label = "circle"


@dataclass(frozen=True)
class CrossingPlacement(_Pattern):
    """Two single-file streams crossing at right angles at the workspace centre.

    The first ``ceil(n/2)`` robots drive in file along +x at mid-height, the others
    along +y at mid-width; robots in a file are ``spacing`` m apart and keep their
    order. Obstacles start in the central square of half the workspace.
    """

    margin: float = 1.0
    spacing: float = 1.2
    jitter: float = 0.2
    obstacle_clearance: float = 1.0
    max_tries: int = 1000

    def _nominal(self, scenario: Arena) -> tuple[np.ndarray, np.ndarray]:
        n = scenario.n_robots
        w, h = scenario.workspace
        streams = []
        for count, length, across, axis in ((math.ceil(n / 2), w, h, 0), (n // 2, h, w, 1)):
            k = np.arange(count)
            along_start = self.margin + k * self.spacing
            along_goal = length - self.margin - (count - 1 - k) * self.spacing
            pts = [
                np.column_stack([a, np.full(count, across / 2)]) for a in (along_start, along_goal)
            ]
            if axis == 1:
                pts = [p[:, ::-1] for p in pts]
            streams.append(pts)
        starts = np.vstack([streams[0][0], streams[1][0]])
        goals = np.vstack([streams[0][1], streams[1][1]])
        return starts, goals

    _label = "crossing"
