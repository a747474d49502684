"""Reward terms against hand values."""

import numpy as np
import pytest

from riskenv.envs.rewards import RewardWeights, reward_terms


def test_terms_are_weighted_and_per_robot():
    w = RewardWeights(progress=2.0, goal=5.0, collision=-3.0, time=-0.1)
    terms = reward_terms(
        np.array([3.0, 1.0, 2.0]),
        np.array([2.5, 0.05, 2.2]),
        arrived=np.array([False, True, False]),
        collided=np.array([False, False, True]),
        weights=w,
    )
    np.testing.assert_allclose(terms["progress"], [1.0, 1.9, -0.4])
    np.testing.assert_allclose(terms["goal"], [0.0, 5.0, 0.0])
    np.testing.assert_allclose(terms["collision"], [0.0, 0.0, -3.0])
    np.testing.assert_allclose(terms["time"], [-0.1, -0.1, -0.1])
    assert sum(terms.values())[1] == pytest.approx(1.9 + 5.0 - 0.1)


def test_default_weights_are_documented_values():
    assert RewardWeights() == RewardWeights(progress=1.0, goal=10.0, collision=-10.0, time=-0.01)
