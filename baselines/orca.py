"""ORCA for n agents: RVO2's neighbour set and one step, and the one import of ORCA's maths.

Written from van den Berg, Guy, Lin and Manocha, "Reciprocal n-body collision
avoidance" (ISRR 2011), the algorithm of the RVO2 library (no RVO2 code is used).

- :func:`neighbors`: each agent's closest neighbours, by a k-d tree;
- :func:`orca_velocities`: RVO2's step for n agents without obstacles, from the
  half-planes of :mod:`baselines.half_planes` and the linear programs of
  :mod:`baselines.linear_programs`; both modules' public names are re-exported here
  (``from baselines.orca import linear_program, orca_half_plane, ...``);
- :func:`check_orca_inputs` (with :func:`check_points`, :func:`check_scalar`): the
  input checks of :func:`orca_velocities`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from baselines.half_planes import (
    obstacle_half_planes,
    obstacle_radii,
    orca_half_plane,
    wall_half_planes,
)
from baselines.linear_programs import EPSILON, linear_program
from riskenv.checks import is_integer, is_number

__all__ = [
    "EPSILON",
    "check_orca_inputs",
    "check_points",
    "check_scalar",
    "linear_program",
    "neighbors",
    "obstacle_half_planes",
    "obstacle_radii",
    "orca_half_plane",
    "orca_velocities",
    "wall_half_planes",
]


def neighbors(
    positions: ArrayLike,
    *,
    neighbor_dist: float,
    max_neighbors: int,
    tree: cKDTree | None = None,
    queries: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The closest ``max_neighbors`` other points within ``neighbor_dist`` of each point
    (or of the points ``queries`` indexes), nearest first: RVO2's neighbour set, found
    by a k-d tree. Returns indices into ``positions`` and a valid mask, (q, K)."""
    x = np.asarray(positions, dtype=float)
    n = len(x)
    rows = np.arange(n) if queries is None else np.asarray(queries, dtype=int)
    k = min(max_neighbors + 1, n)
    if k < 2:
        return np.zeros((len(rows), 0), dtype=int), np.zeros((len(rows), 0), dtype=bool)
    tree = tree if tree is not None else cKDTree(x)
    _, index = tree.query(x[rows], k=k, distance_upper_bound=neighbor_dist)
    index = index.reshape(len(rows), k)
    valid = (index < n) & (index != rows[:, None])
    order = np.argsort(~valid, axis=1, kind="stable")[:, : k - 1]  # drop self, keep order
    index, valid = np.take_along_axis(index, order, 1), np.take_along_axis(valid, order, 1)
    return np.where(valid, index, 0), valid


def check_points(name: str, value: ArrayLike, count: int | None = None) -> np.ndarray:
    """``value`` as a finite (n, 2) float array (n = ``count`` if given, else >= 1);
    ``ValueError`` naming ``name`` and what it got otherwise."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an (n, 2) array of numbers, got {value!r}") from None
    want = f"({count}, 2)" if count is not None else "(n, 2) with n >= 1"
    if array.ndim != 2 or array.shape[1] != 2 or (count is not None and len(array) != count):
        raise ValueError(f"{name} must have shape {want}, got shape {array.shape}")
    if len(array) == 0:
        raise ValueError(f"{name} must hold at least one agent, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def check_scalar(name: str, value: Any, low: float, strict: bool) -> float:
    """``value`` as a float if it is a finite number > ``low`` (``strict``) or >= ``low``."""
    ok = is_number(value) and (value > low if strict else value >= low)
    if not ok:
        raise ValueError(
            f"{name} must be a finite number {'>' if strict else '>='} {low:g}, got {value!r}"
        )
    return float(value)


def check_orca_inputs(
    positions: ArrayLike,
    velocities: ArrayLike,
    preferred_velocities: ArrayLike,
    *,
    radius: float,
    max_speed: float,
    neighbor_dist: float,
    max_neighbors: int,
    time_horizon: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The checks of :func:`orca_velocities`: its three arrays as float (n, 2), or
    ``ValueError`` naming the first bad argument and what was expected."""
    x = check_points("positions", positions)
    v = check_points("velocities", velocities, len(x))
    preferred = check_points("preferred_velocities", preferred_velocities, len(x))
    for name, value, low in (("radius", radius, 0.0), ("max_speed", max_speed, 0.0),
                             ("neighbor_dist", neighbor_dist, 0.0)):  # fmt: skip
        check_scalar(name, value, low, strict=False)
    for name, value in (("time_horizon", time_horizon), ("dt", dt)):
        check_scalar(name, value, 0.0, strict=True)
    if not is_integer(max_neighbors) or max_neighbors < 0:
        raise ValueError(f"max_neighbors must be an integer >= 0, got {max_neighbors!r}")
    return x, v, preferred


def orca_velocities(
    positions: ArrayLike,
    velocities: ArrayLike,
    preferred_velocities: ArrayLike,
    *,
    radius: float,
    max_speed: float,
    neighbor_dist: float,
    max_neighbors: int,
    time_horizon: float,
    dt: float,
) -> np.ndarray:
    """RVO2's new velocities for one step of n agents without obstacles, (n, 2).

    Every agent has radius ``radius``; per agent: the ``max_neighbors`` closest agents
    within ``neighbor_dist``, one reciprocal half-plane each (responsibility ½, τ =
    ``time_horizon``, Δt = ``dt`` when overlapping), then the LP of
    :func:`linear_program` from its preferred velocity within ``max_speed``.
    """
    x, v, preferred_velocities = check_orca_inputs(
        positions, velocities, preferred_velocities, radius=radius, max_speed=max_speed,
        neighbor_dist=neighbor_dist, max_neighbors=max_neighbors, time_horizon=time_horizon,
        dt=dt,
    )  # fmt: skip
    index, valid = neighbors(x, neighbor_dist=neighbor_dist, max_neighbors=max_neighbors)
    points, directions = orca_half_plane(
        x[index] - x[:, None],
        v[:, None] - v[index],
        v[:, None],
        combined_radius=2.0 * radius,
        time_horizon=time_horizon,
        dt=dt,
    )
    return linear_program(points, directions, preferred_velocities, max_speed, valid=valid)[0]
