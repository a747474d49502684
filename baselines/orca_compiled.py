"""ORCA compiled by numba: the half-planes, the neighbour search and the linear programs
of every agent in one call, beside the numpy reference.

The reference is :mod:`baselines.half_planes` (numpy) with :mod:`baselines.orca`'s k-d
tree; the compiled code here does the same arithmetic in the same order, one agent and
one half-plane at a time, and calls the same compiled linear programs
(:mod:`baselines.linear_programs`), so the two agree to rounding (bit for bit on the
states of the tests); ``tests/test_orca_compiled.py`` holds them together.

- :func:`orca_velocities`: :func:`baselines.orca.orca_velocities` (RVO2's step for n
  agents without obstacles) in one compiled call;
- :func:`rvo_step`: the whole control step of the ``rvo`` policy
  (:class:`baselines.rvo.ORCAPolicy`) from the stacked observations: the team's state,
  preferred velocities, walls, obstacle velocity obstacles, neighbours, reciprocal
  half-planes, both linear programs and the clipped float32 commands.

The neighbour search is a brute-force scan (O(n) per agent, like RVO2's k-d tree result:
the ``max_neighbors`` closest within ``neighbor_dist``, nearest first, ties by index),
which at n <= a few hundred costs less than building a tree.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from baselines.linear_programs import _lp2, _lp3
from baselines.orca import check_points, check_scalar
from riskenv.checks import is_integer

__all__ = ["orca_velocities", "rvo_step"]

_NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
"""Outward normals of the walls left, right, bottom, top (as :func:`wall_half_planes`)."""


@njit(cache=True)
def _half_plane(px, py, vrx, vry, vx, vy, r, share, tau, dt, lines, m):
    """Row m of ``lines``: :func:`baselines.half_planes.orca_half_plane` for one pair."""
    dist_sq = px * px + py * py
    length = math.hypot(px, py)
    ux, uy = (1.0, 0.0) if length < 1e-12 else (px / length, py / length)
    if dist_sq <= r * r:  # overlapping: the disc (p/Δt, r/Δt)
        wx, wy = vrx - px / dt, vry - py / dt
        w_len = math.hypot(wx, wy)
        ex, ey = (-ux, -uy) if w_len < 1e-12 else (wx / w_len, wy / w_len)
        dx, dy = ey, -ex
        cx, cy = (r / dt - w_len) * ex, (r / dt - w_len) * ey
    else:
        wx, wy = vrx - px / tau, vry - py / tau
        w_len_sq = wx * wx + wy * wy
        dot1 = wx * px + wy * py
        if dot1 < 0.0 and dot1 * dot1 > r * r * w_len_sq:  # the cut-off disc
            w_len = math.hypot(wx, wy)
            ex, ey = (-ux, -uy) if w_len < 1e-12 else (wx / w_len, wy / w_len)
            dx, dy = ey, -ex
            cx, cy = (r / tau - w_len) * ex, (r / tau - w_len) * ey
        else:  # a leg
            leg = math.sqrt(max(dist_sq - r * r, 0.0))
            safe_sq = dist_sq if dist_sq > 0.0 else 1.0
            if px * wy - py * wx > 0.0:
                dx, dy = (px * leg - py * r) / safe_sq, (px * r + py * leg) / safe_sq
            else:
                dx, dy = -((px * leg + py * r) / safe_sq), -((-px * r + py * leg) / safe_sq)
            s = vrx * dx + vry * dy
            cx, cy = s * dx - vrx, s * dy - vry
    lines[m, 0], lines[m, 1] = vx + share * cx, vy + share * cy
    lines[m, 2], lines[m, 3] = dx, dy


@njit(cache=True)
def _neighbours(positions, i, range_sq, k, out):
    """The (at most) ``k`` points closest to point i, squared distance < ``range_sq``,
    nearest first (ties by index), into ``out``; returns how many."""
    count = 0
    dists = np.empty(k)
    xi, yi = positions[i, 0], positions[i, 1]
    for j in range(positions.shape[0]):
        if j == i:
            continue
        dx, dy = positions[j, 0] - xi, positions[j, 1] - yi
        d = dx * dx + dy * dy
        if d >= range_sq or (count == k and d >= dists[k - 1]):
            continue
        slot = count if count < k else k - 1  # full: the farthest drops out
        count = min(count + 1, k)
        while slot > 0 and dists[slot - 1] > d:  # insertion, after equal distances
            dists[slot], out[slot] = dists[slot - 1], out[slot - 1]
            slot -= 1
        dists[slot], out[slot] = d, j
    return count


@njit(cache=True)
def _solve(lines, m, hard, preferred, max_speed, result, proj):
    """The 2D LP over lines 0 … m−1, the 3D LP if infeasible; True if it fell back."""
    fail = _lp2(lines, m, max_speed, preferred, False, result)
    if fail < m:
        _lp3(lines, m, hard, fail, max_speed, result, proj)
    return fail < m


@njit(cache=True)
def _orca_core(x, v, pref, radius, max_speed, neighbor_dist, max_neighbors, tau, dt, out):
    """:func:`orca_velocities` of every agent into ``out`` (n, 2)."""
    n = x.shape[0]
    k = min(max_neighbors, n - 1)
    index = np.empty(max(k, 1), dtype=np.int64)
    lines, proj = np.empty((max(k, 1), 4)), np.empty((max(k, 1), 4))
    result = np.empty(2)
    r = 2.0 * radius
    for a in range(n):
        count = _neighbours(x, a, neighbor_dist * neighbor_dist, k, index) if k > 0 else 0
        for m in range(count):
            b = index[m]
            _half_plane(x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], v[a, 0] - v[b, 0], v[a, 1] - v[b, 1],
                        v[a, 0], v[a, 1], r, 0.5, tau, dt, lines, m)  # fmt: skip
        _solve(lines, count, 0, pref[a], max_speed, result, proj)
        out[a, 0], out[a, 1] = result[0], result[1]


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
    """:func:`baselines.orca.orca_velocities` (same arguments, same checks, same
    velocities (n, 2) to rounding) in one compiled call."""
    x = check_points("positions", positions)
    v = check_points("velocities", velocities, len(x))
    pref = check_points("preferred_velocities", preferred_velocities, len(x))
    for name, value, low in (("radius", radius, 0.0), ("max_speed", max_speed, 0.0),
                             ("neighbor_dist", neighbor_dist, 0.0)):  # fmt: skip
        check_scalar(name, value, low, strict=False)
    for name, value in (("time_horizon", time_horizon), ("dt", dt)):
        check_scalar(name, value, 0.0, strict=True)
    if not is_integer(max_neighbors) or max_neighbors < 0:
        raise ValueError(f"max_neighbors must be an integer >= 0, got {max_neighbors!r}")
    out = np.empty((len(x), 2))
    _orca_core(x, v, pref, float(radius), float(max_speed), float(neighbor_dist),
               int(max_neighbors), float(time_horizon), float(dt), out)  # fmt: skip
    return out


@njit(cache=True)
def _team(obs, rows, n_robots, others_at, team_p, team_v, live):
    """The whole team's positions and velocities as robot rows[0] sees them (exact, the
    same for every robot), with each live robot's own row, and the live mask."""
    r0 = rows[0]
    for j in range(n_robots):
        if j != r0:
            c = others_at + 4 * (j if j < r0 else j - 1)
            team_p[j, 0], team_p[j, 1] = obs[0, c], obs[0, c + 1]
            team_v[j, 0], team_v[j, 1] = obs[0, c + 2], obs[0, c + 3]
        live[j] = False
    for a in range(rows.shape[0]):
        i = rows[a]
        team_p[i, 0], team_p[i, 1] = obs[a, 0], obs[a, 1]
        team_v[i, 0], team_v[i, 1] = obs[a, 2], obs[a, 3]
        live[i] = True


