"""The obstacles' motion model as a robot knows it: constant velocity, reflected at the
known walls, capped at the known speed limit (beyond the paper's plain §3.3 model).

What a robot knows from the scenario, as prior knowledge and not ground truth: the
workspace rectangle, the obstacle radius, the speed cap, the velocity process noise and
the rule of :mod:`riskenv.sim.obstacles`: a velocity component that would carry the disc
into a wall within two steps is reversed. It never sees an obstacle's true state.

One step of a Gaussian belief N(x, P), x = [x, y, vx, vy], through that rule
(:func:`reflected_step`): the velocity first takes its noise, v' = v + w; each axis
reflects with the probability π that the rule fires under the belief; the result is
the moment-matched mixture of the (up to four) reflected and unreflected components,
each moved by p' = p + Δt·S v' (S = ±1 per axis). So near a wall the belief widens
while it is unsure whether the bounce happens this step, and after it the mean moves
away from the wall, as the obstacle does. Pure, vectorised over obstacles.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
"""Per mixture component, the sign of (vx, vy) after the step: none, x, y or both reflected."""


def constant_velocity_model(dt: float, q_pos: float, q_vel: float) -> tuple[np.ndarray, ...]:
    """(F, Q) of the paper's constant-velocity model over one step Δt (§3.3), diagonal Q."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    Q = np.diag([q_pos**2, q_pos**2, q_vel**2, q_vel**2])
    return F, Q


def reflection_probability(
    x: np.ndarray,
    P: np.ndarray,
    *,
    dt: float,
    workspace: np.ndarray,
    radius: float,
) -> np.ndarray:
    """π (M, 2): per obstacle and axis, the probability that the wall rule reverses the
    velocity component this step, under x (M, 4), P (M, 4, 4) after the velocity noise.

    The rule fires when ℓ = p + 2Δt·v lies beyond [radius, W − radius] and v points out;
    ℓ and v are taken as independent Gaussians, π = P(ℓ > W − r)·P(v > 0) + P(ℓ < r)·P(v < 0).
    """
    p, v = x[:, :2], x[:, 2:]
    var_p = np.stack([P[:, 0, 0], P[:, 1, 1]], axis=1)
    var_v = np.stack([P[:, 2, 2], P[:, 3, 3]], axis=1)
    cov_pv = np.stack([P[:, 0, 2], P[:, 1, 3]], axis=1)
    ahead = p + 2.0 * dt * v
    sd_ahead = np.sqrt(np.maximum(var_p + 4.0 * dt * cov_pv + 4.0 * dt * dt * var_v, 1e-18))
    sd_v = np.sqrt(np.maximum(var_v, 1e-18))
    high = ndtr((ahead - (workspace - radius)) / sd_ahead) * ndtr(v / sd_v)
    low = ndtr((radius - ahead) / sd_ahead) * ndtr(-v / sd_v)
    return np.clip(high + low, 0.0, 1.0)


def cap_speed(x: np.ndarray, max_speed: float) -> np.ndarray:
    """x (M, 4) with each mean velocity longer than ``max_speed`` scaled back to it."""
    speed = np.hypot(x[:, 2], x[:, 3])
    scale = np.where(speed > max_speed, max_speed / np.maximum(speed, 1e-300), 1.0)
    out = x.copy()
    out[:, 2:] *= scale[:, None]
    return out


def pushed_apart(
    positions: np.ndarray,
    robots: np.ndarray | None,
    *,
    radius: float,
    robot_radius: float,
    fixed: np.ndarray | None = None,
) -> np.ndarray:
    """Position means (M, 2) with every overlap resolved as the physics resolves it.

    An obstacle is driven by its velocity through a joint of finite force, so a contact
    wins: it blocks the disc's displacement along the line of centres and leaves its
    commanded velocity as it was (:mod:`riskenv.sim.world`). So two means closer than
    2·R_obs each move back by half the overlap (equal masses, equal forces), each pair
    once in index order; a mean closer than 2·R_obs to one of ``fixed`` (other
    obstacles' means, held where they are) moves back by half that overlap; last, a
    mean that overlaps a robot (K, 2; known exactly, and immovable for an obstacle)
    moves out along the line of centres to R_obs + R_robot, so no mean is left inside a
    robot. NaN rows (no track) are left as they are and push nothing.
    """
    out = np.array(positions, dtype=float)
    contact = 2.0 * radius
    for j in range(len(out)):
        for k in range(j + 1, len(out)):
            g = out[j] - out[k]
            d = math.hypot(g[0], g[1])
            if 0 < d < contact:  # NaN compares False
                shift = 0.5 * (contact - d) / d * g
                out[j] += shift
                out[k] -= shift
    for others, reach, share in ((fixed, contact, 0.5), (robots, radius + robot_radius, 1.0)):
        if others is None or not len(others):
            continue
        others = np.asarray(others, dtype=float)
        for j in range(len(out)):
            for c in others:
                g = out[j] - c
                d = math.hypot(g[0], g[1])
                if 0 < d < reach:
                    out[j] += share * (reach - d) / d * g
    return out


