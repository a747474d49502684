"""Risk inflation (paper §3.4): κ(α), σ_max, R_safe, R_rr against hand-computed values."""

import math
import re

import numpy as np
import pytest

import riskenv
from controllers.risk import B_OBS, B_RR, kappa, r_rr, r_safe, sigma_max
from riskenv.checks import check_alpha


def rotation(deg: float) -> np.ndarray:
    t = math.radians(deg)
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])


@pytest.mark.parametrize(("alpha", "expected"), [(0.90, 2.146), (0.95, 2.448), (0.99, 3.035)])
def test_kappa_matches_the_papers_values(alpha, expected):
    assert kappa(alpha) == pytest.approx(expected, abs=1e-3)


@pytest.mark.parametrize("alpha", [0.01, 0.5, 0.9, 0.95, 0.999])
def test_kappa_matches_the_closed_form_for_two_degrees_of_freedom(alpha):
    # χ²₂ is exponential with mean 2: its α-quantile is -2 ln(1 - α).
    assert kappa(alpha) == pytest.approx(math.sqrt(-2.0 * math.log1p(-alpha)), rel=1e-12)


@pytest.mark.parametrize("alpha", [0, 1, 1.5, -0.1, math.nan, 0.0, 1.0, math.inf])
def test_kappa_rejects_alpha_outside_the_open_unit_interval(alpha):
    with pytest.raises(ValueError, match=re.escape(f"alpha must lie in (0, 1), got {alpha}") + "$"):
        kappa(alpha)


@pytest.mark.parametrize("alpha", ["0.9", None, True])
def test_kappa_rejects_non_numbers(alpha):
    with pytest.raises(ValueError, match=f"got {alpha!r}"):
        kappa(alpha)


def test_sigma_max_of_a_rotated_covariance_is_its_largest_principal_std():
    rot = rotation(30.0)
    cov = rot @ np.diag([4.0, 1.0]) @ rot.T
    assert abs(cov[0, 1]) > 1.0  # really off-diagonal
    assert float(sigma_max(cov)) == pytest.approx(2.0, abs=1e-12)


def test_sigma_max_of_diagonal_covariances():
    assert float(sigma_max(np.diag([0.09, 0.16]))) == pytest.approx(0.4, abs=1e-12)
    assert float(sigma_max(np.diag([0.16, 0.09]))) == pytest.approx(0.4, abs=1e-12)
    assert float(sigma_max(0.01 * np.eye(2))) == pytest.approx(0.1, abs=1e-12)


def test_sigma_max_clamps_rounding_below_zero():
    value = sigma_max(np.diag([-1e-18, -1e-18]))
    assert float(value) == 0.0


def test_sigma_max_is_vectorised_over_leading_dims():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((8, 3, 2, 2))
    cov = a @ np.swapaxes(a, -1, -2)  # symmetric positive semi-definite
    got = sigma_max(cov)
    assert got.shape == (8, 3)
    expected = np.sqrt(np.linalg.eigvalsh(cov)[..., -1])
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("shape", [(2,), (3, 3), (4, 2, 3)])
def test_sigma_max_rejects_non_2x2(shape):
    with pytest.raises(ValueError, match=re_shape(shape)):
        sigma_max(np.zeros(shape))


def re_shape(shape: tuple[int, ...]) -> str:
    return r"\(\.\.\., 2, 2\), got " + str(shape).replace("(", r"\(").replace(")", r"\)")


def test_r_safe_hand_case():
    got = r_safe(0.01 * np.eye(2), 0.95, robot_radius=0.25, obstacle_radius=0.35)
    assert float(got) == pytest.approx(0.25 + 0.35 + 0.15 + 2.4477468 * 0.1, abs=1e-6)


def test_r_safe_reads_radii_and_buffer_from_the_caller():
    sc = riskenv.scenarios.get("paper-3r2o")
    cov = np.diag([0.04, 0.01])  # σ_max = 0.2
    got = r_safe(cov, 0.99, robot_radius=sc.robot_radius, obstacle_radius=sc.obstacle_radius)
    assert float(got) == pytest.approx(0.25 + 0.35 + 0.15 + 3.0348542 * 0.2, abs=1e-6)
    zero_buffer = r_safe(cov, 0.99, robot_radius=1.0, obstacle_radius=2.0, buffer=0.0)
    assert float(zero_buffer) == pytest.approx(3.0 + 3.0348542 * 0.2, abs=1e-6)


def test_r_safe_is_vectorised_and_grows_with_alpha():
    cov = np.broadcast_to(np.diag([0.04, 0.01]), (8, 2, 2, 2))
    radii = {"robot_radius": 0.25, "obstacle_radius": 0.35}
    low, high = r_safe(cov, 0.90, **radii), r_safe(cov, 0.99, **radii)
    assert low.shape == high.shape == (8, 2)
    np.testing.assert_allclose(high - low, (3.0348542 - 2.1459660) * 0.2, atol=1e-6)


def test_r_safe_radii_are_keyword_only_without_defaults():
    with pytest.raises(TypeError):
        r_safe(np.eye(2), 0.95, 0.25, 0.35)
    with pytest.raises(TypeError):
        r_safe(np.eye(2), 0.95)


def test_r_safe_rejects_bad_alpha():
    with pytest.raises(ValueError, match=r"got 1\.5"):
        r_safe(np.eye(2), 1.5, robot_radius=0.25, obstacle_radius=0.35)


def test_r_rr_and_the_papers_buffers():
    assert (B_OBS, B_RR) == (0.15, 0.10)
    assert r_rr(0.25) == pytest.approx(0.6, abs=1e-12)
    assert r_rr(riskenv.scenarios.get("paper-3r2o").robot_radius) == pytest.approx(0.6)
    assert r_rr(0.25, buffer=0.0) == pytest.approx(0.5, abs=1e-12)


@pytest.mark.parametrize("alpha", [1.5, 0, math.nan, "0.9", None, True, np.float64(2.0)])
def test_kappa_checks_alpha_by_the_harness_rule(alpha):
    with pytest.raises(ValueError) as harness:
        check_alpha(alpha)
    with pytest.raises(ValueError) as controller:
        kappa(alpha)
    assert str(controller.value) == str(harness.value)
    assert "alpha must" in str(harness.value) and str(alpha) in str(harness.value)
