"""Risk inflation of the safety radii (paper §3.4): κ(α), σ_max, R_safe and R_rr.

Pure, vectorised functions. α is a risk-inflation coefficient of a deterministic
surrogate, not a certified probability of no collision (SPEC.md).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import chi2

from riskenv.checks import check_alpha

B_OBS = 0.15
"""b_obs: robot–obstacle buffer in m (paper §3.4)."""

B_RR = 0.10
"""b_rr: robot–robot buffer in m (paper §3.4)."""


def kappa(alpha: float) -> float:
    """κ(α) = sqrt(χ²₂⁻¹(α)), the inflation factor of σ_max (paper §3.4); α ∈ (0, 1)."""
    return _kappa(check_alpha(alpha))


@functools.lru_cache(maxsize=64)
def _kappa(alpha: float) -> float:
    """sqrt(χ²₂⁻¹(α)), cached: the MPC asks once per robot and cycle, scipy's ppf costs
    ~0.1 ms."""
    return math.sqrt(float(chi2.ppf(alpha, 2)))


def sigma_max(cov: ArrayLike) -> np.ndarray:
    """σ_max = sqrt(λ_max(Σ)) of position covariances (..., 2, 2) → (...) in m (paper §3.4).

    Closed form of the larger eigenvalue of a symmetric 2×2 matrix; the symmetric part
    of ``cov`` is used and a slightly negative λ_max from rounding is clamped to 0.
    """
    cov = np.asarray(cov, dtype=float)
    if cov.shape[-2:] != (2, 2):
        raise ValueError(f"cov must have shape (..., 2, 2), got {cov.shape}")
    a, d = cov[..., 0, 0], cov[..., 1, 1]
    b = 0.5 * (cov[..., 0, 1] + cov[..., 1, 0])
    lam = 0.5 * (a + d) + np.hypot(0.5 * (a - d), b)
    return np.sqrt(np.maximum(lam, 0.0))


def r_safe(
    cov: ArrayLike,
    alpha: float,
    *,
    robot_radius: float,
    obstacle_radius: float,
    buffer: float = B_OBS,
) -> np.ndarray:
    """R_safe = R_robot + R_obs + b_obs + κ(α)·σ_max(Σ), shape (...) of ``cov`` (paper §3.4).

    Pass the radii of the scenario (``scenario.robot_radius``, ``scenario.obstacle_radius``).
    """
    return robot_radius + obstacle_radius + buffer + kappa(alpha) * sigma_max(cov)


def r_rr(robot_radius: float, buffer: float = B_RR) -> float:
    """R_rr = 2·R_robot + b_rr, the robot–robot separation in m (paper §3.4)."""
    return 2.0 * robot_radius + buffer


def ellipse_inflation(
    cov: ArrayLike,
    alpha: float,
    *,
    robot_radius: float,
    obstacle_radius: float,
    buffer: float = B_OBS,
) -> tuple[np.ndarray, np.ndarray]:
    """The α-confidence ellipse of Σ grown by the radii, as (R, G) of ``d = sqrt(eᵀGe) < R``.

    Beyond the paper (its stated limitation: σ_max treats every direction as the worst
    one). Σ = U diag(λ₁, λ₂) Uᵀ; the ellipse {e : eᵀΣ⁻¹e ≤ κ(α)²} has semi-axes κ√λᵢ,
    grown by r = R_robot + R_obs + b_obs to aᵢ = κ√λᵢ + r. That equals the ellipse
    grown by a disc of radius r along the principal axes and lies inside it between
    them, on the unsafe side, by a gap that grows with the aspect ratio toward r
    (measured: 0.05 m for κ√λ = 0.5 and 0.1 m with r = 0.75; 0.23 m for 2 m and ~0).
    Returned so
    that the MPC cost measures it in metres: R = √(a₁a₂) and G = R² U diag(a₁⁻², a₂⁻²) Uᵀ,
    so ``d < R`` iff e lies inside the grown ellipse, and G = I, R = R_safe when Σ is
    isotropic. Shapes: ``cov`` (..., 2, 2) → R (...), G (..., 2, 2).
    """
    cov = np.asarray(cov, dtype=float)
    if cov.shape[-2:] != (2, 2):
        raise ValueError(f"cov must have shape (..., 2, 2), got {cov.shape}")
    k = kappa(alpha)
    lam, vec = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    axes = k * np.sqrt(np.maximum(lam, 0.0)) + (robot_radius + obstacle_radius + buffer)
    radius = np.sqrt(axes[..., 0] * axes[..., 1])
    scaled = vec * (radius[..., None] / axes)[..., None, :]  # U diag(R / aᵢ)
    return radius, scaled @ np.swapaxes(scaled, -1, -2)
