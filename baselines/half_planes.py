"""ORCA's half-planes of permitted velocities: against a robot, a moving obstacle, a wall.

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
  from a belief's mean position and mean velocity, with full responsibility
  (:func:`obstacle_radii`: its combined radius, inflated by κ(α)·σ_max with α).
- :func:`wall_half_planes`: a static half-plane per nearby wall of the workspace.

All numpy, vectorised; the linear programs that intersect the half-planes are in
:mod:`baselines.linear_programs`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from controllers.risk import kappa, sigma_max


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
