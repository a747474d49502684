"""The learned policy's features: hand-computed values, bounds, and the per-robot belief."""

import numpy as np
import pytest

import riskenv
from baselines.ppo.features import (
    FeatureConfig,
    FeatureEncoder,
    closest_approach,
    features,
    goal_frame,
    neighbour_rows,
    to_world,
)
from controllers.belief import BeliefConfig

SC = riskenv.Scenario()  # 10 m × 10 m, R_robot 0.25, R_obs 0.35, v_max 1


def test_the_default_features_have_66_entries_and_a_loose_box():
    config = FeatureConfig()
    assert config.size == 4 + 2 + 4 + 8 * (3 + 4) == 66
    space = config.space()
    assert space.shape == (66,) and space.high[0] == pytest.approx(4.0)


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("nearest_obstacles", -1, "nearest_obstacles must be an integer >= 0, got -1"),
        ("nearest_robots", 1.5, "nearest_robots must be an integer >= 0, got 1.5"),
        ("scale", 0.0, "scale must be a number > 0, got 0.0"),
        ("far", float("nan"), "far must be a number > 0, got nan"),
        ("horizon", -3.0, "horizon must be a number > 0, got -3.0"),
        ("belief", "kalman", "belief must be a BeliefConfig, got 'kalman'"),
    ],
)
def test_a_bad_feature_config_names_the_field(key, value, expected):
    with pytest.raises(ValueError, match=expected):
        FeatureConfig(**{key: value})


def test_a_feature_config_round_trips_through_plain_data():
    config = FeatureConfig(nearest_robots=2, scale=2.0)
    assert FeatureConfig(**config.as_dict()) == config
    assert isinstance(FeatureConfig(**config.as_dict()).belief, BeliefConfig)


