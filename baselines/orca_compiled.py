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

The neighbours (RVO2's: the ``max_neighbors`` closest within ``neighbor_dist``,
nearest first, ties by index) come from a scan of all agents up to ``_SCAN`` of them,
else from a uniform grid built per call, searched ring by ring outward until no nearer
point can remain: about O(1) per agent, like RVO2's k-d tree.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from baselines.linear_programs import _lp2, _lp3
from baselines.orca import check_orca_inputs

__all__ = ["orca_velocities", "rvo_step"]

_SCAN = 64
"""Up to this many agents the neighbours come from a scan of all, not the grid."""
_NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
"""Outward normals of the walls left, right, bottom, top (as :func:`wall_half_planes`)."""


@njit(cache=True)
def _away(px, py):
    """−p/||p||, or (−1, −0) where p is (numerically) zero: u's direction when w is zero."""
    length = math.hypot(px, py)
    return (-1.0, -0.0) if length < 1e-12 else (-(px / length), -(py / length))


@njit(cache=True)
def _half_plane(px, py, vrx, vry, vx, vy, r, share, tau, dt, lines, m):
    """Row m of ``lines``: :func:`baselines.half_planes.orca_half_plane` for one pair."""
    dist_sq = px * px + py * py
    if dist_sq <= r * r:  # overlapping: the disc (p/Δt, r/Δt)
        wx, wy = vrx - px / dt, vry - py / dt
        w_len = math.hypot(wx, wy)
        ex, ey = _away(px, py) if w_len < 1e-12 else (wx / w_len, wy / w_len)
        dx, dy = ey, -ex
        cx, cy = (r / dt - w_len) * ex, (r / dt - w_len) * ey
    else:
        wx, wy = vrx - px / tau, vry - py / tau
        w_len_sq = wx * wx + wy * wy
        dot1 = wx * px + wy * py
        if dot1 < 0.0 and dot1 * dot1 > r * r * w_len_sq:  # the cut-off disc
            w_len = math.hypot(wx, wy)
            ex, ey = _away(px, py) if w_len < 1e-12 else (wx / w_len, wy / w_len)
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
def _grid(positions):
    """A uniform grid of the points (about 1 cell per point over their bounding box):
    (origin x, origin y, cell size, columns, rows, start of each cell in ``order``
    (cells + 1), ``order``: the points sorted by cell)."""
    n = positions.shape[0]
    x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    for i in range(n):
        x0, x1 = min(x0, positions[i, 0]), max(x1, positions[i, 0])
        y0, y1 = min(y0, positions[i, 1]), max(y1, positions[i, 1])
    size = max(math.sqrt((x1 - x0) * (y1 - y0) / n), max(x1 - x0, y1 - y0) / (2 * n), 1e-6)
    cols, rows = int((x1 - x0) / size) + 1, int((y1 - y0) / size) + 1
    start = np.zeros(cols * rows + 1, dtype=np.int64)
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(int((positions[i, 0] - x0) / size), cols - 1)
        cy = min(int((positions[i, 1] - y0) / size), rows - 1)
        cell[i] = cy * cols + cx
        start[cell[i] + 1] += 1
    for c in range(cols * rows):
        start[c + 1] += start[c]
    fill, order = start[:-1].copy(), np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return x0, y0, size, cols, rows, start, order


@njit(cache=True)
def _consider(j, d, k, count, out, dists):
    """Insert point j at squared distance d into the sorted (d, index) list of the
    ``count`` nearest so far, if it is among the ``k`` nearest; returns the new count."""
    if count == k and (d > dists[k - 1] or (d == dists[k - 1] and j > out[k - 1])):
        return count
    slot = count if count < k else k - 1  # full: the farthest drops out
    while slot > 0 and (dists[slot - 1] > d or (dists[slot - 1] == d and out[slot - 1] > j)):
        dists[slot], out[slot] = dists[slot - 1], out[slot - 1]
        slot -= 1
    dists[slot], out[slot] = d, j
    return min(count + 1, k)


