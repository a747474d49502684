"""The "reflect" belief: predictions bounce off the known walls and respect the speed
cap (hand cases at each wall and a corner), its start prior, and the manoeuvre-adaptive
filter step against a hand-computed Kalman update."""

import math

import numpy as np
import pytest
from scipy.stats import chi2

import riskenv
from controllers.belief import BeliefConfig, ObstacleBelief
from controllers.motion import cap_speed, reflected_step

WALLS = np.array([10.0, 10.0])
MODEL = {"dt": 0.2, "q_vel": 0.0, "q_pos": 0.0, "workspace": WALLS, "radius": 0.35,
         "max_speed": 0.6}  # fmt: skip
SURE = 1e-12 * np.eye(4)  # a belief that is certain: the rule fires or not, all of it


def step(state):
    x, _ = reflected_step(np.array([state], dtype=float), SURE[None].copy(), **MODEL)
    return x[0]


@pytest.mark.parametrize(
    ("state", "expected"),
    [
        # the rule fires when ℓ = p + 2Δt·v passes 0.35 or 9.65 with v pointing out
        ((9.55, 5.0, 0.3, 0.0), (9.49, 5.0, -0.3, 0.0)),  # right wall: ℓ = 9.67
        ((9.40, 5.0, 0.3, 0.0), (9.46, 5.0, 0.3, 0.0)),  # ℓ = 9.52: not yet
        ((0.45, 5.0, -0.3, 0.0), (0.51, 5.0, 0.3, 0.0)),  # left wall: ℓ = 0.33
        ((5.0, 0.40, 0.0, -0.2), (5.0, 0.44, 0.0, 0.2)),  # bottom: ℓ = 0.32
        ((5.0, 9.60, 0.1, 0.2), (5.02, 9.56, 0.1, -0.2)),  # top: ℓ = 9.68
        ((9.55, 9.60, 0.3, 0.2), (9.49, 9.56, -0.3, -0.2)),  # corner: both reverse
        ((9.60, 5.0, -0.3, 0.0), (9.54, 5.0, -0.3, 0.0)),  # near a wall, moving away
    ],
)
def test_a_certain_prediction_bounces_as_the_obstacle_does(state, expected):
    np.testing.assert_allclose(step(state), expected, atol=1e-9)


def test_the_speed_cap_scales_the_mean_velocity_back():
    x = np.array([[5.0, 5.0, 0.6, 0.8], [5.0, 5.0, 0.3, 0.0]])
    np.testing.assert_allclose(cap_speed(x, 0.6)[:, 2:], [[0.36, 0.48], [0.3, 0.0]])
    np.testing.assert_allclose(step((5.0, 5.0, 0.6, 0.8)), (5.072, 5.096, 0.36, 0.48))


def test_an_uncertain_bounce_mixes_both_outcomes():
    """Half the belief past the threshold: the mean velocity is near zero, the velocity
    variance is that of the two outcomes ±0.3 m/s."""
    P = np.diag([1e-4, 1e-4, 1e-8, 1e-8])
    x = np.array([[9.65 - 0.12, 5.0, 0.3, 0.0]])  # ℓ exactly at the threshold
    mean, cov = reflected_step(x, P[None], **MODEL)
    assert mean[0, 2] == pytest.approx(0.0, abs=0.02)
    assert cov[0, 2, 2] == pytest.approx(0.09, rel=0.05)


def track(belief, end, steps=40):
    """Feed a noise-free track along x at 0.3 m/s that ends at x = ``end``."""
    for t in range(steps):
        belief.update(np.array([[end - 0.06 * (steps - 1 - t), 5.0]]))
    return belief


def test_the_belief_keeps_its_horizon_inside_the_walls():
    """0.3 m/s toward the right wall from 9.25 m: the paper's filter predicts the obstacle
    through the wall (9.73 m after 8 steps); the reflecting belief stops short of it and
    widens, unsure of when the bounce comes."""
    sc = riskenv.scenarios.get("paper-3r2o").replace(n_obstacles=1)
    reflect = track(ObstacleBelief.from_scenario(sc), 9.25)
    cv = track(ObstacleBelief.from_scenario(sc, BeliefConfig(model="cv")), 9.25)
    (means, covs), (cv_means, cv_covs) = reflect.predict(8), cv.predict(8)
    assert cv_means[-1, 0, 0] == pytest.approx(9.25 + 8 * 0.06, abs=0.01)
    assert means[:, 0, 0].max() < 9.65 - 0.1  # centre inside the reachable band
    assert np.all(np.diff(means[:, 0, 0]) >= 0)  # slowing down to the wall
    assert covs[-1, 0, 0, 0] > cv_covs[-1, 0, 0, 0]  # the bounce's timing is uncertain
    far = track(ObstacleBelief.from_scenario(sc), 6.0).predict(8)[0]  # far from walls:
    np.testing.assert_allclose(far[:, 0, 0], 6.0 + 0.06 * np.arange(1, 9), atol=0.01)