def contact_probability(
    x: np.ndarray,
    P: np.ndarray,
    robots: np.ndarray | None,
    *,
    radius: float,
    robot_radius: float,
    fixed: np.ndarray | None = None,
) -> np.ndarray:
    """π_c (M,): per track, the largest probability that it touches another disc now
    (each taken along the line between the two means, a 1-D approximation),
    under x (M, 4) and P (M, 4, 4): of track j and track k, Φ((2·R_obs − D)/σ) with D
    the distance of their means and σ² = nᵀ(Σ_j + Σ_k)n along the line n between them;
    of a robot (K, 2; known exactly), Φ((R_obs + R_robot − D)/σ), σ² = nᵀΣ_j n; of one of
    ``fixed`` (other tracks' means, their Σ taken as Σ_j), σ² = 2·nᵀΣ_j n. Means that
    coincide touch for certain; a NaN row (no track) touches nothing."""
    pos, cov = np.asarray(x, dtype=float)[:, :2], np.asarray(P, dtype=float)[:, :2, :2]
    out = np.zeros(len(pos))
    if not len(pos):
        return out
    gaps = [(pos, 2.0 * radius, "tracks")]
    gaps += [(np.asarray(o, dtype=float).reshape(-1, 2), reach, kind)
             for o, reach, kind in ((robots, radius + robot_radius, "robots"),
                                    (fixed, 2.0 * radius, "fixed")) if o is not None]  # fmt: skip
    for others, reach, kind in gaps:
        if not len(others):
            continue
        g = pos[:, None, :] - others[None, :, :]  # (M, K, 2)
        d = np.hypot(g[..., 0], g[..., 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            n = g / d[..., None]
            var = np.einsum("mki,mij,mkj->mk", n, cov, n)
            if kind == "tracks":
                var = var + np.einsum("mki,kij,mkj->mk", n, cov, n)
            elif kind == "fixed":
                var = 2.0 * var
            p = ndtr((reach - d) / np.sqrt(np.maximum(var, 1e-18)))
        p = np.where(d == 0.0, 1.0, p)
        if kind == "tracks":
            np.fill_diagonal(p, 0.0)
        out = np.fmax(out, np.nan_to_num(p, nan=0.0).max(axis=1))
    return out


def reflected_step(
    x: np.ndarray,
    P: np.ndarray,
    *,
    dt: float,
    q_vel: float | np.ndarray,
    q_pos: float,
    workspace: np.ndarray,
    radius: float,
    max_speed: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of the belief N(x, P), x (M, 4), P (M, 4, 4), through the wall rule.

    ``q_vel``: velocity noise std per step (m/s), a number or one per obstacle (M,);
    ``q_pos``: extra position noise std (m). Returns the mixture's mean and covariance.
    """
    m = len(x)
    pre = cap_speed(x, max_speed)
    P_pre = P.copy()
    q2 = np.broadcast_to(np.asarray(q_vel, dtype=float) ** 2, (m,))
    P_pre[:, 2, 2] += q2
    P_pre[:, 3, 3] += q2
    pi = reflection_probability(pre, P_pre, dt=dt, workspace=workspace, radius=radius)
    # weights of (none, x, y, both), axes independent
    w = np.stack(
        [(1 - pi[:, 0]) * (1 - pi[:, 1]), pi[:, 0] * (1 - pi[:, 1]),
         (1 - pi[:, 0]) * pi[:, 1], pi[:, 0] * pi[:, 1]], axis=1,
    )  # fmt: skip
    A = np.zeros((4, 4, 4))  # per component: p' = p + Δt·S v, v' = S v
    A[:, 0, 0] = A[:, 1, 1] = 1.0
    A[:, 0, 2], A[:, 1, 3] = dt * _SIGNS[:, 0], dt * _SIGNS[:, 1]
    A[:, 2, 2], A[:, 3, 3] = _SIGNS[:, 0], _SIGNS[:, 1]
    means = np.einsum("cij,mj->mci", A, pre)  # (M, 4 components, 4)
    covs = np.einsum("cij,mjk,clk->mcil", A, P_pre, A)
    mean = np.einsum("mc,mci->mi", w, means)
    spread = means - mean[:, None, :]
    cov = np.einsum("mc,mcij->mij", w, covs + spread[..., :, None] * spread[..., None, :])
    cov[:, 0, 0] += q_pos**2
    cov[:, 1, 1] += q_pos**2
    return mean, 0.5 * (cov + np.swapaxes(cov, 1, 2))
