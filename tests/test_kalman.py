"""The batched Kalman steps against filterpy's KalmanFilter, filter by filter, to 1e-12."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from controllers import kalman
from controllers.belief import constant_velocity_model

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
        x, P = kalman.update(*kalman.predict(x, P, F, Q), z, H, R)
        np.testing.assert_allclose(x, [kf.x[:, 0] for kf in kfs], rtol=0, atol=1e-12)
        np.testing.assert_allclose(P, [kf.P for kf in kfs], rtol=0, atol=1e-12)


def test_the_inputs_are_left_untouched_and_no_filters_work():
    F, Q = constant_velocity_model(0.2, 0.02, 0.1)
    x, P = np.ones((3, 4)), np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    before = x.copy(), P.copy()
    kalman.update(*kalman.predict(x, P, F, Q), np.zeros((3, 2)), H, 0.01 * np.eye(2))
    np.testing.assert_array_equal(x, before[0])
    np.testing.assert_array_equal(P, before[1])
    x0, P0 = kalman.update(np.empty((0, 4)), np.empty((0, 4, 4)), np.empty((0, 2)), H, np.eye(2))
    assert x0.shape == (0, 4) and P0.shape == (0, 4, 4)