@njit(cache=True)
def _neighbours(positions, grid, i, range_sq, k, out, dists):
    """The (at most) ``k`` points closest to point i, squared distance < ``range_sq``,
    nearest first and ties by index (the order RVO2's k-d tree gives), into ``out``;
    returns how many. Few points: a scan; else the rings of grid cells around i's cell,
    outward, until a ring cannot hold a point nearer than the k-th found."""
    x0, y0, size, cols, rows, start, order = grid
    xi, yi = positions[i, 0], positions[i, 1]
    count = 0
    if positions.shape[0] <= _SCAN:
        for j in range(positions.shape[0]):
            dx, dy = positions[j, 0] - xi, positions[j, 1] - yi
            d = dx * dx + dy * dy
            if j != i and d < range_sq:
                count = _consider(j, d, k, count, out, dists)
        return count
    ci = min(int((xi - x0) / size), cols - 1)
    ri = min(int((yi - y0) / size), rows - 1)
    last = min(int(math.sqrt(range_sq) / size) + 2, max(cols, rows))
    for ring in range(last + 1):
        # The nearest a point of this ring can be: to the edge of rings 0 … ring − 1.
        gap = min(xi - (x0 + (ci - ring + 1) * size), x0 + (ci + ring) * size - xi,
                  yi - (y0 + (ri - ring + 1) * size), y0 + (ri + ring) * size - yi)  # fmt: skip
        gap -= 1e-9 * (size + abs(xi) + abs(yi))  # rounding of the cell indices
        if ring > 0 and gap > 0.0 and gap * gap > (range_sq if count < k else dists[k - 1]):
            break
        for r in range(max(ri - ring, 0), min(ri + ring, rows - 1) + 1):
            step = 1 if r == ri - ring or r == ri + ring else max(2 * ring, 1)
            for c in range(ci - ring, ci + ring + 1, step):
                if c < 0 or c >= cols:
                    continue
                for s in range(start[r * cols + c], start[r * cols + c + 1]):
                    j = order[s]
                    dx, dy = positions[j, 0] - xi, positions[j, 1] - yi
                    d = dx * dx + dy * dy
                    if j != i and d < range_sq:
                        count = _consider(j, d, k, count, out, dists)
    return count


@njit(cache=True)
def _solve(lines, m, hard, preferred, max_speed, result, proj):
    """The 2D LP over lines 0 … m−1, the 3D LP if infeasible; True if it fell back."""
    fail = _lp2(lines, m, max_speed, preferred, False, result)
    if fail < m:
        _lp3(lines, m, hard, fail, max_speed, result, proj)
    return fail < m


