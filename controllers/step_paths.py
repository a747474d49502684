"""The path of one robot's control step and distances between such paths (the safety
check's geometry, :mod:`controllers.safety`).

A step is what the physics does with a command (:mod:`riskenv.sim.world`): in the first of
the n sub-steps a disc coasts at the velocity w it had, then moves so that it ends at
p_0 + Δt·u and coasts on at w' = (n·u − w)/(n − 1). Its path is the polyline
p_0 → p_0 + c → p_0 + d → p_0 + d + (d − c)/(n − 1), with c = (Δt/n)·w and d = Δt·u. All
robots share the breakpoints, so the distance of two paths is that of one relative
polyline from the origin.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def polyline_distance(vertices: np.ndarray) -> np.ndarray:
    """Distance from the origin to each polyline, (..., P, 2) vertices → (...,) in m.

    Exactly symmetric: negated vertices give bit-identical distances, so two robots
    checking the same pair from either side agree.
    """
    vertices = np.ascontiguousarray(vertices, dtype=float)
    flat = vertices.reshape(-1, *vertices.shape[-2:])
    out = np.array([_polyline(v) for v in flat])
    return out.reshape(vertices.shape[:-2])


@njit(cache=True)
def _polyline(rel):
    """Distance (m) from the origin to the polyline of the (P, 2) vertices ``rel``."""
    best = np.inf
    for k in range(rel.shape[0] - 1):
        ax, ay = rel[k, 0], rel[k, 1]
        vx, vy = rel[k + 1, 0] - ax, rel[k + 1, 1] - ay
        vv = vx * vx + vy * vy
        t = min(max(-(ax * vx + ay * vy) / vv, 0.0), 1.0) if vv > 0.0 else 0.0
        nx, ny = ax + t * vx, ay + t * vy
        best = min(best, np.sqrt(nx * nx + ny * ny))
    return best


@njit(cache=True)
def path_slack(path, paths, i, limits, lower, upper):
    """(min over robots k ≠ i of distance(``path``, ``paths[k]``) − ``limits[k]``, the
    smallest distance of a vertex of ``path`` inside the box ``lower``–``upper``)."""
    robots = np.inf
    rel = np.empty_like(path)
    for k in range(paths.shape[0]):
        if k == i:
            continue
        for v in range(path.shape[0]):
            rel[v, 0] = path[v, 0] - paths[k, v, 0]
            rel[v, 1] = path[v, 1] - paths[k, v, 1]
        robots = min(robots, _polyline(rel) - limits[k])
    wall = np.inf
    for v in range(path.shape[0]):
        for axis in range(2):
            wall = min(wall, path[v, axis] - lower[axis], upper[axis] - path[v, axis])
    return robots, wall


@njit(cache=True)
def stop_paths(positions, coasts, substeps):
    """Every robot's stop path (n, 4, 2) and the (n, n) distances between them (inf on
    the diagonal)."""
    n = positions.shape[0]
    paths = np.empty((n, 4, 2))
    for a in range(n):
        paths[a] = one_step_path(positions[a], coasts[a], np.zeros(2), substeps)
    out = np.full((n, n), np.inf)
    for a in range(n):
        for b in range(a + 1, n):
            out[a, b] = out[b, a] = _polyline(paths[a] - paths[b])
    return paths, out


def step_path(
    position: np.ndarray, coast: np.ndarray, displacement: np.ndarray, substeps: int
) -> np.ndarray:
    """The (..., 4, 2) polyline of a step: p_0, p_0 + c, p_0 + d, p_0 + d + (d − c)/(n − 1).

    position p_0, coast c = (Δt/n)·w and displacement d = Δt·u, each (..., 2) in m.
    """
    position, coast, displacement = np.broadcast_arrays(position, coast, displacement)
    if position.ndim == 1:  # one robot: the compiled loop (this runs per candidate step)
        return one_step_path(position, coast, displacement, substeps)
    end = position + displacement
    after = end + (displacement - coast) / (substeps - 1)
    return np.stack([position, position + coast, end, after], axis=-2)


@njit(cache=True)
def one_step_path(p, c, d, substeps):
    """:func:`step_path` of one robot, the same arithmetic in the same order."""
    out = np.empty((4, 2))
    for axis in range(2):
        end = p[axis] + d[axis]
        out[0, axis] = p[axis]
        out[1, axis] = p[axis] + c[axis]
        out[2, axis] = end
        out[3, axis] = end + (d[axis] - c[axis]) / (substeps - 1)
    return out


def coast_velocity(mean_velocity: np.ndarray, previous: np.ndarray, substeps: int) -> np.ndarray:
    """w_k = (n·v̄ − w_{k−1})/(n − 1): a disc's velocity at the end of a step of mean v̄."""
    return (substeps * np.asarray(mean_velocity) - previous) / (substeps - 1)
