"""Optimal reciprocal collision avoidance (ORCA) as pure, vectorised functions.

Written from van den Berg, Guy, Lin and Manocha, "Reciprocal n-body collision
avoidance" (ISRR 2011), the algorithm of the RVO2 library (no RVO2 code is used).

A half-plane of velocities is a line ``(point, direction)``, ``direction`` a unit
vector; the permitted velocities lie on its left: det(direction, v − point) >= 0.
Arrays are ``(..., 2)``; functions broadcast over the leading dimensions.

- :func:`orca_half_plane`: for robot A and a neighbour B with relative position
  p = p_B − p_A and relative velocity v_rel = v_A − v_B, ``u`` is the smallest change of
  v_rel that takes it to the boundary of the velocity obstacle VO^τ (the cone of the
  combined disc truncated at time τ, or the disc of radius r/Δt around p/Δt when the
  discs already overlap); A takes the share ``responsibility`` of it (½ between two
  reciprocating robots, 1 against an obstacle that does not react):
  ORCA^τ_A|B = {v : (v − (v_A + ½u))·n >= 0}.
- :func:`obstacle_half_planes`: the same velocity obstacle for a moving disc obstacle,
  from a belief's mean position and mean velocity, with full responsibility.
- :func:`wall_half_planes`: a static half-plane per nearby wall of the workspace.
- :func:`linear_program`: the velocity closest to the preferred one in the
  intersection of the half-planes and the disc ||v|| <= max_speed, by the incremental
  2D linear program; when that set is empty, the 3D linear program that minimises the
  largest violation of the soft half-planes while keeping the hard ones (RVO2 keeps its
  static obstacles hard; here the walls).
- :func:`orca_velocities`: RVO2's step for n agents without obstacles.

The linear programs are sequential per robot, so they are compiled by numba
(``cache=True``); everything else is numpy, and the neighbour search is a k-d tree.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from controllers.risk import kappa, sigma_max
from riskenv.checks import is_integer, is_number

EPSILON = 1e-5
"""Tolerance of the linear programs for parallel lines (RVO2's value)."""


def _det(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """det([a b]) = a_x·b_y − a_y·b_x over the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _unit(w: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w / ||w||, ||w||), with ``fallback`` where w is (numerically) zero."""
    length = np.hypot(w[..., 0], w[..., 1])
    tiny = length < 1e-12
    safe = np.where(tiny, 1.0, length)[..., None]
    return np.where(tiny[..., None], fallback, w / safe), length


def orca_half_plane(
    relative_position: ArrayLike,
    relative_velocity: ArrayLike,
    velocity: ArrayLike,
    *,
    combined_radius: ArrayLike,
    time_horizon: float,
    dt: float,
    responsibility: ArrayLike = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """The ORCA half-plane of robot A induced by B, as (point, direction).

    Args:
        relative_position: p_B − p_A (m); relative_velocity: v_A − v_B (m/s);
        velocity: v_A, A's current velocity (m/s); all (..., 2).
        combined_radius: r = r_A + r_B (m), broadcast to (...).
        time_horizon: τ (s), the VO's truncation. dt: Δt (s), the horizon used
            instead when the discs already overlap (they must separate within a step).
        responsibility: A's share of u, broadcast to (...).
    """
    p = np.asarray(relative_position, dtype=float)
    v_rel = np.asarray(relative_velocity, dtype=float)
    r = np.asarray(combined_radius, dtype=float)[..., None]
    share = np.asarray(responsibility, dtype=float)[..., None]
    dist_sq = np.sum(p * p, axis=-1, keepdims=True)
    away = np.broadcast_to([1.0, 0.0], p.shape)  # any direction, for exact coincidence
    p_unit, _ = _unit(p, away)

    # The discs do not overlap: VO^τ is the cone of the disc (p, r), cut by the disc
    # (p/τ, r/τ). w runs from that disc's centre to v_rel.
    w = v_rel - p / time_horizon
    w_len_sq = np.sum(w * w, axis=-1, keepdims=True)
    dot1 = np.sum(w * p, axis=-1, keepdims=True)
    on_cutoff = (dot1 < 0.0) & (dot1 * dot1 > r * r * w_len_sq)
    w_unit, w_len = _unit(w, -p_unit)
    cut_dir = np.stack([w_unit[..., 1], -w_unit[..., 0]], axis=-1)
    cut_u = (r / time_horizon - w_len[..., None]) * w_unit
    # Else the nearest boundary point is on a leg: the tangent from the origin at the
    # angle ±asin(r/||p||) from p, left if det(p, w) > 0; both directions point outward.
    leg = np.sqrt(np.maximum(dist_sq - r * r, 0.0))
    px, py = p[..., :1], p[..., 1:]
    safe_sq = np.where(dist_sq > 0.0, dist_sq, 1.0)
    left = np.concatenate([px * leg - py * r, px * r + py * leg], axis=-1) / safe_sq
    right = -np.concatenate([px * leg + py * r, -px * r + py * leg], axis=-1) / safe_sq
    leg_dir = np.where((_det(p, w) > 0.0)[..., None], left, right)
    leg_u = np.sum(v_rel * leg_dir, axis=-1, keepdims=True) * leg_dir - v_rel

    # The discs overlap: the VO over one step Δt is the disc (p/Δt, r/Δt).
    w_col = v_rel - p / dt
    col_unit, col_len = _unit(w_col, -p_unit)
    col_dir = np.stack([col_unit[..., 1], -col_unit[..., 0]], axis=-1)
    col_u = (r / dt - col_len[..., None]) * col_unit

    overlap = dist_sq <= r * r
    direction = np.where(overlap, col_dir, np.where(on_cutoff, cut_dir, leg_dir))
    u = np.where(overlap, col_u, np.where(on_cutoff, cut_u, leg_u))
    return np.asarray(velocity, dtype=float) + share * u, direction


def obstacle_radii(
    base_radius: float, covariances: ArrayLike | None = None, alpha: float | None = None
) -> np.ndarray | float:
    """The combined radius against each obstacle: ``base_radius`` (R_robot + R_obs), plus
    κ(α)·σ_max(Σ) of its position covariance when ``alpha`` is given, (M, 2, 2) → (M,)
    (the inflation of the risk paper's §3.4, applied to ORCA)."""
    if alpha is None:
        return float(base_radius)
    if covariances is None:
        raise ValueError("alpha needs the obstacles' position covariances, got None")
    return base_radius + kappa(alpha) * sigma_max(covariances)


def obstacle_half_planes(
    position: ArrayLike,
    velocity: ArrayLike,
    means: ArrayLike,
    mean_velocities: ArrayLike,
    covariances: ArrayLike | None = None,
    *,
    robot_radius: float,
    obstacle_radius: float,
    time_horizon: float,
    dt: float,
    alpha: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity-obstacle half-planes of robot(s) against moving disc obstacles.

    Full responsibility: the obstacle does not react, so the robot takes all of u.
    ``position``, ``velocity``: (..., 2) of the robot; ``means``, ``mean_velocities``:
    (..., M, 2) of its belief; ``covariances`` (..., M, 2, 2) are needed only with
    ``alpha``, which inflates each combined radius R_robot + R_obs by κ(α)·σ_max.
    Returns points and directions (..., M, 2).
    """
    position = np.asarray(position, dtype=float)[..., None, :]
    velocity = np.asarray(velocity, dtype=float)[..., None, :]
    radius = obstacle_radii(robot_radius + obstacle_radius, covariances, alpha)
    return orca_half_plane(
        np.asarray(means, dtype=float) - position,
        velocity - np.asarray(mean_velocities, dtype=float),
        velocity,
        combined_radius=radius,
        time_horizon=time_horizon,
        dt=dt,
        responsibility=1.0,
    )


def wall_half_planes(
    positions: ArrayLike,
    workspace: tuple[float, float],
    *,
    clearance: float,
    time_horizon: float,
    dt: float,
    max_speed: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One static half-plane per wall of ``[0, w] × [0, h]``: v·n <= d/τ, (n, 4).

    n is the wall's outward normal and d = (distance to the wall) − ``clearance`` the
    gap left: moving toward the wall faster than d/τ would close it within τ. (A wall
    is a half-space, so this is its exact velocity obstacle; simpler than RVO2's
    polygon edges, which walls do not need.) A robot already too close (d < 0) must
    move off by −d within one step Δt: v·n <= d/Δt. Walls with d >= τ·max_speed cannot
    bind and are marked invalid. Walls are ordered left, right, bottom, top.
    Returns points (n, 4, 2), directions (n, 4, 2) and valid (n, 4).
    """
    x = np.asarray(positions, dtype=float)
    width, height = workspace
    gaps = np.stack([x[:, 0], width - x[:, 0], x[:, 1], height - x[:, 1]], axis=1) - clearance
    normals = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    bound = np.where(gaps >= 0.0, gaps / time_horizon, gaps / dt)  # limit on v·n
    points = bound[..., None] * normals
    directions = np.broadcast_to(np.stack([-normals[:, 1], normals[:, 0]], axis=1), points.shape)
    return points, directions.copy(), gaps < time_horizon * max_speed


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


# ------------------------------------------------------------------- linear programs
# A line is a row [point_x, point_y, direction_x, direction_y]. The permitted side of
# line i is left: det(d_i, v − p_i) >= 0; v violates it when det(d_i, p_i − v) > 0.


@njit(cache=True)
def _violation(lines, i, x, y):
    """How far (x, y) lies on the forbidden side of line i (> 0: violated)."""
    return lines[i, 2] * (lines[i, 1] - y) - lines[i, 3] * (lines[i, 0] - x)


@njit(cache=True)
def _lp1(lines, i, radius, opt, direction_opt, out):
    """The best point on line i within the disc and lines 0 … i−1; False if none."""
    px, py, dx, dy = lines[i, 0], lines[i, 1], lines[i, 2], lines[i, 3]
    dot = px * dx + py * dy
    disc = dot * dot + radius * radius - (px * px + py * py)
    if disc < 0.0:
        return False  # line i misses the max-speed disc
    root = np.sqrt(disc)
    t_left, t_right = -dot - root, -dot + root
    for j in range(i):
        qx, qy, ex, ey = lines[j, 0], lines[j, 1], lines[j, 2], lines[j, 3]
        denom = dx * ey - dy * ex  # det(d_i, d_j)
        numer = ex * (py - qy) - ey * (px - qx)  # det(d_j, p_i − p_j)
        if abs(denom) <= EPSILON:
            if numer < 0.0:
                return False  # parallel, and line i lies outside line j
            continue
        t = numer / denom
        if denom >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False
    if direction_opt:
        t = t_right if opt[0] * dx + opt[1] * dy > 0.0 else t_left
    else:
        t = min(max(dx * (opt[0] - px) + dy * (opt[1] - py), t_left), t_right)
    out[0], out[1] = px + t * dx, py + t * dy
    return True


@njit(cache=True)
def _lp2(lines, n, radius, opt, direction_opt, result):
    """Incremental 2D LP over lines 0 … n−1; returns n, or the first infeasible line."""
    if direction_opt:  # opt is a unit direction: the farthest point along it
        result[0], result[1] = opt[0] * radius, opt[1] * radius
    else:
        norm = np.sqrt(opt[0] * opt[0] + opt[1] * opt[1])
        scale = radius / norm if norm > radius else 1.0
        result[0], result[1] = opt[0] * scale, opt[1] * scale
    for i in range(n):
        violated = _violation(lines, i, result[0], result[1]) > 0.0
        if violated and not _lp1(lines, i, radius, opt, direction_opt, result):
            return i  # result stays the best point of lines 0 … i−1
    return n


@njit(cache=True)
def _lp3(lines, n, n_hard, begin, radius, result, proj):
    """3D LP: minimise the largest violation of the soft lines n_hard … n−1 (the paper's fallback
    for densely packed conditions)."""
    distance = 0.0
    opt = np.empty(2)
    saved = np.empty(2)
    for i in range(begin, n):
        px, py, dx, dy = lines[i, 0], lines[i, 1], lines[i, 2], lines[i, 3]
        if _violation(lines, i, result[0], result[1]) <= distance:
            continue
        m = 0
        for j in range(n_hard):
            proj[m] = lines[j]
            m += 1
        for j in range(n_hard, i):  # where line j is violated as much as line i
            qx, qy, ex, ey = lines[j, 0], lines[j, 1], lines[j, 2], lines[j, 3]
            denom = dx * ey - dy * ex
            if abs(denom) <= EPSILON:
                if dx * ex + dy * ey > 0.0:
                    continue  # same direction: never the binding one
                proj[m, 0], proj[m, 1] = 0.5 * (px + qx), 0.5 * (py + qy)
            else:
                t = (ex * (py - qy) - ey * (px - qx)) / denom
                proj[m, 0], proj[m, 1] = px + t * dx, py + t * dy
            bx, by = ex - dx, ey - dy
            norm = np.sqrt(bx * bx + by * by)
            proj[m, 2], proj[m, 3] = bx / norm, by / norm
            m += 1
        saved[0], saved[1] = result[0], result[1]
        opt[0], opt[1] = -dy, dx  # into line i's permitted side
        if _lp2(proj, m, radius, opt, True, result) < m:
            result[0], result[1] = saved[0], saved[1]  # only by rounding: keep the last
        distance = _violation(lines, i, result[0], result[1])


@njit(cache=True)
def _pack(points, directions, valid, a, begin, end, lines, m):
    """Append robot a's valid lines of slots begin … end−1 to ``lines`` from row m."""
    for s in range(begin, end):
        if valid[a, s]:
            lines[m, 0], lines[m, 1] = points[a, s, 0], points[a, s, 1]
            lines[m, 2], lines[m, 3] = directions[a, s, 0], directions[a, s, 1]
            m += 1
    return m


@njit(cache=True)
def _solve(points, directions, valid, n_hard, preferred, max_speed, out, fallback):
    """Per robot: pack its valid lines (hard slots first), 2D LP, 3D LP if infeasible."""
    n, slots = valid.shape
    lines = np.empty((slots, 4))
    proj = np.empty((slots, 4))
    result = np.empty(2)
    for a in range(n):
        hard = _pack(points, directions, valid, a, 0, n_hard, lines, 0)
        m = _pack(points, directions, valid, a, n_hard, slots, lines, hard)
        fail = _lp2(lines, m, max_speed, preferred[a], False, result)
        fallback[a] = fail < m
        if fail < m:
            _lp3(lines, m, hard, fail, max_speed, result, proj)
        out[a, 0], out[a, 1] = result[0], result[1]


def linear_program(
    points: ArrayLike,
    directions: ArrayLike,
    preferred: ArrayLike,
    max_speed: float,
    *,
    valid: ArrayLike | None = None,
    n_hard: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """The new velocities of n robots from their half-planes.

    ``points``, ``directions``: (n, L, 2), or (L, 2) for one robot; ``valid``: (n, L)
    mask of the lines in use (all by default); the first ``n_hard`` slots are hard
    (kept in the 3D fallback). Returns velocities (n, 2) (or (2,)) closest to
    ``preferred`` within the half-planes and ||v|| <= ``max_speed``, and a bool per robot:
    whether the half-planes were infeasible and the 3D fallback chose the velocity.
    """
    p = np.asarray(points, dtype=float)
    single = p.ndim == 2
    p = p.reshape(-1, p.shape[-2], 2)
    d = np.asarray(directions, dtype=float).reshape(p.shape)
    mask = np.ones(p.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    pref = np.asarray(preferred, dtype=float).reshape(-1, 2)
    out, fallback = np.empty((len(p), 2)), np.empty(len(p), dtype=bool)
    _solve(p, d, mask.reshape(p.shape[:2]), int(n_hard), pref, float(max_speed), out, fallback)
    return (out[0], fallback[0]) if single else (out, fallback)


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
    x = check_points("positions", positions)
    v = check_points("velocities", velocities, len(x))
    preferred_velocities = check_points("preferred_velocities", preferred_velocities, len(x))
    for name, value, low in (("radius", radius, 0.0), ("max_speed", max_speed, 0.0),
                             ("neighbor_dist", neighbor_dist, 0.0)):  # fmt: skip
        check_scalar(name, value, low, strict=False)
    for name, value in (("time_horizon", time_horizon), ("dt", dt)):
        check_scalar(name, value, 0.0, strict=True)
    if not is_integer(max_neighbors) or max_neighbors < 0:
        raise ValueError(f"max_neighbors must be an integer >= 0, got {max_neighbors!r}")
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