@njit(cache=True)
def _finite(a):
    """Whether every entry of the 2-D array ``a`` is finite."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not np.isfinite(a[i, j]):
                return False
    return True


@njit(cache=True)
def _orca_core(x, v, pref, radius, max_speed, neighbor_dist, max_neighbors, tau, dt, out):
    """:func:`orca_velocities` of every agent into ``out`` (n, 2); False (and nothing
    computed) if an input is not finite."""
    if not (_finite(x) and _finite(v) and _finite(pref)):
        return False
    n = x.shape[0]
    k = min(max_neighbors, n - 1)
    index, dists = np.empty(max(k, 1), dtype=np.int64), np.empty(max(k, 1))
    lines, proj = np.empty((max(k, 1), 4)), np.empty((max(k, 1), 4))
    result = np.empty(2)
    r = 2.0 * radius
    grid = _grid(x)
    for a in range(n):
        count = _neighbours(x, grid, a, neighbor_dist * neighbor_dist, k, index, dists) if k else 0
        for m in range(count):
            b = index[m]
            _half_plane(x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], v[a, 0] - v[b, 0], v[a, 1] - v[b, 1],
                        v[a, 0], v[a, 1], r, 0.5, tau, dt, lines, m)  # fmt: skip
        _solve(lines, count, 0, pref[a], max_speed, result, proj)
        out[a, 0], out[a, 1] = result[0], result[1]
    return True


def _plain(arrays: tuple, at_least: tuple, positive: tuple, max_neighbors: object) -> bool:
    """Whether the arguments need no conversion and pass the checks (but finiteness of
    the arrays, which the kernel checks): the fast path of :func:`orca_velocities`."""
    n = arrays[0].shape[0] if type(arrays[0]) is np.ndarray else 0
    for a in arrays:
        if not (type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n, 2)):
            return False
    if n == 0 or type(max_neighbors) is not int or max_neighbors < 0:
        return False
    for value in at_least:
        if not (type(value) is float and 0.0 <= value < math.inf):
            return False
    return all(type(value) is float and 0.0 < value < math.inf for value in positive)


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
    """:func:`baselines.orca.orca_velocities` (same arguments, same checks and
    messages, the same velocities (n, 2) to rounding) in one compiled call."""
    kwargs = {"radius": radius, "max_speed": max_speed, "neighbor_dist": neighbor_dist,
              "max_neighbors": max_neighbors, "time_horizon": time_horizon, "dt": dt}  # fmt: skip
    arrays = (positions, velocities, preferred_velocities)
    if not _plain(arrays, (radius, max_speed, neighbor_dist), (time_horizon, dt), max_neighbors):
        arrays = check_orca_inputs(*arrays, **kwargs)
    x, v, pref = arrays
    out = np.empty((len(x), 2))
    if not _orca_core(x, v, pref, float(radius), float(max_speed), float(neighbor_dist),
                      int(max_neighbors), float(time_horizon), float(dt), out):  # fmt: skip
        check_orca_inputs(*arrays, **kwargs)  # raises, naming the array that is not finite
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
    """:func:`baselines.rvo.preferred_velocities` of robot a, plus the perturbation of
    direction ``angle`` and length ``length``."""
    # np.float64, not float(): numba's float() keeps a float32 a float32
    tx = np.float64(obs[a, 4]) - np.float64(obs[a, 0])
    ty = np.float64(obs[a, 5]) - np.float64(obs[a, 1])
    distance = math.hypot(tx, ty)
    speed = v_max * min(1.0, distance / slowdown)
    ux, uy = (tx / distance, ty / distance) if distance > 0.0 else (0.0, 0.0)
    out[0] = ux * speed + length * math.cos(angle)
    out[1] = uy * speed + length * math.sin(angle)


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
def rvo_step(obs, rows, n_robots, n_obstacles, draws, params, max_neighbors, states, radii):
    """The ``rvo`` policy's step for the live robots ``rows`` from their stacked
    observations ``obs`` (L, size): float32 commands (L, 2), and the number of robots
    whose half-planes were infeasible (3D fallback).

    ``draws`` (2L,): uniform [0, 1) numbers, robot a's perturbation has direction
    2π·draws[a] and length perturbation·draws[L + a] (``Generator.uniform``'s
    arithmetic, low + (high − low)·u). ``params``: v_max, slowdown distance, radius
    (robot + buffer), workspace width and height, τ, τ of the obstacles, Δt, neighbour
    distance, perturbation. ``states`` (L, M, 4): each robot's belief means and mean
    velocities; ``radii`` (L, M): the combined radii.
    """
    v_max, slowdown, radius, width, height = params[0], params[1], params[2], params[3], params[4]
    tau, tau_obs, dt, neighbor_dist = params[5], params[6], params[7], params[8]
    perturbation, n_live = params[9], rows.shape[0]
    commands = np.empty((n_live, 2), dtype=np.float32)
    team_p, team_v = np.empty((n_robots, 2)), np.empty((n_robots, 2))
    live = np.empty(n_robots, dtype=np.bool_)
    _team(obs, rows, n_robots, 6 + 2 * n_obstacles, team_p, team_v, live)
    k = min(max_neighbors, n_robots - 1)
    index, dists = np.empty(max(k, 1), dtype=np.int64), np.empty(max(k, 1))
    grid = _grid(team_p)
    size = 4 + n_obstacles + k
    lines, proj = np.empty((size, 4)), np.empty((size, 4))
    result, preferred = np.empty(2), np.empty(2)
    fallbacks = 0
    for a in range(n_live):
        px, py = np.float64(obs[a, 0]), np.float64(obs[a, 1])
        vx, vy = np.float64(obs[a, 2]), np.float64(obs[a, 3])
        angle = 0.0 + (2.0 * np.pi - 0.0) * draws[a]
        length = 0.0 + (perturbation - 0.0) * draws[n_live + a]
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
        range_sq = neighbor_dist * neighbor_dist
        count = _neighbours(team_p, grid, i, range_sq, k, index, dists) if k > 0 else 0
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
    return commands, fallbacks
