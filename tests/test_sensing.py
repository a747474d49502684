"""Sensing: unbiased Gaussian measurements with σ_meas = 0.25 m, independent per robot."""

import numpy as np

import riskenv
from riskenv.sim.sensing import measure


def test_measure_adds_independent_gaussian_noise():
    rng = np.random.default_rng(0)
    truth = np.array([[1.0, 2.0], [3.0, 4.0]])
    z = np.stack([measure(truth, 3, 0.25, rng) for _ in range(20_000)])  # (T, n, m, 2)
    err = z - truth
    assert z.shape == (20_000, 3, 2, 2)
    # 120k samples: standard error of the mean 7e-4, of the std 5e-4.
    assert abs(err.mean()) < 0.004
    assert abs(err.std() - 0.25) < 0.003
    corr = np.corrcoef(err[:, 0, 0, 0], err[:, 1, 0, 0])[0, 1]
    assert abs(corr) < 0.03  # two robots' errors on one obstacle are independent
    np.testing.assert_array_equal(measure(truth, 2, 0.0, rng), np.stack([truth, truth]))


def test_env_measurements_have_the_scenarios_noise():
    env = riskenv.parallel_env("paper-3r2o", max_steps=400)
    errors = []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            truth = env.simulation.world.obstacle_positions()
            for _agent, vector in obs.items():
                z = env.observation_layout.decode(vector).obstacle_measurements
                errors.append(z - truth)
            obs, *_ = env.step({a: np.zeros(2) for a in env.agents})
    err = np.concatenate(errors).ravel()  # 3 seeds x 400 steps x 3 robots x 2 obstacles x 2 axes
    assert err.size == 3 * 400 * 3 * 2 * 2
    # 14,400 samples: standard error of the mean 0.002, of the std 0.0015; allow ~5 of them.
    assert abs(err.mean()) < 0.01
    assert abs(err.std() - 0.25) < 0.0075
