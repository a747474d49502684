"""The obstacle belief (paper §3.3): Kalman step by hand, open-loop prediction, the real env."""

import math
import re

import numpy as np
import pytest

import riskenv
from controllers.belief import BeliefConfig, ObstacleBelief
from controllers.risk import sigma_max

SCENARIO = riskenv.scenarios.get("paper-3r2o")
CV = BeliefConfig(model="cv")  # the paper's filter, which these hand computations follow
Z0 = np.array([[2.0, 3.0], [7.5, 4.0]])
Z1 = np.array([[2.1, 2.95], [7.3, 4.2]])


def two_step_belief() -> ObstacleBelief:
    belief = ObstacleBelief.from_scenario(SCENARIO, CV)
    belief.update(Z0)
    belief.update(Z1)
    return belief


def test_first_measurement_sets_the_documented_prior():
    belief = ObstacleBelief.from_scenario(SCENARIO, CV)
    belief.update(Z0)
    s2, v2 = SCENARIO.sigma_meas**2, SCENARIO.obstacle_max_speed**2
    np.testing.assert_array_equal(belief.mean, Z0)
    np.testing.assert_array_equal(belief.velocity, np.zeros((2, 2)))
    expected = np.diag([s2, s2, v2, v2])
    np.testing.assert_array_equal(belief.state_covariance, [expected, expected])


