"""Initial layouts: robot starts and goals, obstacle starts and velocities (paper §3.2).

Each placement rule is a frozen dataclass with a ``sample(scenario, rng)`` method that
returns a :class:`Layout` whose discs do not overlap. Sampling is bounded: a request
that cannot fit fails with :class:`PlacementError` after ``max_tries`` attempts per
disc, never loops forever. Rejection sampling can still jam on a seed whose first
discs leave no room for the last ones (``paper-5r4o`` seed 52193): the environment
samples through :func:`sample_layout`, which then restarts the whole layout from the
same stream, up to :data:`MAX_RESTARTS` times, so every seed places and a seed that
placed at once keeps its layout (``benchmarks/check_placement.py`` checks 100,000
seeds per preset). Rules that are fixed patterns also ``check`` up front that
the pattern fits the workspace, so that a bad scenario fails when it is built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

FILL_LIMIT = 0.35
"""Largest share of the free area that random placement accepts to fill with discs."""


MAX_RESTARTS = 50
"""How many times :func:`sample_layout` restarts a layout that jammed."""


class PlacementError(ValueError):
    """The requested discs cannot be placed without overlap in the workspace."""


class Arena(Protocol):
    """What a placement rule reads of a scenario (:class:`~riskenv.scenarios.scenario.Scenario`
    is one): the room, the discs and their counts, the obstacles' speeds and the rule."""

    @property
    def workspace(self) -> tuple[float, float]: ...
    @property
    def n_robots(self) -> int: ...
    @property
    def n_obstacles(self) -> int: ...
    @property
    def robot_radius(self) -> float: ...
    @property
    def obstacle_radius(self) -> float: ...
    @property
    def obstacle_speed(self) -> tuple[float, float]: ...
    @property
    def obstacle_max_speed(self) -> float: ...
    @property
    def placement(self) -> Placement: ...
    @property
    def geometry(self) -> tuple[tuple[float, float], float, float, tuple[int, int]]: ...


def sample_layout(scenario: Arena, rng: np.random.Generator) -> tuple[Layout, int]:
    """``scenario.placement.sample`` with up to :data:`MAX_RESTARTS` restarts of the whole
    layout, drawn on from ``rng`` (so deterministic per seed), when one jams; returns
    the layout and the restarts it took. :class:`PlacementError` after the last."""
    for restart in range(MAX_RESTARTS + 1):
        try:
            return scenario.placement.sample(scenario, rng), restart
        except PlacementError as err:
            last = err
    raise PlacementError(f"{last} (and on {MAX_RESTARTS} restarts of the whole layout)")


@dataclass(frozen=True)
class Layout:
    """Initial conditions of one episode; all arrays in metres (velocities in m/s)."""

    starts: np.ndarray  # (n_robots, 2)
    goals: np.ndarray  # (n_robots, 2)
    obstacle_positions: np.ndarray  # (n_obstacles, 2)
    obstacle_velocities: np.ndarray  # (n_obstacles, 2)

    def __post_init__(self) -> None:
        for name in ("starts", "goals", "obstacle_positions", "obstacle_velocities"):
            value = getattr(self, name)
            try:
                array = np.array(value, dtype=float)
            except (TypeError, ValueError):
                raise PlacementError(
                    f"layout {name} must be an array of numbers, got {value!r}"
                ) from None
            if array.size == 0:
                array = array.reshape(0, 2)
            object.__setattr__(self, name, array)


class Placement(Protocol):
    """A rule that draws a :class:`Layout` for a scenario from a random generator."""

    def check(self, scenario: Arena) -> None:
        """Raise :class:`PlacementError` if the rule can never fit ``scenario``."""

    def sample(self, scenario: Arena, rng: np.random.Generator) -> Layout:
        """Draw a non-overlapping layout."""


# --------------------------------------------------------------------------- helpers


def _too_close(
    point: np.ndarray, centres: np.ndarray, radii: np.ndarray, radius: float, gap: float
) -> bool:
    """True if a disc at ``point`` comes within ``gap`` of any disc in ``centres``."""
    if len(centres) == 0:
        return False
    dist = np.hypot(*(centres - point).T)
    return bool(np.any(dist < radii + radius + gap))


