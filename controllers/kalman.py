"""The belief's per-step arithmetic batched over its M obstacles (paper §3.3).

One robot's belief runs one filter per obstacle. With 50 robots and 50 obstacles that
is 2,500 filterpy ``update()`` calls and 50 × (1 + N) reflecting time updates of 50
obstacles per control cycle, mostly Python and per-call numpy overhead on 4 × 4
arrays. Here the same arithmetic runs over the stacked states x (M, n), P (M, n, n),
z (M, k): filterpy's ``predict()`` and ``update(z)`` as numpy expressions in
filterpy's order (:func:`predict`, :func:`update`), and
:func:`controllers.motion.reflected_step` as one compiled loop
(:func:`reflected_step`), as are the contact model's :func:`pushed_apart` and
:func:`contact_probability`. The references stay: ``tests/test_kalman.py`` checks these
equal to ``filterpy.kalman.KalmanFilter`` and to ``motion.reflected_step`` to 1e-12,
and ``BeliefConfig(kalman="filterpy")`` runs the belief on them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def predict(
    x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """x ← F x, P ← F P Fᵀ + Q for every filter: x (M, n), P (M, n, n) → new arrays
    (filterpy's ``KalmanFilter.predict()`` without control input, α = 1)."""
    return x @ F.T, F @ P @ F.T + Q


def update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The measurement update of every filter with its position z (M, 2): filterpy's
    ``KalmanFilter.update(z)``, the Joseph form P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ, one
    compiled loop. ``R`` is one (2, 2) for every filter or one per filter (M, 2, 2).
    Returns new x, P and the normalised innovation squared yᵀS⁻¹y (M,) (filterpy's
    ``mahalanobis`` squared)."""
    z = np.asarray(z, dtype=float)
    shape_ok = np.shape(R) in ((2, 2), (len(z), 2, 2))
    if z.ndim != 2 or z.shape[1] != 2 or np.shape(H)[0] != 2 or not shape_ok:
        raise ValueError(f"update takes z (M, 2), H (2, n), R (2, 2) or (M, 2, 2), got "
                         f"{z.shape}, {np.shape(H)}, {np.shape(R)}")  # fmt: skip
    R = np.ascontiguousarray(np.broadcast_to(np.asarray(R, dtype=float), (len(z), 2, 2)))
    return _update_kernel(
        np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(P, dtype=float),
        np.ascontiguousarray(z), np.asarray(H, dtype=float), R,
    )  # fmt: skip


@njit(cache=True, fastmath=False)
def _dot(a, b):
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@njit(cache=True, fastmath=False)
def _update_kernel(x, P, z, H, R):
    m, n = x.shape
    x_out, P_out, nis = np.empty((m, n)), np.empty((m, n, n)), np.empty(m)
    y, PHT, K, IKH = np.empty(2), np.empty((n, 2)), np.empty((n, 2)), np.empty((n, n))
    S, SI, tmp = np.empty((2, 2)), np.empty((2, 2)), np.empty((n, n))
    for j in range(m):
        for a in range(2):
            y[a] = z[j, a] - _dot(H[a], x[j])
        for r in range(n):
            for a in range(2):
                PHT[r, a] = _dot(P[j, r], H[a])
        for a in range(2):
            for c in range(2):
                S[a, c] = _dot(H[a], PHT[:, c]) + R[j, a, c]
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        SI[0, 0], SI[0, 1], SI[1, 0], SI[1, 1] = (
            S[1, 1] / det,
            -S[0, 1] / det,
            -S[1, 0] / det,
            S[0, 0] / det,
        )
        nis[j] = 0.0
        for a in range(2):
            for c in range(2):
                nis[j] += y[a] * SI[a, c] * y[c]
        for r in range(n):
            for a in range(2):
                K[r, a] = PHT[r, 0] * SI[0, a] + PHT[r, 1] * SI[1, a]
            x_out[j, r] = x[j, r] + K[r, 0] * y[0] + K[r, 1] * y[1]
            for c in range(n):
                IKH[r, c] = (1.0 if r == c else 0.0) - K[r, 0] * H[0, c] - K[r, 1] * H[1, c]
        for r in range(n):  # (I − KH) P
            for c in range(n):
                tmp[r, c] = _dot(IKH[r], P[j, :, c])
        for r in range(n):  # … (I − KH)ᵀ + K R Kᵀ
            for c in range(n):
                krk = 0.0
                for a in range(2):
                    krk += K[r, a] * (R[j, a, 0] * K[c, 0] + R[j, a, 1] * K[c, 1])
                P_out[j, r, c] = _dot(tmp[r], IKH[c]) + krk
    return x_out, P_out, nis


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
    """:func:`controllers.motion.reflected_step` (same arguments, same result to 1e-12),
    one compiled loop over the obstacles."""
    q2 = np.broadcast_to(np.asarray(q_vel, dtype=float) ** 2, (len(x),))
    walls = np.asarray(workspace, dtype=float)
    return _reflect_kernel(
        np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(P, dtype=float),
        np.ascontiguousarray(q2), float(dt), float(q_pos) ** 2, walls, float(radius),
        float(max_speed),
    )  # fmt: skip


def reflected_predict(
    x: np.ndarray,
    P: np.ndarray,
    horizon: int,
    *,
    dt: float,
    q_vel: float,
    q_pos: float,
    workspace: np.ndarray,
    radius: float,
    max_speed: float,
    contact_radius: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``horizon`` reflected steps in one compiled call: position means (N, M, 2) and
    covariances (N, M, 2, 2) after steps 1 … N (the belief's open-loop prediction);
    with ``contact_radius`` (R_obs), the means pushed apart after each step
    (:func:`pushed_apart` without robots)."""
    q2 = np.full(len(x), float(q_vel) ** 2)
    return _predict_kernel(
        np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(P, dtype=float), q2,
        int(horizon), float(dt), float(q_pos) ** 2, np.asarray(workspace, dtype=float),
        float(radius), float(max_speed), 0.0 if contact_radius is None else float(contact_radius),
    )  # fmt: skip


def pushed_apart(
    positions: np.ndarray,
    robots: np.ndarray | None,
    *,
    radius: float,
    robot_radius: float,
    fixed: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`controllers.motion.pushed_apart` (same arguments, same result to 1e-12),
    one compiled loop."""
    return _push_kernel(
        np.array(positions, dtype=float), _points(robots), _points(fixed), float(radius),
        float(robot_radius),
    )  # fmt: skip


def contact_probability(
    x: np.ndarray,
    P: np.ndarray,
    robots: np.ndarray | None,
    *,
    radius: float,
    robot_radius: float,
    fixed: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`controllers.motion.contact_probability` (same arguments, same result to
    1e-12), one compiled loop that skips pairs more than 9 σ apart (π < Φ(−9) ≈ 1.1e-19)."""
    return _contact_kernel(
        np.ascontiguousarray(np.asarray(x, dtype=float)[:, :2]),
        np.ascontiguousarray(np.asarray(P, dtype=float)[:, :2, :2]),
        _points(robots), _points(fixed), float(radius), float(robot_radius),
    )  # fmt: skip


def _points(points: np.ndarray | None) -> np.ndarray:
    """Robots or held means as a contiguous (K, 2) array for the kernels; none: (0, 2)."""
    if points is None:
        return np.empty((0, 2))
    return np.ascontiguousarray(points, dtype=float).reshape(-1, 2)


@njit(cache=True, fastmath=False)
def _touch(gx, gy, cov_j, cov_k, scale_j, reach):
    """Φ((reach − D)/σ), σ² = nᵀ(scale_j·Σ_j + Σ_k)n along n = g/D; 1 at D = 0."""
    top = scale_j * (cov_j[0, 0] + cov_j[1, 1])  # ≥ σ²: the traces bound it
    if cov_k is not None:
        top += cov_k[0, 0] + cov_k[1, 1]
    far = reach + 9.0 * math.sqrt(max(top, 1e-18))
    if abs(gx) > far or abs(gy) > far:  # D > reach + 9 σ
        return 0.0
    d = math.hypot(gx, gy)
    if d == 0.0:
        return 1.0
    nx, ny = gx / d, gy / d
    var = scale_j * (nx * nx * cov_j[0, 0] + 2.0 * nx * ny * cov_j[0, 1] + ny * ny * cov_j[1, 1])
    if cov_k is not None:
        var += nx * nx * cov_k[0, 0] + 2.0 * nx * ny * cov_k[0, 1] + ny * ny * cov_k[1, 1]
    z = (reach - d) / math.sqrt(max(var, 1e-18))
    return 0.0 if z < -9.0 else _ndtr(z)


@njit(cache=True, fastmath=False)
def _contact_kernel(pos, cov, robots, fixed, radius, robot_radius):
    m = pos.shape[0]
    out = np.zeros(m)
    for j in range(m):
        if not (math.isfinite(pos[j, 0]) and math.isfinite(pos[j, 1])):
            continue
        best = 0.0
        for k in range(m):
            if k != j and math.isfinite(pos[k, 0]) and math.isfinite(pos[k, 1]):
                p = _touch(pos[j, 0] - pos[k, 0], pos[j, 1] - pos[k, 1], cov[j], cov[k], 1.0,
                           2.0 * radius)  # fmt: skip
                best = max(best, p)
        for others, reach, scale in ((robots, radius + robot_radius, 1.0),
                                     (fixed, 2.0 * radius, 2.0)):  # fmt: skip
            for c in range(others.shape[0]):
                gx, gy = pos[j, 0] - others[c, 0], pos[j, 1] - others[c, 1]
                if math.isfinite(gx) and math.isfinite(gy):
                    best = max(best, _touch(gx, gy, cov[j], None, scale, reach))
        out[j] = best
    return out


@njit(cache=True, fastmath=False)
def _split(v):
    """Dekker's split of v into a high and a low half (Veltkamp's constant 2²⁷ + 1)."""
    t = v * 134217729.0
    hi = t - (t - v)
    return hi, v - hi


@njit(cache=True, fastmath=False)
def _product(x, y):
    """x·y exactly, as (rounded product, its rounding error): Dekker's mul12."""
    xh, xl = _split(x)
    yh, yl = _split(y)
    p, q = xh * yh, xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit(cache=True, fastmath=False)
def _add_term(csum, frac1, frac2, hi, lo):
    """CPython's step of ``vector_norm``: the term hi + lo added to ``csum`` exactly
    (a fast two-sum), the rounding parts to ``frac1`` and ``frac2``."""
    total = csum + hi
    return total, frac1 + lo, frac2 + ((csum - total) + hi)


@njit(cache=True, fastmath=False)
def _hypot(x, y):
    """``math.hypot(x, y)`` as CPython 3.11 computes it (``vector_norm``: scaled,
    summed in double-length arithmetic, one differential correction), bit for bit, so
    that the compiled push equals :func:`controllers.motion.pushed_apart`; C's
    ``hypot`` differs from it in the last bit about once in 170."""
    x, y = abs(x), abs(y)
    top = max(x, y)
    if math.isinf(top):
        return top
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if top == 0.0:
        return 0.0
    if top < _DBL_MIN:  # subnormal: scaled up exactly, as CPython does
        return _DBL_MIN * _scaled_hypot(x / _DBL_MIN, y / _DBL_MIN, top / _DBL_MIN)
    return _scaled_hypot(x, y, top)


_DBL_MIN = 2.2250738585072014e-308


@njit(cache=True, fastmath=False)
def _scaled_hypot(x, y, top):
    """:func:`_hypot` of finite x, y ≥ 0 with max(x, y) = ``top``, a normal number."""
    scale = math.ldexp(1.0, -math.frexp(top)[1])
    csum, frac1, frac2 = _add_term(1.0, 0.0, 0.0, *_product(x * scale, x * scale))
    csum, frac1, frac2 = _add_term(csum, frac1, frac2, *_product(y * scale, y * scale))
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    csum, frac1, frac2 = _add_term(csum, frac1, frac2, *_product(-h, h))  # csum − h²
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)  # one differential correction
    return h / scale


@njit(cache=True, fastmath=False)
def _push_kernel(out, robots, fixed, radius, robot_radius):
    """In place on ``out`` (M, 2): the pairs (half each, index order), then the fixed
    means (half), then the robots (all of it), as ``motion.pushed_apart``."""
    m, contact = out.shape[0], 2.0 * radius
    for j in range(m):
        for k in range(j + 1, m):
            gx, gy = out[j, 0] - out[k, 0], out[j, 1] - out[k, 1]
            if abs(gx) >= contact or abs(gy) >= contact:  # d ≥ max(|gx|, |gy|): apart
                continue
            d = _hypot(gx, gy)
            if 0 < d < contact:  # NaN compares False
                f = 0.5 * (contact - d) / d
                out[j, 0] += f * gx
                out[j, 1] += f * gy
                out[k, 0] -= f * gx
                out[k, 1] -= f * gy
    for others, reach, share in ((fixed, contact, 0.5), (robots, radius + robot_radius, 1.0)):
        for j in range(m):
            for c in range(others.shape[0]):
                gx, gy = out[j, 0] - others[c, 0], out[j, 1] - others[c, 1]
                if abs(gx) >= reach or abs(gy) >= reach:
                    continue
                d = _hypot(gx, gy)
                if 0 < d < reach:
                    f = share * (reach - d) / d
                    out[j, 0] += f * gx
                    out[j, 1] += f * gy
    return out


@njit(cache=True, fastmath=False)
def _predict_kernel(x, P, q2, horizon, dt, q_pos2, walls, radius, max_speed, contact_radius):
    """``horizon`` reflected steps; with ``contact_radius`` > 0 the means pushed apart
    after each (no robots: they move over the horizon)."""
    m = x.shape[0]
    means, covs = np.empty((horizon, m, 2)), np.empty((horizon, m, 2, 2))
    none = np.empty((0, 2))
    for i in range(horizon):
        x, P = _reflect_kernel(x, P, q2, dt, q_pos2, walls, radius, max_speed)
        if contact_radius > 0:
            pos = np.ascontiguousarray(x[:, :2])
            x[:, :2] = _push_kernel(pos, none, none, contact_radius, 0.0)
        means[i] = x[:, :2]
        covs[i] = P[:, :2, :2]
    return means, covs


_SIGNS = ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0))  # none, x, y, both reflected