def test_one_kalman_step_matches_hand_computed_matrices():
    dt, sm = SCENARIO.dt, SCENARIO.sigma_meas
    q_pos, q_vel, s = 0.02, SCENARIO.obstacle_velocity_noise, SCENARIO.obstacle_max_speed
    F = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    H = np.array([[1, 0, 0, 0], [0, 1, 0, 0]], dtype=float)
    Q = np.diag([q_pos**2, q_pos**2, q_vel**2, q_vel**2])
    R = sm**2 * np.eye(2)
    P0 = np.diag([sm**2, sm**2, s**2, s**2])
    belief = two_step_belief()
    for j in range(2):
        x0 = np.array([*Z0[j], 0.0, 0.0])
        x_prior, P_prior = F @ x0, F @ P0 @ F.T + Q
        K = P_prior @ H.T @ np.linalg.inv(H @ P_prior @ H.T + R)
        x_post = x_prior + K @ (Z1[j] - H @ x_prior)
        P_post = (np.eye(4) - K @ H) @ P_prior
        np.testing.assert_allclose(belief.mean[j], x_post[:2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(belief.velocity[j], x_post[2:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(belief.covariance[j], P_post[:2, :2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(belief.state_covariance[j], P_post, rtol=0, atol=1e-12)
    # The same step per axis in scalars: the axes decouple and the velocity prior is zero.
    p00 = sm**2 + dt**2 * s**2 + q_pos**2
    gain_pos, gain_vel = p00 / (p00 + sm**2), dt * s**2 / (p00 + sm**2)
    np.testing.assert_allclose(belief.mean, Z0 + gain_pos * (Z1 - Z0), atol=1e-12)
    np.testing.assert_allclose(belief.velocity, gain_vel * (Z1 - Z0), atol=1e-12)
    assert belief.covariance[0, 0, 0] == pytest.approx((1 - gain_pos) * p00, abs=1e-12)


def test_parameters_come_from_the_scenario_and_the_config():
    sc = SCENARIO.replace(dt=0.5, sigma_meas=0.1, obstacle_velocity_noise=0.03)
    belief = ObstacleBelief.from_scenario(sc, CV)
    assert belief.F[0, 2] == belief.F[1, 3] == 0.5
    np.testing.assert_allclose(np.diag(belief.Q), [0.02**2, 0.02**2, 0.03**2, 0.03**2])
    np.testing.assert_allclose(belief.R, 0.01 * np.eye(2))
    config = BeliefConfig(model="cv", position_noise=0.0, velocity_noise=0.1, initial_speed_std=1.0)
    tuned = ObstacleBelief.from_scenario(sc, config)
    tuned.update(Z0)
    np.testing.assert_allclose(np.diag(tuned.Q), [0.0, 0.0, 0.01, 0.01])
    np.testing.assert_allclose(np.diag(tuned.state_covariance[0]), [0.01, 0.01, 1.0, 1.0])


@pytest.mark.parametrize(
    ("field", "value"),
    [("position_noise", -0.1), ("velocity_noise", -0.5), ("initial_speed_std", -2.0)],
)
def test_config_rejects_negative_values_naming_them(field, value):
    with pytest.raises(ValueError, match=re.escape(f"{field} must be a number >= 0, got {value}")):
        BeliefConfig(**{field: value})


def test_config_rejects_unknown_models_and_non_finite_values():
    with pytest.raises(ValueError, match=r"model must be one of \('reflect', 'cv'\), got 'ukf'"):
        BeliefConfig(model="ukf")
    with pytest.raises(ValueError, match=r"innovation_gate must lie in \[0, 1\), got 1"):
        BeliefConfig(innovation_gate=1)
    with pytest.raises(ValueError, match="got nan"):
        BeliefConfig(velocity_noise=math.nan)


def test_predicted_means_follow_the_constant_velocity_model():
    belief = two_step_belief()
    means, _ = belief.predict(8)
    assert means.shape == (8, 2, 2)
    assert np.abs(belief.velocity).min() > 0.01  # a non-trivial velocity to extrapolate
    for i in range(1, 9):
        expected = belief.mean + i * SCENARIO.dt * belief.velocity
        np.testing.assert_allclose(means[i - 1], expected, atol=1e-12)


def test_predicted_covariances_follow_the_recursion_and_grow():
    belief = two_step_belief()
    _, covs = belief.predict(8)
    assert covs.shape == (8, 2, 2, 2)
    F, Q = belief.F, belief.Q
    P = belief.state_covariance[1]
    for i in range(8):
        P = F @ P @ F.T + Q
        np.testing.assert_allclose(covs[i, 1], P[:2, :2], atol=1e-12)
    trace = np.trace(covs, axis1=-2, axis2=-1)
    assert np.all(np.diff(trace, axis=0) > 0)
    assert np.all(np.diff(sigma_max(covs), axis=0) > 0)
    assert np.all(sigma_max(covs[0]) > sigma_max(belief.covariance))


def test_predict_leaves_the_filter_state_unchanged():
    belief, twin = two_step_belief(), two_step_belief()
    before = (belief.state.copy(), belief.state_covariance.copy())
    belief.predict(8)
    np.testing.assert_array_equal(belief.state, before[0])
    np.testing.assert_array_equal(belief.state_covariance, before[1])
    belief.update(Z0)
    twin.update(Z0)
    np.testing.assert_array_equal(belief.state, twin.state)
    np.testing.assert_array_equal(belief.state_covariance, twin.state_covariance)


@pytest.mark.parametrize("horizon", [0, -1, 2.5, True])
def test_predict_rejects_bad_horizons(horizon):
    with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
        two_step_belief().predict(horizon)


@pytest.mark.parametrize("shape", [(3, 2), (2,), (2, 3), (2, 2, 1), (4,)])
def test_update_rejects_bad_shapes_and_keeps_its_state(shape):
    belief = two_step_belief()
    state = belief.state.copy()
    with pytest.raises(ValueError, match=rf"\(M, 2\) = \(2, 2\), got \({shape[0]},"):
        belief.update(np.zeros(shape))
    np.testing.assert_array_equal(belief.state, state)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_update_rejects_non_finite_measurements(bad):
    belief = two_step_belief()
    z = Z1.copy()
    z[1, 0] = bad
    with pytest.raises(ValueError, match=re.escape(f"finite, got [{bad}, 4.2] for obstacle 1")):
        belief.update(z)
    fresh = ObstacleBelief.from_scenario(SCENARIO, CV)
    with pytest.raises(ValueError, match="finite"):
        fresh.update(z)
    assert not fresh.initialised


def test_no_measurement_yet_and_reset():
    belief = ObstacleBelief.from_scenario(SCENARIO, CV)
    with pytest.raises(RuntimeError, match="call update"):
        _ = belief.mean
    belief = two_step_belief()
    belief.reset()
    assert not belief.initialised
    with pytest.raises(RuntimeError, match="call update"):
        belief.predict(3)
    belief.update(Z1)  # initialises again from this measurement
    np.testing.assert_array_equal(belief.mean, Z1)
    np.testing.assert_array_equal(belief.velocity, np.zeros((2, 2)))


def test_no_obstacles():
    belief = ObstacleBelief.from_scenario(SCENARIO.replace(n_obstacles=0), CV)
    belief.update(np.empty((0, 2)))
    belief.update(np.empty((0, 2)))
    assert belief.mean.shape == belief.velocity.shape == (0, 2)
    assert belief.covariance.shape == (0, 2, 2)
    means, covs = belief.predict(8)
    assert means.shape == (8, 0, 2)
    assert covs.shape == (8, 0, 2, 2)
    with pytest.raises(ValueError, match=r"\(0, 2\), got \(1, 2\)"):
        belief.update(np.zeros((1, 2)))


def errors_of_a_still_robot(seed: int, steps: int = 30, last: int = 10):
    """Belief and raw errors (steps, M, 2) of robot_0 over the last ``last`` steps."""
    env = riskenv.parallel_env("paper-3r2o")
    obs, _ = env.reset(seed=seed)
    belief = ObstacleBelief.from_scenario(env.scenario, CV)
    belief_err, raw_err = [], []
    for k in range(steps + 1):
        if k:
            obs, *_ = env.step({a: np.zeros(2) for a in env.agents})
        z = env.observation_layout.decode(obs["robot_0"]).obstacle_measurements
        belief.update(z)
        truth = env.simulation.world.obstacle_positions()
        if k > steps - last:
            belief_err.append(belief.mean - truth)
            raw_err.append(z - truth)
    env.close()
    return np.array(belief_err), np.array(raw_err)


def test_belief_beats_the_raw_measurements_on_the_real_env():
    # Fixed seeds make this deterministic; averaging over seeds, obstacles and the last
    # 10 of 30 steps keeps a wall bounce in one run from deciding the outcome.
    runs = [errors_of_a_still_robot(seed) for seed in (7, 8, 9, 10, 11)]
    belief_rms = math.sqrt(np.mean([np.mean(b**2) for b, _ in runs]))
    raw_rms = math.sqrt(np.mean([np.mean(r**2) for _, r in runs]))
    sm = SCENARIO.sigma_meas
    assert raw_rms == pytest.approx(sm, rel=0.2)  # per-axis RMS of z - p is σ_meas
    assert belief_rms < 0.75 * sm
    assert belief_rms < 0.75 * raw_rms