def test_the_closest_approach_by_hand():
    rel = np.array([[4.0, 0.0], [2.0, 1.0], [1.0, 0.0], [0.0, 2.0]])
    w = np.array([[-1.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    t, distance = closest_approach(rel, w, horizon=3.0)
    # head-on, reached after the horizon: at 3 s it is 1 m away; passing by 1 m at 2 s;
    # moving away: now; at rest relative to us: now
    np.testing.assert_allclose(t, [3.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(distance, [1.0, 1.0, 1.0, 2.0])


def test_neighbour_rows_sort_by_clearance_and_pad_missing_slots():
    # B at (3, 0) and C at (0, 1.5), touching at 0.5 m: clearances 2.5 and 1.0 → C first.
    # C comes straight at us at 1 m/s: closest approach 0 m (overlap) after 1.5 s of 3;
    # B moves away: its closest approach is now.
    rel = np.array([[3.0, 0.0], [0.0, 1.5]])
    vel = np.array([[0.5, 0.0], [0.0, -1.0]])
    rows = neighbour_rows(rel, vel, np.zeros(2), 0.5, 3, FeatureConfig(), v_max=1.0)
    np.testing.assert_allclose(rows[0], [0.0, 0.5, 0.0, -1.0, 1 / 3, 0.5, -0.5 / 3, 1.0])
    np.testing.assert_allclose(rows[1], [1.0, 0.0, 0.5, 0.0, 2.5 / 3, 0.0, 2.5 / 3, 1.0])
    np.testing.assert_allclose(rows[2], [0.0, 0.0, 0.0, 0.0, 2.0, 1.0, 2.0, 0.0])  # absent


def test_neighbour_rows_keep_only_the_nearest_and_clip_far_positions():
    rel = np.array([[9.0, 0.0], [1.0, 0.0], [0.0, -12.0]])
    rows = neighbour_rows(rel, np.zeros((3, 2)), np.zeros(2), 0.5, 2, FeatureConfig(), 1.0)
    np.testing.assert_allclose(rows[:, 0:2], [[1 / 3, 0.0], [2.0, 0.0]])  # 9/3 clipped to 2
    np.testing.assert_allclose(rows[:, 4], [0.5 / 3, 2.0])  # 8.5/3 clipped to far


def test_the_goal_frame_points_x_at_the_goal():
    np.testing.assert_allclose(goal_frame([2.0, 3.0], [8.0, 3.0]), np.eye(2))
    frame = goal_frame([5.0, 5.0], [5.0, 8.0])  # goal straight up: world y is frame x
    np.testing.assert_allclose(frame @ [0.0, 1.0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(frame @ [1.0, 0.0], [0.0, -1.0], atol=1e-12)  # right: −y
    np.testing.assert_array_equal(goal_frame([1.0, 1.0], [1.0, 1.0]), np.eye(2))


def test_a_goal_frame_command_turns_back_into_world_axes_and_is_clipped():
    up = goal_frame([5.0, 5.0], [5.0, 8.0])
    np.testing.assert_allclose(to_world([1.0, 0.0], up, 1.0), [0.0, 1.0], atol=1e-7)
    diagonal = goal_frame([0.0, 0.0], [1.0, 1.0])
    # (1, 1) in a frame turned 45°: world (0, √2), clipped to the box ±1
    np.testing.assert_allclose(to_world([1.0, 1.0], diagonal, 1.0), [0.0, 1.0], atol=1e-7)
    assert to_world(np.zeros((3, 2)), up, 1.0).shape == (3, 2)


def test_features_of_one_robot_by_hand():
    # Robot at (2, 3) moving (0.5, 0), goal (8, 3) (goal frame = world axes); one
    # obstacle believed at (2, 5), one other robot at (4, 3) at rest.
    out = features(
        np.array([2.0, 3.0]), np.array([0.5, 0.0]), np.array([8.0, 3.0]),
        np.array([[2.0, 5.0]]), np.array([[0.0, -0.2]]),
        np.array([[4.0, 3.0]]), np.zeros((1, 2)), SC, FeatureConfig(),
    )  # fmt: skip
    assert out.dtype == np.float32 and out.shape == (66,)
    np.testing.assert_allclose(out[0:4], [2.0, 1.0, 1.0, 0.0])  # 6 m /3, min(6, 1), u = x
    np.testing.assert_allclose(out[4:6], [0.5, 0.0])
    # wall clearances 1.75, 7.75, 2.75, 6.75, clipped to 2 m, over 2 m
    np.testing.assert_allclose(out[6:10], [0.875, 1.0, 1.0, 1.0])
    # obstacle 2 m up, clearance 2 − 0.6 = 1.4 m; relative velocity w = (−0.5, −0.2):
    # t* = 0.4 / 0.29 = 1.3793 s, centre distance then ‖(−0.6897, 1.7241)‖ = 1.8570 m
    obstacle = out[10:18]
    expected = [0.0, 2 / 3, 0.0, -0.2, 1.4 / 3, 1.37931 / 3, (1.856953 - 0.6) / 3, 1.0]
    np.testing.assert_allclose(obstacle, expected, rtol=1e-5)
    np.testing.assert_allclose(out[18:34], np.tile([0, 0, 0, 0, 2.0, 1.0, 2.0, 0], 2))
    # robot 2 m ahead at rest, clearance 1.5 m; we close at 0.5 m/s: after the 3 s
    # horizon it is 0.5 m away, just touching (clearance 0)
    robot = out[34:42]
    np.testing.assert_allclose(robot, [2 / 3, 0.0, 0.0, 0.0, 0.5, 1.0, 0.0, 1.0], atol=1e-6)


def test_features_are_turned_into_the_goal_frame():
    # Goal straight up from (5, 5): an obstacle 1 m to the world's right is to the
    # frame's right (−y), a velocity up is forward (+x); walls stay in world axes.
    out = features(
        np.array([5.0, 5.0]), np.array([0.0, 0.5]), np.array([5.0, 8.0]),
        np.array([[6.0, 5.0]]), np.array([[-0.3, 0.0]]),
        np.zeros((0, 2)), np.zeros((0, 2)), SC, FeatureConfig(),
    )  # fmt: skip
    np.testing.assert_allclose(out[0:4], [1.0, 1.0, 0.0, 1.0], atol=1e-7)
    np.testing.assert_allclose(out[4:6], [0.5, 0.0], atol=1e-7)
    np.testing.assert_allclose(out[6:10], [1.0, 1.0, 1.0, 1.0])
    # own (0.5, 0), obstacle (0, 0.3) in the frame: w = (−0.5, 0.3), t* = 0.3 / 0.34 s
    expected = [0.0, -1 / 3, 0.0, 0.3, 0.4 / 3, 0.882353 / 3, (0.857493 - 0.6) / 3, 1.0]
    np.testing.assert_allclose(out[10:18], expected, atol=1e-6)


def test_a_robot_on_its_goal_reads_zero_distance_in_the_world_frame():
    at = np.array([5.0, 5.0])
    out = features(at, np.zeros(2), at, np.zeros((0, 2)), np.zeros((0, 2)),
                   np.zeros((0, 2)), np.zeros((0, 2)), SC, FeatureConfig())  # fmt: skip
    np.testing.assert_array_equal(out[0:2], 0.0)
    np.testing.assert_array_equal(out[2:4], [1.0, 0.0])  # the world's frame


def test_the_encoder_keeps_one_belief_per_robot_and_stays_in_its_box(preset):
    env = riskenv.parallel_env(preset, max_steps=15)
    encoder = FeatureEncoder(env.scenario)
    obs, _ = env.reset(seed=3)
    encoder.reset()
    space = encoder.config.space()
    while env.agents:
        rows = encoder.encode_all(obs)
        assert rows.shape == (len(obs), 66) and all(space.contains(r) for r in rows)
        obs, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert len(encoder._beliefs) == (env.scenario.n_robots if env.scenario.n_obstacles else 0)


def test_the_encoder_is_reproducible_and_forgets_on_reset():
    env = riskenv.parallel_env("paper-3r2o", max_steps=5)

    def episode(encoder):
        obs, _ = env.reset(seed=11)
        encoder.reset()
        rows = []
        while env.agents:
            rows.append(encoder.encode_all(obs))
            obs, *_ = env.step({a: np.full(2, 0.3, np.float32) for a in env.agents})
        return np.stack(rows)

    encoder = FeatureEncoder(env.scenario)
    first = episode(encoder)
    np.testing.assert_array_equal(first, episode(encoder))  # reset forgot the beliefs
    np.testing.assert_array_equal(first, episode(FeatureEncoder(env.scenario)))


def test_a_command_needs_the_robots_features_first():
    encoder = FeatureEncoder(riskenv.scenarios.get("paper-3r2o"))
    with pytest.raises(RuntimeError, match="encode robot 1's observation before its command"):
        encoder.command(1, np.zeros(2))
