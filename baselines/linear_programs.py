"""ORCA's linear programs: the velocity closest to the preferred one within half-planes.

Written from van den Berg, Guy, Lin and Manocha, "Reciprocal n-body collision
avoidance" (ISRR 2011), the algorithm of the RVO2 library (no RVO2 code is used).

:func:`linear_program` finds the velocity closest to the preferred one in the
intersection of the half-planes (:mod:`baselines.half_planes`) and the disc
||v|| <= max_speed, by the incremental 2D linear program; when that set is empty, the
3D linear program that minimises the largest violation of the soft half-planes while
keeping the hard ones (RVO2 keeps its static obstacles hard; here the walls).

The programs are sequential per robot, so they are compiled by numba (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

EPSILON = 1e-5
"""Tolerance of the linear programs for parallel lines (RVO2's value)."""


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
    p = p.reshape(int(np.prod(p.shape[:-2])), *p.shape[-2:])  # -1 fails with no lines
    d = np.asarray(directions, dtype=float).reshape(p.shape)
    mask = np.ones(p.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    pref = np.asarray(preferred, dtype=float).reshape(-1, 2)
    out, fallback = np.empty((len(p), 2)), np.empty(len(p), dtype=bool)
    _solve(p, d, mask.reshape(p.shape[:2]), int(n_hard), pref, float(max_speed), out, fallback)
    return (out[0], fallback[0]) if single else (out, fallback)
