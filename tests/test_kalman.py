"""The batched belief steps against their references to 1e-12: filterpy's KalmanFilter
filter by filter, the numpy reflected step, and the whole belief on the real env."""

import re

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

import riskenv
from controllers import kalman, motion
from controllers.belief import KALMANS, MODELS, BeliefConfig, ObstacleBelief
from controllers.motion import constant_velocity_model

H = np.hstack([np.eye(2), np.zeros((2, 2))])


def filters(rng, m, F, Q, R):
    """m filterpy filters with random states and random SPD covariances."""
    out = []
    for _ in range(m):
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.F, kf.H, kf.Q, kf.R = F.copy(), H.copy(), Q.copy(), R.copy()
        kf.x = rng.uniform(-5.0, 5.0, (4, 1))
        a = rng.normal(size=(4, 4))
        kf.P = a @ a.T + 0.1 * np.eye(4)
        out.append(kf)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_twenty_steps_of_predict_and_update_equal_filterpys(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 12))
    F, Q = constant_velocity_model(0.2, 0.02, float(rng.uniform(0.0, 0.3)))
    R = float(rng.uniform(0.01, 0.2)) ** 2 * np.eye(2)
    kfs = filters(rng, m, F, Q, R)
    x = np.array([kf.x[:, 0] for kf in kfs])
    P = np.array([kf.P for kf in kfs])
    for _ in range(20):
        z = rng.uniform(-5.0, 5.0, (m, 2))
        for kf, zj in zip(kfs, z, strict=True):
            kf.predict()
            kf.update(zj.reshape(2, 1))
        x, P, nis = kalman.update(*kalman.predict(x, P, F, Q), z, H, R)
        np.testing.assert_allclose(x, [kf.x[:, 0] for kf in kfs], rtol=0, atol=1e-12)
        np.testing.assert_allclose(P, [kf.P for kf in kfs], rtol=0, atol=1e-12)
        np.testing.assert_allclose(nis, [kf.mahalanobis**2 for kf in kfs], rtol=1e-12)


def test_the_inputs_are_left_untouched_and_no_filters_work():
    F, Q = constant_velocity_model(0.2, 0.02, 0.1)
    x, P = np.ones((3, 4)), np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    before = x.copy(), P.copy()
    kalman.update(*kalman.predict(x, P, F, Q), np.zeros((3, 2)), H, 0.01 * np.eye(2))
    np.testing.assert_array_equal(x, before[0])
    np.testing.assert_array_equal(P, before[1])
    x0, P0, _ = kalman.update(np.empty((0, 4)), np.empty((0, 4, 4)), np.empty((0, 2)), H, np.eye(2))
    assert x0.shape == (0, 4) and P0.shape == (0, 4, 4)


def test_the_compiled_reflected_step_equals_the_numpy_reference():
    rng = np.random.default_rng(3)
    m = 200  # near and far from the walls, still and fast, a speed above the cap too
    x = np.column_stack([rng.uniform(0.0, 10.0, (m, 2)), rng.uniform(-1.0, 1.0, (m, 2))])
    a = rng.normal(size=(m, 4, 4))
    P = 0.02 * a @ np.swapaxes(a, 1, 2) + 1e-4 * np.eye(4)
    q_vel = rng.uniform(0.0, 0.3, m)
    args = {"dt": 0.2, "q_pos": 0.02, "workspace": np.array([10.0, 8.0]), "radius": 0.35}
    for q, cap in ((q_vel, 0.6), (0.1, 5.0)):
        want = motion.reflected_step(x, P, q_vel=q, max_speed=cap, **args)
        got = kalman.reflected_step(x, P, q_vel=q, max_speed=cap, **args)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12)
    assert kalman.reflected_step(x[:0], P[:0], q_vel=0.1, max_speed=0.6, **args)[0].shape == (0, 4)


@pytest.mark.parametrize("model", MODELS)
def test_the_batched_belief_equals_the_filterpy_belief_on_the_real_env(model):
    env = riskenv.parallel_env("paper-5r4o", max_steps=120)
    obs, _ = env.reset(seed=11)
    layout = env.unwrapped.observation_layout
    beliefs = {
        kind: ObstacleBelief.from_scenario(
            env.unwrapped.scenario, BeliefConfig(model=model, kalman=kind)
        )
        for kind in KALMANS
    }
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        z = layout.decode(obs["robot_0"]).obstacle_measurements
        if steps % 17 == 16:  # a jump the model does not expect: a manoeuvre
            z = z + rng.normal(0.0, 0.5, z.shape)
        for belief in beliefs.values():
            belief.update(z)
        batched, reference = beliefs["batched"], beliefs["filterpy"]
        np.testing.assert_allclose(batched.state, reference.state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            batched.state_covariance, reference.state_covariance, rtol=0, atol=1e-12
        )
        for got, want in zip(batched.predict(8), reference.predict(8), strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        obs, *_ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
        steps += 1
        if "robot_0" not in env.agents:
            break
    assert steps > 40
    assert batched.manoeuvres == reference.manoeuvres
    assert model == "cv" or reference.manoeuvres > 0


def test_an_unknown_kalman_engine_is_named():
    with pytest.raises(ValueError, match=re.escape("BeliefConfig kalman must be one of")):
        BeliefConfig(kalman="ukf")
    with pytest.raises(
        ValueError, match=re.escape("kalman must be one of ('batched', 'filterpy'), got 'ukf'")
    ):
        ObstacleBelief(1, dt=0.2, sigma_meas=0.1, position_noise=0, velocity_noise=0,
                       initial_speed_std=0.5, kalman="ukf")  # fmt: skip


def test_update_takes_positions_only_and_says_so():
    with pytest.raises(
        ValueError,
        match=re.escape("update takes z (M, 2), H (2, n), R (2, 2) or (M, 2, 2), got (3, 3)"),
    ):
        kalman.update(np.zeros((3, 4)), np.zeros((3, 4, 4)), np.zeros((3, 3)), H, np.eye(2))