@njit(cache=True, fastmath=False)
def _ndtr(a):
    return 0.5 * math.erfc(-a / math.sqrt(2.0))


@njit(cache=True, fastmath=False)
def _reflect_kernel(x, P, q2, dt, q_pos2, walls, radius, max_speed):
    """Per obstacle: the speed cap, the velocity noise, the reflection probabilities π
    per axis, then the moment-matched mixture of the four reflected components."""
    m = x.shape[0]
    mean_out, cov_out = np.empty((m, 4)), np.empty((m, 4, 4))
    pre, pi, w = np.empty(4), np.empty(2), np.empty(4)
    means, covs, fb, d = np.empty((4, 4)), np.empty((4, 4, 4)), np.empty((4, 4)), np.empty(4)
    pp, cov, mean = np.empty((4, 4)), np.empty((4, 4)), np.empty(4)
    for j in range(m):
        speed = math.hypot(x[j, 2], x[j, 3])
        scale = max_speed / max(speed, 1e-300) if speed > max_speed else 1.0
        pre[0], pre[1], pre[2], pre[3] = x[j, 0], x[j, 1], x[j, 2] * scale, x[j, 3] * scale
        pp[:] = P[j]
        pp[2, 2] += q2[j]
        pp[3, 3] += q2[j]
        for a in range(2):  # π: the rule fires when p + 2Δt·v is beyond the inset wall
            var_p, var_v, cov_pv = pp[a, a], pp[a + 2, a + 2], pp[a, a + 2]
            ahead = pre[a] + 2.0 * dt * pre[a + 2]
            sd_ahead = math.sqrt(max(var_p + 4.0 * dt * cov_pv + 4.0 * dt * dt * var_v, 1e-18))
            sd_v = math.sqrt(max(var_v, 1e-18))
            high = _ndtr((ahead - (walls[a] - radius)) / sd_ahead) * _ndtr(pre[a + 2] / sd_v)
            low = _ndtr((radius - ahead) / sd_ahead) * _ndtr(-pre[a + 2] / sd_v)
            pi[a] = min(max(high + low, 0.0), 1.0)
        w[0], w[1] = (1 - pi[0]) * (1 - pi[1]), pi[0] * (1 - pi[1])
        w[2], w[3] = (1 - pi[0]) * pi[1], pi[0] * pi[1]
        for c in range(4):  # component c: A = F·D, D = diag(1, 1, S): A P Aᵀ = F (D P D) Fᵀ
            sx, sy = _SIGNS[c]
            d[0], d[1], d[2], d[3] = 1.0, 1.0, sx, sy
            for r in range(4):
                for k in range(4):
                    fb[r, k] = d[r] * d[k] * pp[r, k]
            for r in range(2):
                means[c, r] = pre[r] + dt * d[r + 2] * pre[r + 2]
                means[c, r + 2] = d[r + 2] * pre[r + 2]
                for k in range(4):
                    fb[r, k] += dt * fb[r + 2, k]  # F (D P D)
            for r in range(4):
                for k in range(4):
                    covs[c, r, k] = fb[r, k] + (dt * fb[r, k + 2] if k < 2 else 0.0)
        for r in range(4):
            mean[r] = (
                w[0] * means[0, r] + w[1] * means[1, r] + w[2] * means[2, r] + w[3] * means[3, r]
            )
        cov[:] = 0.0
        for c in range(4):
            for r in range(4):
                for col in range(4):
                    spread = (means[c, r] - mean[r]) * (means[c, col] - mean[col])
                    cov[r, col] += w[c] * (covs[c, r, col] + spread)
        cov[0, 0] += q_pos2
        cov[1, 1] += q_pos2
        mean_out[j] = mean
        for r in range(4):
            for k in range(4):
                cov_out[j, r, k] = 0.5 * (cov[r, k] + cov[k, r])
    return mean_out, cov_out
