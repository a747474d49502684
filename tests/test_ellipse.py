"""The elliptical inflation (beyond the paper's σ_max disc): hand values, and the cost's
exact gradient with an obstacle metric against central differences."""

import math

import numpy as np
import pytest

from controllers.cost import PlanningProblem, cost, cost_and_gradient
from controllers.risk import ellipse_inflation, kappa, r_safe

RADII = {"robot_radius": 0.25, "obstacle_radius": 0.35}
BASE = 0.25 + 0.35 + 0.15  # R_robot + R_obs + b_obs


def test_an_axis_aligned_covariance_gives_the_grown_semi_axes():
    cov = np.diag([0.04, 0.01])  # σ = 0.2 m along x, 0.1 m along y
    radius, metric = ellipse_inflation(cov, 0.95, **RADII)
    k = kappa(0.95)
    a1, a2 = k * 0.2 + BASE, k * 0.1 + BASE
    assert radius == pytest.approx(math.sqrt(a1 * a2))
    np.testing.assert_allclose(metric, np.diag([a1 * a2 / a1**2, a1 * a2 / a2**2]), atol=1e-12)
    # d = sqrt(eᵀGe) equals R exactly on the grown ellipse's axes ends
    for e in (np.array([a1, 0.0]), np.array([0.0, a2])):
        assert math.sqrt(e @ metric @ e) == pytest.approx(radius)


def test_an_isotropic_covariance_is_the_papers_disc():
    cov = 0.09 * np.eye(2)
    radius, metric = ellipse_inflation(cov, 0.99, **RADII)
    assert radius == pytest.approx(float(r_safe(cov, 0.99, **RADII)))
    np.testing.assert_allclose(metric, np.eye(2), atol=1e-12)


def test_a_rotated_covariance_rotates_the_ellipse():
    c, s = math.cos(0.6), math.sin(0.6)
    rot = np.array([[c, -s], [s, c]])
    cov = rot @ np.diag([0.09, 0.0025]) @ rot.T
    radius, metric = ellipse_inflation(cov, 0.90, **RADII)
    a_major = kappa(0.90) * 0.3 + BASE
    tip = a_major * rot[:, 0]  # the end of the major axis
    assert math.sqrt(tip @ metric @ tip) == pytest.approx(radius)
    # batched shapes
    r2, g2 = ellipse_inflation(np.stack([cov, cov]), 0.90, **RADII)
    assert r2.shape == (2,) and g2.shape == (2, 2, 2)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match=r"cov must have shape \(\.\.\., 2, 2\), got \(3,\)"):
        ellipse_inflation(np.ones(3), 0.95, **RADII)
    with pytest.raises(ValueError, match=r"alpha must lie in \(0, 1\), got 1.5"):
        ellipse_inflation(np.eye(2), 1.5, **RADII)


def _problem(seed: int) -> tuple[np.ndarray, PlanningProblem]:
    rng = np.random.default_rng(seed)
    n, m = 6, 3
    p0 = np.array([2.0, 2.0])
    u = rng.uniform(-1.0, 1.0, (n, 2))
    path = p0 + 0.2 * np.cumsum(u, axis=0)
    covs = rng.uniform(0.001, 0.05, (n, m, 1, 1)) * np.eye(2)
    covs[..., 0, 1] = covs[..., 1, 0] = rng.uniform(-0.5, 0.5, (n, m)) * covs[..., 0, 0]
    covs[..., 1, 1] *= rng.uniform(0.2, 3.0, (n, m))
    radius, metric = ellipse_inflation(covs, 0.95, **RADII)
    means = path[:, None, :] + rng.uniform(-1.0, 1.0, (n, m, 2)) * radius[..., None]
    pr = PlanningProblem(
        position=p0, goal=np.array([5.0, 5.0]), last_command=np.zeros(2), dt=0.2,
        obstacle_means=means, r_safe=radius, others=np.zeros((0, n, 2)), r_rr=0.6,
        lower=np.zeros(2), upper=np.full(2, 10.0), obstacle_metric=metric,
    )  # fmt: skip
    return u.ravel(), pr


@pytest.mark.parametrize("seed", range(20))
def test_the_ellipse_cost_gradient_matches_central_differences(seed):
    u, pr = _problem(seed)
    value, grad = cost_and_gradient(u, pr)
    assert value > 0
    step, numeric = 1e-6, np.empty_like(u)
    for k in range(u.size):
        du = np.zeros_like(u)
        du[k] = step
        numeric[k] = (cost(u + du, pr) - cost(u - du, pr)) / (2 * step)
    assert np.linalg.norm(grad - numeric) / np.linalg.norm(grad) < 1e-5


def test_the_ellipse_penalty_by_hand():
    # one step, one obstacle 0.1 m along x from the robot's next position, G = diag(4, 1)
    metric = np.diag([4.0, 1.0]).reshape(1, 1, 2, 2)
    pr = PlanningProblem(
        position=np.zeros(2), goal=np.zeros(2), last_command=np.zeros(2), dt=0.2,
        obstacle_means=np.array([[[0.1, 0.0]]]), r_safe=np.array([[1.0]]),
        others=np.zeros((0, 1, 2)), r_rr=0.6, lower=np.full(2, -9.0), upper=np.full(2, 9.0),
        obstacle_metric=metric,
    )  # fmt: skip
    # u = 0: e = (−0.1, 0), d = sqrt(4·0.01) = 0.2, penalty 400·0.8²
    assert cost(np.zeros(2), pr) == pytest.approx(400 * 0.8**2)


def test_a_metric_that_is_not_positive_definite_is_refused():
    with pytest.raises(
        ValueError,
        match=r"positive definite 2x2 matrices, got \[\[1.0, 0.0\], \[0.0, -1.0\]\] at step 0, obstacle 0",
    ):
        PlanningProblem(
            position=np.zeros(2), goal=np.zeros(2), last_command=np.zeros(2), dt=0.2,
            obstacle_means=np.zeros((1, 1, 2)), r_safe=np.ones((1, 1)),
            others=np.zeros((0, 1, 2)), r_rr=0.6, lower=np.zeros(2), upper=np.ones(2),
            obstacle_metric=np.diag([1.0, -1.0]).reshape(1, 1, 2, 2),
        )  # fmt: skip