@njit(cache=True)
def _preferred(obs, a, angle, length, v_max, slowdown, out):
    """:func:`baselines.rvo.preferred_velocities` of robot a, plus its perturbation."""
    # np.float64, not float(): numba's float() keeps a float32 a float32
    tx = np.float64(obs[a, 4]) - np.float64(obs[a, 0])
    ty = np.float64(obs[a, 5]) - np.float64(obs[a, 1])
    distance = math.hypot(tx, ty)
    speed = v_max * min(1.0, distance / slowdown)
    ux, uy = (tx / distance, ty / distance) if distance > 0.0 else (0.0, 0.0)
    out[0] = ux * speed + length[a] * math.cos(angle[a])
    out[1] = uy * speed + length[a] * math.sin(angle[a])


@njit(cache=True)
def _walls(px, py, width, height, clearance, tau, dt, max_speed, lines, m):
    """Append the binding ones of :func:`wall_half_planes` of one robot from row m."""
    gaps = (px - clearance, (width - px) - clearance, py - clearance, (height - py) - clearance)
    for w in range(4):
        gap = gaps[w]
        if gap < tau * max_speed:
            bound = gap / tau if gap >= 0.0 else gap / dt
            nx, ny = _NORMALS[w, 0], _NORMALS[w, 1]
            lines[m, 0], lines[m, 1], lines[m, 2], lines[m, 3] = bound * nx, bound * ny, -ny, nx
            m += 1
    return m