def sample_discs(
    rng: np.random.Generator,
    count: int,
    low: np.ndarray,
    high: np.ndarray,
    radius: float,
    placed: tuple[np.ndarray, np.ndarray],
    clearance: float,
    max_tries: int,
    what: str,
    label: tuple[int, int] | None = None,
) -> np.ndarray:
    """Rejection-sample ``count`` disc centres uniformly in the box ``[low, high]``.

    A new disc keeps ``clearance`` metres of free space from the discs in ``placed``
    (centres ``(k, 2)`` and radii ``(k,)``) and from the ones sampled before it.
    ``label`` = (index of the first disc, total) for the error message.
    """
    first, total = label if label is not None else (0, count)
    centres, radii = (np.asarray(a, dtype=float) for a in placed)
    centres, radii = centres.reshape(-1, 2), radii.reshape(-1)
    out = np.empty((count, 2))
    for i in range(count):
        for _ in range(max_tries):
            point = rng.uniform(low, high)
            if not _too_close(point, centres, radii, radius, clearance):
                break
        else:
            raise PlacementError(
                f"could not place {what} {first + i + 1} of {total} without overlap after "
                f"{max_tries} tries in the box {np.round(low, 2).tolist()}–"
                f"{np.round(high, 2).tolist()} m (disc radius {radius} m, clearance "
                f"{clearance} m): enlarge the workspace or place fewer discs"
            )
        out[i] = point
        centres = np.vstack([centres, point])
        radii = np.append(radii, radius)
    return out


def sample_velocities(
    rng: np.random.Generator,
    count: int,
    speed: tuple[float, float],
    heading: float | None = None,
    spread: float = math.pi,
) -> np.ndarray:
    """Obstacle velocities: speed uniform in ``speed``, heading uniform.

    With ``heading`` given, the heading is ``±heading`` (sign drawn at random) plus a
    uniform offset in ``[-spread, spread]``; without it the heading is uniform on the
    circle.
    """
    if heading is None:
        angles = rng.uniform(-math.pi, math.pi, count)
    else:
        sign = rng.choice([-1.0, 1.0], count)
        angles = sign * heading + rng.uniform(-spread, spread, count)
    speeds = rng.uniform(speed[0], speed[1], count)
    return np.column_stack([speeds * np.cos(angles), speeds * np.sin(angles)])


