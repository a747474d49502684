"""What the sensor has seen clear bounds the risk disc of a track it keeps missing.

A track missed for long becomes a wide Gaussian, "anywhere in the room but where I can
see", centred across the room: its κ(α)·σ_max disc still covers the robot and the free
space around it, where the sensor would have seen the obstacle. Pure maths here; the
belief keeps the views (:meth:`controllers.belief.ObstacleBelief.views`) and the MPC
applies :func:`view_bounded`.

The argument. Let the track have been missed in each of the last m steps, and let q be
a point farther than (m − 1)·Δt·v (v the obstacle speed cap) from every centre the
obstacle could have had out of view in each of those steps (:func:`hidden_distance`).
An obstacle near q was then in view in all m steps and missed m times there
(likelihood p^m, p the miss probability, against 1 out of view). With f the part of
the track's predicted mass the sensor could not see, the posterior probability of that
is at most p^m / f, and m is chosen so that p^m <= (1 − α)·f (:func:`misses_needed`).
A robot point q at plan step k is clear of the obstacle when that distance is at least
(m − 1 + L + k)·Δt·v + r (r = R_robot + R_obs + b_obs, L the latency), and the disc is
cut so as to leave every such probe point out (:func:`bounded_r_safe`).
"""

from __future__ import annotations

import math

import numpy as np


def hidden_distance(
    points: np.ndarray,
    observer: np.ndarray,
    max_range: float,
    discs: np.ndarray,
    radii: np.ndarray,
    obstacle_radius: float,
) -> np.ndarray:
    """(Q,) a lower bound on the distance from each of ``points`` (Q, 2) to the nearest
    centre an obstacle of ``obstacle_radius`` could have out of view of ``observer``
    (2,): beyond ``max_range`` (ρ − |q − o|), or in the shadow of an occluding disc c
    (K, 2) of radius r_c (K,). A shadow lies inside the cone of half-angle
    β = asin(r_c / |c − o|) about c − o, beyond t_c = sqrt(|c − o|² − r_c²) +
    sqrt(R_obs² + 2·r_c·R_obs) (the nearest centre that does not overlap c), so its
    distance is at least max(distance to the cone, t_c − |q − o|); 0 for all points
    when a disc covers the observer."""
    rel = np.asarray(points, dtype=float) - observer
    gap = np.hypot(rel[:, 0], rel[:, 1])
    out = max_range - gap
    for c, r in zip(np.asarray(discs, dtype=float), np.asarray(radii, dtype=float), strict=True):
        axis = c - observer
        d = float(np.hypot(*axis))
        if d <= r:
            return np.zeros(len(rel))
        beta = math.asin(r / d)
        reach = math.sqrt(d * d - r * r) + math.sqrt(obstacle_radius**2 + 2 * r * obstacle_radius)
        phi = np.abs(np.angle((rel[:, 0] + 1j * rel[:, 1]) * complex(axis[0], -axis[1])))
        to_cone = np.where(
            phi <= beta, 0.0, np.where(phi >= beta + np.pi / 2, gap, gap * np.sin(phi - beta))
        )
        out = np.minimum(out, np.maximum(to_cone, reach - gap))
    return out


def misses_needed(p_miss: float, alpha: float, unseen: float) -> int | None:
    """m: the fewest consecutive misses with p^m <= (1 − α)·f, f = ``unseen`` in [0, 1]
    the part of the track's mass out of view; ``None`` when no m will do (f = 0, or
    p = 1), 1 when p = 0 (a miss in view is then impossible)."""
    bound = (1.0 - alpha) * unseen
    if bound <= 0 or p_miss >= 1:
        return None
    if p_miss <= 0:
        return 1
    return max(1, math.ceil(math.log(bound) / math.log(p_miss) - 1e-9))


def bounded_r_safe(
    r_safe: np.ndarray,
    means: np.ndarray,
    points: np.ndarray,
    clear: np.ndarray,
    *,
    lead: int,
    dt: float,
    speed: float,
    base: float,
) -> np.ndarray:
    """R_safe (N, K) of tracks with predicted means (N, K, 2) at plan steps k = 1 … N,
    cut so that no disc covers a point q of ``points`` (Q, 2) that is clear at step k,
    ``clear`` (Q,) >= (lead + k)·Δt·v + r (r = ``base``, the R_safe of σ = 0): to
    min(R_safe, min over those q of |μ_k − q|), never below ``base``."""
    steps = np.arange(1, len(r_safe) + 1, dtype=float)
    need = (lead + steps) * dt * speed + base  # (N,)
    gaps = np.linalg.norm(np.asarray(means)[:, :, None, :] - points[None, None], axis=-1)
    safe = clear[None, :] >= need[:, None]  # (N, Q)
    nearest = np.where(safe[:, None, :], gaps, np.inf).min(axis=2)  # (N, K)
    return np.maximum(base, np.minimum(r_safe, nearest))


PROBES = (0.1, 2.5, 0.1, 48)
"""The points the clear region is probed at, around the robot: radii from 0.1 to 2.5 m in
steps of 0.1 m (as far as a plan of 8 steps of 0.2 s at 1 m/s per axis reaches), 48
directions each, and the robot's own position."""


def probes(centre: np.ndarray) -> np.ndarray:
    """(Q, 2) the :data:`PROBES` points around ``centre`` (2,)."""
    low, high, step, n = PROBES
    radii = np.arange(low, high + step / 2, step)
    theta = 2 * np.pi * np.arange(n) / n
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.vstack([centre[None], (centre + radii[:, None, None] * ring).reshape(-1, 2)])


def view_bounded(
    belief, r_safe: np.ndarray, means: np.ndarray, tracked: np.ndarray, *, alpha: float,
    base: float, centre: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """R_safe (N, K) of a belief's ``tracked`` (M,) tracks (means (N, K, 2)), each track
    missed for long enough (:func:`misses_needed`) cut by :func:`bounded_r_safe` at the
    :func:`probes` around ``centre`` (the robot) to what its misses saw clear; the
    others, and a belief without negative information, unchanged
    (:class:`controllers.belief.ObstacleBelief`)."""
    p = belief.miss_probability
    streak, unseen = belief.missed_streak[tracked], belief.unseen_fraction[tracked]
    if p is None or not streak.any():
        return r_safe
    out, points, clear = r_safe.copy(), probes(np.asarray(centre, dtype=float)), {}
    for k in np.flatnonzero(streak):
        m = misses_needed(p, alpha, float(unseen[k]))
        if m is None or streak[k] < m or belief.views_remembered < m:
            continue
        if m not in clear:  # the least clearance over the views of the last m steps
            clear[m] = np.min([hidden_distance(points, *view) for view in belief.views(m)], axis=0)
        out[:, k] = bounded_r_safe(
            r_safe[:, k : k + 1], means[:, k : k + 1], points, clear[m],
            lead=m - 1 + belief.latency, dt=belief.dt, speed=belief.world.max_speed, base=base,
        )[:, 0]  # fmt: skip
    return out
