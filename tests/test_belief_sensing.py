"""The belief under the sensor model: range–bearing updates by hand, prediction-only
steps for missed obstacles, tracks that start when first seen, latency compensation."""

import numpy as np
import pytest

from controllers.belief import ObstacleBelief
from controllers.motion import constant_velocity_model
from riskenv.scenarios.sensor import SensorConfig

RB = SensorConfig(model="range_bearing", sigma_range=0.1, sigma_range_per_m=0.05,
                  sigma_bearing=0.05)  # fmt: skip


def cv(n=1, q=0.0, s=0.0, sensor=None, kalman="batched", **kw):
    return ObstacleBelief(n, dt=0.2, sigma_meas=0.25, position_noise=q, velocity_noise=q,
                          initial_speed_std=s, sensor=sensor, kalman=kalman, **kw)  # fmt: skip


@pytest.mark.parametrize("kalman", ["batched", "filterpy"])
def test_range_bearing_update_by_hand(kalman):
    # obstacle at (3, 4) from (0, 0): d = 5, σ_r = 0.1 + 0.05·5 = 0.35, d σ_b = 0.25,
    # u = (0.6, 0.8), n = (−0.8, 0.6): R = 0.1225 u uᵀ + 0.0625 n nᵀ
    R = np.array([[0.0841, 0.0288], [0.0288, 0.1009]])
    belief = cv(sensor=RB, kalman=kalman)
    belief.update([[3.0, 4.0]], observer=[0.0, 0.0])
    np.testing.assert_allclose(belief.covariance[0], R, atol=1e-12)  # the first prior is R
    belief.update([[3.2, 3.9]], observer=[0.0, 0.0])  # P⁻ = R, R at (3, 4): K = I/2
    np.testing.assert_allclose(belief.mean[0], [3.1, 3.95], atol=1e-12)
    np.testing.assert_allclose(belief.covariance[0], R / 2, atol=1e-12)
    np.testing.assert_allclose(belief.velocity[0], [0.0, 0.0], atol=1e-12)


def test_range_bearing_r_is_linearised_at_the_prediction_not_the_measurement():
    belief = cv(sensor=RB)
    belief.update([[3.0, 4.0]], observer=[0.0, 0.0])
    belief.update([[6.0, 8.0]], observer=[0.0, 0.0])  # far from the prediction (3, 4)
    R = np.array([[0.0841, 0.0288], [0.0288, 0.1009]])
    gain = R @ np.linalg.inv(2 * R)
    np.testing.assert_allclose(belief.mean[0], [3.0, 4.0] + gain @ [3.0, 4.0], atol=1e-12)
    with pytest.raises(ValueError, match="range_bearing sensor's belief needs observer"):
        belief.update([[3.0, 4.0]])


@pytest.mark.parametrize("kalman", ["batched", "filterpy"])
def test_a_miss_leaves_the_belief_predicted_only(kalman):
    belief = cv(2, q=0.02, s=0.3, kalman=kalman)
    belief.update([[1.0, 1.0], [5.0, 5.0]])
    x0, P0 = belief.state, belief.state_covariance
    F, Q = constant_velocity_model(0.2, 0.02, 0.02)
    belief.update([[1.1, 1.0], [9.0, 9.0]], measured=np.array([True, False]))
    belief.update([[1.2, 1.0], [9.0, 9.0]], measured=np.array([True, False]))
    P2 = F @ (F @ P0[1] @ F.T + Q) @ F.T + Q
    np.testing.assert_allclose(belief.state[1], F @ F @ x0[1], atol=1e-12)
    np.testing.assert_allclose(belief.state_covariance[1], P2, atol=1e-12)
    assert np.trace(P2[:2, :2]) > np.trace(P0[1][:2, :2])
    assert np.trace(belief.covariance[0]) < np.trace(P0[0][:2, :2])  # the seen one shrinks


def test_a_track_starts_when_the_obstacle_is_first_seen():
    belief = cv(2, q=0.02, s=0.3)
    belief.update([[0.0, 0.0], [0.0, 0.0]], measured=np.array([False, False]))
    assert belief.initialised and not belief.tracked.any()
    assert np.isnan(belief.state).all()
    belief.update([[2.0, 3.0], [0.0, 0.0]], measured=np.array([True, False]))
    assert belief.tracked.tolist() == [True, False]
    np.testing.assert_allclose(belief.state[0], [2.0, 3.0, 0.0, 0.0])
    np.testing.assert_allclose(belief.covariance[0], 0.0625 * np.eye(2))
    means, covs = belief.predict(3)
    assert np.isfinite(means[:, 0]).all() and np.isnan(means[:, 1]).all()
    assert np.isnan(covs[:, 1]).all() and np.trace(covs[2, 0]) > np.trace(covs[0, 0])
    with pytest.raises(ValueError, match=r"measured must be a bool array of shape \(2,\)"):
        belief.update([[0.0, 0.0], [0.0, 0.0]], measured=[1, 0])


@pytest.mark.parametrize("model", ["cv", "reflect"])
def test_latency_carries_the_filter_l_steps_forward(model):
    from controllers.belief import BeliefConfig
    from riskenv.scenarios import presets

    sc = presets.get("paper-3r2o")
    late = sc.replace(sensor={"latency_steps": 2})
    config = BeliefConfig(model=model)
    now, lagged = (
        ObstacleBelief.from_scenario(sc, config),
        ObstacleBelief.from_scenario(late, config),
    )
    rng = np.random.default_rng(3)
    for t in range(6):
        z = np.array([[3.0 + 0.1 * t, 4.0], [6.0, 2.0 + 0.05 * t]]) + 0.1 * rng.standard_normal(
            (2, 2)
        )
        now.update(z)
        lagged.update(z)
    x, P = now.state, now.state_covariance  # the same filter, at the measurements' time
    for _ in range(2):
        x, P = now._prior(x, P, now.velocity_noise)
    np.testing.assert_allclose(lagged.state, x, atol=1e-12)
    np.testing.assert_allclose(lagged.state_covariance, P, atol=1e-12)
    means, covs = lagged.predict(3)
    full_means, full_covs = now.predict(5)
    np.testing.assert_allclose(means, full_means[2:], atol=1e-12)
    np.testing.assert_allclose(covs, full_covs[2:], atol=1e-12)


@pytest.mark.parametrize("kalman", ["batched", "filterpy"])
def test_a_track_touching_a_robot_gets_the_manoeuvre_noise(kalman):
    from controllers.belief import BeliefConfig
    from riskenv.scenarios import presets

    sc = presets.get("paper-3r2o")
    config = BeliefConfig(contact_margin=0.05, kalman=kalman)
    plain = ObstacleBelief.from_scenario(sc, BeliefConfig(kalman=kalman))
    pushed = ObstacleBelief.from_scenario(sc, config)
    assert pushed.contact_distance == pytest.approx(0.25 + 0.35 + 0.05)
    z = np.array([[5.0, 5.0], [2.0, 2.0]])
    robots = np.array([[5.6, 5.0]])  # 0.6 m from obstacle 0: touching; 4.2 m from obstacle 1
    for belief in (plain, pushed):
        belief.update(z, robots=robots)
        belief.update(z, measured=np.array([False, False]), robots=robots)
    q, q_m = plain.velocity_noise, pushed._manoeuvre_q
    dv_plain = plain.state_covariance[:, 2, 2]
    dv_pushed = pushed.state_covariance[:, 2, 2]
    assert dv_pushed[0] - dv_plain[0] == pytest.approx(q_m**2 - q**2, rel=1e-9)
    assert dv_pushed[1] == pytest.approx(dv_plain[1], rel=1e-12)