def check_layout(
    layout: Layout,
    workspace: tuple[float, float],
    robot_radius: float,
    obstacle_radius: float,
    counts: tuple[int, int],
    obstacle_max_speed: float = math.inf,
) -> None:
    """Raise :class:`PlacementError` unless ``layout`` is a valid episode start.

    Valid: ``counts`` = (robots, obstacles) rows of shape 2, every disc inside the
    ``workspace`` walls, no two start discs overlapping or touching, goals far enough
    apart for robots parked on them, and no obstacle faster than ``obstacle_max_speed``.
    """
    n, m = counts
    expected = {
        "starts": (n, 2),
        "goals": (n, 2),
        "obstacle_positions": (m, 2),
        "obstacle_velocities": (m, 2),
    }
    for name, shape in expected.items():
        value = getattr(layout, name)
        if value.shape != shape:
            raise PlacementError(f"layout {name} must have shape {shape}, got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise PlacementError(f"layout {name} must be finite, got {value.tolist()}")
    rr, ro = robot_radius, obstacle_radius
    size = np.asarray(workspace, dtype=float)
    for name, points, r in (
        ("robot start", layout.starts, rr),
        ("goal", layout.goals, rr),
        ("obstacle", layout.obstacle_positions, ro),
    ):
        outside = np.any((points < r) | (points > size - r), axis=1)
        if np.any(outside):
            i = int(np.argmax(outside))
            raise PlacementError(
                f"{name} {i} at {points[i].tolist()} does not fit inside the "
                f"{size[0]} x {size[1]} m workspace (disc radius {r} m)"
            )
    speed = np.hypot(*layout.obstacle_velocities.T) if m else np.empty(0)
    if np.any(speed > obstacle_max_speed):
        j = int(np.argmax(speed))
        raise PlacementError(
            f"obstacle {j} starts at {speed[j]:.3f} m/s, faster than obstacle_max_speed "
            f"{obstacle_max_speed} m/s"
        )
    discs = np.vstack([layout.starts, layout.obstacle_positions])
    radii = np.concatenate([np.full(n, rr), np.full(m, ro)])
    _check_apart(discs, radii, "start discs")
    _check_apart(layout.goals, np.full(n, rr), "goals")


def _check_apart(centres: np.ndarray, radii: np.ndarray, what: str) -> None:
    """Raise if any two discs overlap or touch (centre distance <= sum of radii)."""
    if len(centres) < 2:
        return
    dist = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    limit = radii[:, None] + radii[None, :]
    bad = np.triu(dist <= limit, k=1)
    if np.any(bad):
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise PlacementError(
            f"{what} {i} and {j} overlap: centres {dist[i, j]:.3f} m apart, "
            f"need more than {limit[i, j]:.3f} m"
        )


def place_obstacles(
    scenario: Arena,
    rng: np.random.Generator,
    starts: np.ndarray,
    box: tuple[np.ndarray, np.ndarray],
    clearance: float,
    max_tries: int,
    heading: float | None = None,
    spread: float = math.pi,
) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle starts in ``box`` clear of the robots, and their velocities."""
    m = scenario.n_obstacles
    placed = (starts, np.full(len(starts), scenario.robot_radius))
    positions = sample_discs(
        rng, m, *box, scenario.obstacle_radius, placed, clearance, max_tries, "obstacle"
    )
    velocities = sample_velocities(rng, m, scenario.obstacle_speed, heading, spread)
    return positions, velocities


def _inner_box(scenario: Arena, radius: float, margin: float) -> tuple[np.ndarray, np.ndarray]:
    size = np.asarray(scenario.workspace, dtype=float)
    return np.full(2, margin + radius), size - margin - radius


# -------------------------------------------------------------------------- placements


@dataclass(frozen=True)
class RandomPlacement:
    """Starts, goals and obstacles uniform in the workspace (rejection sampling).

    ``margin``: free band along the walls (m). ``clearance``: free space between start
    discs and between goals (m). ``obstacle_clearance``: free space between an obstacle
    and a robot at start (m). ``min_travel``: smallest start-to-goal distance (m).
    """

    margin: float = 0.5
    clearance: float = 0.3
    obstacle_clearance: float = 1.0
    min_travel: float = 2.0
    max_tries: int = 1000

    def check(self, scenario: Arena) -> None:
        w, h = scenario.workspace
        free = (w - 2 * self.margin) * (h - 2 * self.margin)
        need = scenario.n_robots * math.pi * (scenario.robot_radius + self.clearance / 2) ** 2
        gap = max(self.clearance, self.obstacle_clearance) / 2
        need += scenario.n_obstacles * math.pi * (scenario.obstacle_radius + gap) ** 2
        w_in, h_in = (v - 2 * (self.margin + scenario.robot_radius) for v in (w, h))
        if self.min_travel > math.hypot(max(w_in, 0), max(h_in, 0)):
            raise PlacementError(
                f"min_travel {self.min_travel} m is longer than the {w} x {h} m workspace "
                f"allows (at most {math.hypot(max(w_in, 0), max(h_in, 0)):.2f} m between "
                "goal and start): lower min_travel or enlarge the workspace"
            )
        # Random sequential packing jams near half the area; bounded tries give up well
        # before that, so refuse requests above a third of the free area up front.
        if free <= 0 or need > FILL_LIMIT * free:
            raise PlacementError(
                f"{scenario.n_robots} robots and {scenario.n_obstacles} obstacles cannot "
                f"be sampled without overlap in a {w} x {h} m workspace (they need "
                f"{need:.1f} m² of the {max(free, 0):.1f} m² free): enlarge the workspace "
                "or place fewer discs"
            )

    def sample(self, scenario: Arena, rng: np.random.Generator) -> Layout:
        n, rr = scenario.n_robots, scenario.robot_radius
        box = _inner_box(scenario, rr, self.margin)
        none = (np.empty((0, 2)), np.empty(0))
        starts = sample_discs(rng, n, *box, rr, none, self.clearance, self.max_tries, "robot start")
        goals = np.empty((n, 2))
        for i in range(n):
            # Each goal clear of the other goals, and at least min_travel from its start.
            placed = (
                np.vstack([goals[:i], starts[i]]),
                np.append(np.full(i, rr), self.min_travel - rr - self.clearance),
            )
            goals[i] = sample_discs(
                rng, 1, *box, rr, placed, self.clearance, self.max_tries, "goal", (i, n)
            )[0]
        obs_box = _inner_box(scenario, scenario.obstacle_radius, self.margin)
        positions, velocities = place_obstacles(
            scenario, rng, starts, obs_box, self.obstacle_clearance, self.max_tries
        )
        return Layout(starts, goals, positions, velocities)


@dataclass(frozen=True)
class FixedPlacement:
    """A layout given by the user, the same every episode (checked, never resampled)."""

    starts: tuple[tuple[float, float], ...]
    goals: tuple[tuple[float, float], ...]
    obstacle_positions: tuple[tuple[float, float], ...] = ()
    obstacle_velocities: tuple[tuple[float, float], ...] = ()

    def layout(self) -> Layout:
        """The layout as arrays of shape ``(k, 2)``."""

        def arr(points: tuple) -> np.ndarray:
            return np.asarray(points, dtype=float).reshape(-1, 2)

        return Layout(
            arr(self.starts),
            arr(self.goals),
            arr(self.obstacle_positions),
            arr(self.obstacle_velocities),
        )

    def check(self, scenario: Arena) -> None:
        for name in ("starts", "goals", "obstacle_positions", "obstacle_velocities"):
            points = getattr(self, name)
            if any(len(p) != 2 for p in points):
                raise PlacementError(f"FixedPlacement {name} must be (x, y) pairs, got {points!r}")
        check_layout(self.layout(), *scenario.geometry, scenario.obstacle_max_speed)

    def sample(self, scenario: Arena, rng: np.random.Generator) -> Layout:
        return self.layout()
