"""The observation vector: documented layout, decoder, bounds, no ground truth."""

import numpy as np
import pytest

import riskenv
from riskenv.envs.observation import ObservationLayout


def test_layout_encodes_the_documented_offsets():
    layout = ObservationLayout(3, 2)
    assert layout.size == 6 + 2 * 2 + 4 * 2
    pos = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    vel = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    goal = np.array([[9.0, 9.5], [8.0, 8.5], [7.0, 7.5]])
    z = np.arange(12, dtype=float).reshape(3, 2, 2)
    vectors = layout.encode(pos, vel, goal, z)
    assert vectors.dtype == np.float32 and vectors.shape == (3, 18)
    np.testing.assert_allclose(
        vectors[1],
        [3, 4, 0.3, 0.4, 8, 8.5, 4, 5, 6, 7, 1, 2, 0.1, 0.2, 5, 6, 0.5, 0.6],
        rtol=1e-6,
    )
    seen = layout.decode(vectors[1])
    np.testing.assert_allclose(seen.obstacle_measurements, z[1])
    np.testing.assert_allclose(seen.other_positions, pos[[0, 2]])
    np.testing.assert_allclose(seen.other_velocities, vel[[0, 2]], rtol=1e-6)
    batch = layout.decode(vectors)
    assert batch.other_positions.shape == (3, 2, 2) and batch.goal.shape == (3, 2)


def test_decode_rejects_a_vector_of_the_wrong_length():
    with pytest.raises(
        ValueError, match=r"length 18 for 3 robots and 2 obstacles, got shape \(17,\)"
    ):
        ObservationLayout(3, 2).decode(np.zeros(17))


def test_single_robot_without_obstacles():
    layout = ObservationLayout(1, 0, (4.0, 4.0), 1.0, 1.0)
    vec = layout.encode(
        np.ones((1, 2)), np.zeros((1, 2)), np.full((1, 2), 3.0), np.zeros((1, 0, 2))
    )
    assert vec.shape == (1, 6)
    assert layout.decode(vec[0]).other_positions.shape == (0, 2)
    assert layout.space().contains(vec[0])


def test_env_observations_are_in_the_space_and_hold_no_obstacle_truth():
    env = riskenv.parallel_env("paper-5r4o")
    obs, infos = env.reset(seed=0)
    truth = env.simulation.world.obstacle_positions()
    for i, agent in enumerate(env.agents):
        assert env.observation_space(agent).contains(obs[agent])
        seen = env.observation_layout.decode(obs[agent])
        np.testing.assert_allclose(
            seen.position, env.simulation.world.robot_positions()[i], atol=1e-5
        )
        error = np.linalg.norm(seen.obstacle_measurements - truth, axis=1)
        assert np.all(error > 1e-3)  # noisy, never the true positions
        assert set(infos[agent]) == {"distance_to_goal"}
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    keys = {"cost", "reward_terms", "distance_to_goal", "collisions", "action_clipped"}
    assert all(set(info) == keys for info in infos.values())


def test_bounds_follow_the_scenario():
    env = riskenv.parallel_env("paper-3r2o")
    low, high = env.observation_layout.bounds
    seen_low, seen_high = env.observation_layout.decode(low), env.observation_layout.decode(high)
    np.testing.assert_array_equal(seen_high.position, [10.0, 10.0])
    np.testing.assert_array_equal(
        seen_low.obstacle_measurements, np.full((2, 2), -2.5)
    )  # 10 σ_meas
    assert seen_high.velocity[0] == pytest.approx(2 * env.scenario.max_relative_speed)