@njit(cache=True)
def rvo_step(obs, rows, n_robots, n_obstacles, angle, length, params, max_neighbors,
             states, radii, commands):  # fmt: skip
    """The ``rvo`` policy's step for the live robots ``rows`` from their stacked
    observations ``obs`` (L, size): float32 ``commands`` (L, 2); returns the number of
    robots whose half-planes were infeasible (3D fallback).

    ``params``: v_max, slowdown distance, radius (robot + buffer), workspace width and
    height, τ, τ of the obstacles, Δt, neighbour distance. ``states`` (L, M, 4): each
    robot's belief means and mean velocities; ``radii`` (L, M): combined radii.
    """
    v_max, slowdown, radius, width, height = params[0], params[1], params[2], params[3], params[4]
    tau, tau_obs, dt, neighbor_dist = params[5], params[6], params[7], params[8]
    team_p, team_v = np.empty((n_robots, 2)), np.empty((n_robots, 2))
    live = np.empty(n_robots, dtype=np.bool_)
    _team(obs, rows, n_robots, 6 + 2 * n_obstacles, team_p, team_v, live)
    k = min(max_neighbors, n_robots - 1)
    index = np.empty(max(k, 1), dtype=np.int64)
    size = 4 + n_obstacles + k
    lines, proj = np.empty((size, 4)), np.empty((size, 4))
    result, preferred = np.empty(2), np.empty(2)
    fallbacks = 0
    for a in range(rows.shape[0]):
        px, py = np.float64(obs[a, 0]), np.float64(obs[a, 1])
        vx, vy = np.float64(obs[a, 2]), np.float64(obs[a, 3])
        _preferred(obs, a, angle, length, v_max, slowdown, preferred)
        hard = _walls(px, py, width, height, radius, tau_obs, dt, v_max, lines, 0)
        m = hard
        for j in range(n_obstacles):
            ox, oy = states[a, j, 0] - px, states[a, j, 1] - py
            if math.hypot(ox, oy) < neighbor_dist:
                _half_plane(ox, oy, vx - states[a, j, 2], vy - states[a, j, 3], vx, vy,
                            radii[a, j], 1.0, tau_obs, dt, lines, m)  # fmt: skip
                m += 1
        i = rows[a]
        count = _neighbours(team_p, i, neighbor_dist * neighbor_dist, k, index) if k > 0 else 0
        for c in range(count):
            b = index[c]
            share = 0.5 if live[b] else 1.0  # a parked robot does not reciprocate
            rx, ry = team_p[b, 0] - team_p[i, 0], team_p[b, 1] - team_p[i, 1]
            wx, wy = team_v[i, 0] - team_v[b, 0], team_v[i, 1] - team_v[b, 1]
            _half_plane(rx, ry, wx, wy, team_v[i, 0], team_v[i, 1], 2.0 * radius, share,
                        tau, dt, lines, m)  # fmt: skip
            m += 1
        fallbacks += _solve(lines, m, hard, preferred, v_max, result, proj)
        for axis in range(2):
            commands[a, axis] = min(max(result[axis], -v_max), v_max)
    return fallbacks