def test_the_start_prior_is_sized_to_the_initial_speeds():
    sc = riskenv.scenarios.get("paper-3r2o")  # speeds uniform in [0.2, 0.4] m/s
    belief = ObstacleBelief.from_scenario(sc)
    assert belief.initial_speed_std == pytest.approx(math.sqrt((0.04 + 0.08 + 0.16) / 3 / 2))
    belief.update(np.zeros((2, 2)) + 5.0)
    v2 = belief.initial_speed_std**2
    np.testing.assert_allclose(np.diag(belief.state_covariance[0]), [0.0625, 0.0625, v2, v2])
    paper = ObstacleBelief.from_scenario(sc, BeliefConfig(model="cv"))
    assert paper.initial_speed_std == sc.obstacle_max_speed


def kalman(x, P, z, R):
    """The textbook update with H = [I 0], by hand."""
    H = np.hstack([np.eye(2), np.zeros((2, 2))])
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    y = z - H @ x
    I_KH = np.eye(4) - K @ H
    return x + K @ y, I_KH @ P @ I_KH.T + K @ R @ K.T, y @ np.linalg.solve(S, y)


@pytest.mark.parametrize("kalman_kind", ["batched", "filterpy"])
def test_one_reflecting_step_matches_the_hand_computed_update(kalman_kind):
    sc = riskenv.scenarios.get("paper-3r2o").replace(n_obstacles=1)
    belief = ObstacleBelief.from_scenario(sc, BeliefConfig(kalman=kalman_kind))
    x, P = track(belief, 9.5).state[0], belief.state_covariance[0]
    assert x[0] + 0.4 * x[2] > 9.65 - 2 * math.sqrt(P[0, 0])  # the rule may fire now
    z = np.array([x[0] - 0.06, 5.0])
    model = {**MODEL, "q_vel": sc.obstacle_velocity_noise}
    prior = reflected_step(x[None], P[None], **model)
    expected, expected_P, nis = kalman(prior[0][0], prior[1][0], z, belief.R)
    assert nis < chi2.isf(0.001, 2)  # an expected bounce is no manoeuvre
    belief.update(z[None])
    np.testing.assert_allclose(belief.state[0], expected, atol=1e-10)
    np.testing.assert_allclose(belief.state_covariance[0], expected_P, atol=1e-12)
    assert belief.state[0, 2] < x[2] and belief.manoeuvres == 0  # partly bounced


@pytest.mark.parametrize("kalman_kind", ["batched", "filterpy"])
def test_an_improbable_innovation_widens_the_step(kalman_kind):
    sc = riskenv.scenarios.get("paper-3r2o").replace(n_obstacles=1)
    config = BeliefConfig(kalman=kalman_kind)
    belief = ObstacleBelief.from_scenario(sc, config)
    x, P = track(belief, 5.0, steps=30).state[0], belief.state_covariance[0]
    z = np.array([x[0] + 0.06, 6.5])  # pushed 1.5 m sideways: yᵀS⁻¹y ≫ χ²₂(0.999)
    q = math.hypot(sc.obstacle_velocity_noise, config.manoeuvre_noise)
    prior = reflected_step(x[None], P[None], **{**MODEL, "q_vel": q})
    expected, expected_P, _ = kalman(prior[0][0], prior[1][0], z, belief.R)
    belief.update(z[None])
    assert belief.manoeuvres == 1
    np.testing.assert_allclose(belief.state[0], expected, atol=1e-10)
    np.testing.assert_allclose(belief.state_covariance[0], expected_P, atol=1e-12)
    assert belief.state_covariance[0, 3, 3] > 10 * P[3, 3]  # the velocity is unsure again


@pytest.mark.parametrize("implementation", ["numpy", "batched"])
def test_a_certain_bounce_moves_the_covariance_by_hand(implementation):
    """A near-certain belief whose rule fires: the prior is A (P + Q_v) Aᵀ with
    A = F·S, S reversing v_x, Q_v the velocity noise added before the bounce."""
    from controllers import kalman

    dt, q = 0.2, 0.001  # small enough that ℓ lies 50σ past the threshold
    x = np.array([9.55, 5.0, 0.3, -0.1])  # ℓ = 9.67 > 9.65: x reverses, y does not
    P = np.diag([1e-6, 2e-6, 1e-7, 3e-7])
    F = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    S = np.diag([1.0, 1.0, -1.0, 1.0])
    A = F @ S
    expected_P = A @ (P + np.diag([0, 0, q * q, q * q])) @ A.T
    step = reflected_step if implementation == "numpy" else kalman.reflected_step
    mean, cov = step(x[None], P[None], **{**MODEL, "q_vel": q})
    np.testing.assert_allclose(mean[0], A @ x, atol=1e-9)
    np.testing.assert_allclose(cov[0], expected_P, atol=1e-12)
