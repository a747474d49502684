"""The training-only proximity term against hand-computed values, and in the VecEnv."""

import numpy as np
import pytest

import riskenv
from baselines.ppo.features import FeatureConfig, features
from baselines.ppo.shaping import Shaping, proximity_penalty
from baselines.ppo.vec_env import RobotSlotsVecEnv

SC = riskenv.Scenario()
LIGHT = Shaping(weight=1.0, obstacle_margin=0.5, robot_margin=0.2)


def row_of(obstacles=(), robots=()):
    """Features of a robot at (5, 5), goal (9, 5), with neighbours at the given centres."""
    obstacles = np.array(obstacles, float).reshape(-1, 2)
    robots = np.array(robots, float).reshape(-1, 2)
    return features(np.array([5.0, 5.0]), np.zeros(2), np.array([9.0, 5.0]),
                    obstacles, np.zeros_like(obstacles), robots, np.zeros_like(robots),
                    SC, FeatureConfig())  # fmt: skip


def test_nothing_near_costs_nothing():
    assert proximity_penalty(row_of([(8.0, 8.0)], [(1.0, 1.0)]), FeatureConfig(), LIGHT) == 0.0


def test_the_penalty_grows_linearly_inside_each_margin():
    # obstacle centre 0.85 m away: clearance 0.85 − 0.6 = 0.25 m, half of the 0.5 m margin;
    # robot centre 0.6 m away: clearance 0.6 − 0.5 = 0.1 m, half of the 0.2 m margin.
    row = row_of([(5.85, 5.0)], [(5.0, 5.6)])
    assert proximity_penalty(row, FeatureConfig(), LIGHT) == pytest.approx(-1.0, abs=1e-6)
    heavy = Shaping(weight=3.0, obstacle_margin=1.0, robot_margin=0.2)
    # 3 · (0.75 + 0.5)
    assert proximity_penalty(row, FeatureConfig(), heavy) == pytest.approx(-3.75, abs=1e-5)
    assert proximity_penalty(row, FeatureConfig(), Shaping(weight=0.0)) == 0.0


def test_touching_counts_one_weight_per_neighbour():
    row = row_of([(5.6, 5.0), (4.4, 5.0)])  # two obstacles at contact
    assert proximity_penalty(row, FeatureConfig(), Shaping(weight=2.0)) == pytest.approx(-4.0)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("weight", -1.0, "weight must be a number >= 0, got -1.0"),
     ("obstacle_margin", 0.0, "obstacle_margin must be a number > 0, got 0.0")],
)  # fmt: skip
def test_bad_shaping_is_named(field, value, message):
    with pytest.raises(ValueError, match=message):
        Shaping(**{field: value})


def test_the_vec_env_adds_the_term_to_the_environments_reward():
    sc = riskenv.scenarios.get("paper-5r4o")
    plain, shaped = RobotSlotsVecEnv([sc]), RobotSlotsVecEnv([sc], shaping=Shaping(weight=5.0))
    for venv in (plain, shaped):
        venv.seed(4)
        venv.reset()
    ahead = np.tile(np.array([0.5, 0.0], np.float32), (5, 1))  # toward the goals
    penalised = 0
    for _ in range(60):
        obs, r_plain, *_ = plain.step(ahead)
        _, r_shaped, *_ = shaped.step(ahead)
        expected = [proximity_penalty(o, plain.config, shaped.shaping) for o in obs]
        np.testing.assert_allclose(r_shaped - r_plain, expected, atol=1e-5)
        penalised += sum(e < 0 for e in expected)
    assert penalised > 0  # the lanes cross each other and the obstacles' paths
