"""The shield's obstacle look-ahead (controllers/obstacle_check.py and its use in the shield)."""

import math

import numpy as np
import pytest
from conftest import fixed_env

from controllers.obstacle_check import (
    ObstacleCheckConfig,
    escape_commands,
    held_path,
    path_clearance,
)
from controllers.shield import CommandShield

LOWER, UPPER = np.full(2, 0.27), np.full(2, 9.73)


def test_the_held_path_slides_along_the_wall_box():
    path = held_path(np.array([9.5, 5.0]), np.array([1.0, -0.5]), 0.2, 3, LOWER, UPPER)
    # x: 9.7, 9.73 (clipped), 9.73; y: 4.9, 4.8, 4.7
    assert np.allclose(path, [[9.7, 4.9], [9.73, 4.8], [9.73, 4.7]])


def test_path_clearance_is_the_nearest_predicted_mean_minus_the_distance():
    path = np.array([[0.0, 0.0], [1.0, 0.0]])
    means = np.array(
        [[[3.0, 4.0], [np.nan, np.nan]], [[1.0, 2.0], [np.nan, np.nan]]]
    )  # k = 1: 5 m away; k = 2: 2 m away; obstacle 1 untracked (NaN) is skipped
    assert path_clearance(path, means, 0.7) == pytest.approx(2.0 - 0.7)
    assert path_clearance(path, np.full((2, 1, 2), np.nan), 0.7) == math.inf


def test_escape_commands_are_evenly_spaced_headings_at_full_and_half_speed():
    e = escape_commands(1.0, 4)
    assert np.allclose(
        e, [[1, 0], [0, 1], [-1, 0], [0, -1], [0.5, 0], [0, 0.5], [-0.5, 0], [0, -0.5]]
    )


def _rammed(shield):
    """A robot told to stand still at (5, 5) while an obstacle comes at it along +x at
    0.5 m/s; returns the episode's metrics and the shield's events."""
    env = fixed_env(
        [(5.0, 5.0)], [(5.0, 9.0)], obstacles=[(2.5, 5.0)], velocities=[(0.5, 0.0)],
        sigma_meas=0.02, max_steps=40,
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    shield.reset(env)
    while env.agents:
        out = shield.filter(obs, {"robot_0": np.zeros(2, np.float32)})
        obs, *_ = env.step(out)
    return env.episode_metrics(), shield.events


def test_the_look_ahead_steers_a_standing_robot_off_an_obstacle_that_the_team_check_lets_hit_it():
    bare, events = _rammed(CommandShield(obstacles=ObstacleCheckConfig(enabled=False)))
    assert events == [] and bare.collisions_obstacle > 0  # stopping passes the team check
    shielded, events = _rammed(CommandShield())
    assert shielded.collisions_obstacle == 0
    assert events and {name for *_, name in events} == {"escape"}
    # the obstacle starts 2.5 m away and closes 0.1 m per cycle; a standing robot fails
    # once the mean 4 steps on (0.4 m nearer) is within 0.7 m (R_robot + R_obs + 0.1):
    # at 1.1 m (cycle 14, on the edge) or 1.0 m (cycle 15), not before
    assert events[0][0] in (14, 15)


def test_bad_look_ahead_settings_are_refused_with_the_value():
    with pytest.raises(
        ValueError, match=r"^shield obstacles horizon must be an integer >= 1, got 0$"
    ):
        ObstacleCheckConfig(horizon=0)
    with pytest.raises(
        ValueError, match=r"^shield obstacles margin must be a number >= 0, got -0.1$"
    ):
        ObstacleCheckConfig(margin=-0.1)
    with pytest.raises(
        ValueError, match=r"^shield obstacles enabled must be True or False, got 1$"
    ):
        ObstacleCheckConfig(enabled=1)
    with pytest.raises(ValueError, match=r"^shield obstacles belief: unknown field\(s\) 'x'"):
        ObstacleCheckConfig(belief={"x": 1})
    with pytest.raises(
        ValueError, match=r"^shield obstacles must be an ObstacleCheckConfig, got 2$"
    ):
        CommandShield(obstacles=2)


def test_ppo_takes_a_belief_for_the_shields_look_ahead_and_refuses_one_it_would_not_use():
    from controllers.belief import BeliefConfig
    from riskenv.envs import registry

    pushed = registry.make("ppo", shield=True, shield_belief={"contacts": "push"})
    assert pushed._shield.obstacles.belief == BeliefConfig(contacts="push")
    assert pushed._shield.obstacles.belief.contact_spread is None
    default = registry.make("ppo", shield=True)._shield.obstacles.belief
    assert default == BeliefConfig() and default.contacts == "spread"
    for shield, look in ((False, True), (True, False)):
        with pytest.raises(
            ValueError,
            match=rf"^shield_belief is the belief of the shield's obstacle look-ahead, so it "
            rf"needs shield=True and shield_obstacles=True; got shield={shield}, "
            rf"shield_obstacles={look}$",
        ):
            registry.make("ppo", shield=shield, shield_obstacles=look, shield_belief={})
    with pytest.raises(
        ValueError, match=r"^ppo shield_belief: the shield belief: unknown field\(s\) 'push'"
    ):
        registry.make("ppo", shield=True, shield_belief={"push": True})
    # recorded as it runs (policies.json): the look-ahead's belief resolved
    assert pushed.config.shield_belief == BeliefConfig(contacts="push")
    assert registry.make("ppo").config.shield_belief is None
    assert registry.make("ppo", shield=True, shield_obstacles=False).config.shield_belief is None


def test_ppo_and_the_shielded_policy_take_the_look_ahead_settings_and_refuse_bad_ones():
    from controllers.shield import ShieldedPolicy
    from riskenv.envs import registry

    hard = registry.make("ppo", shield=True, shield_obstacles=False)
    assert hard._shield.obstacles.enabled is False
    assert registry.make("ppo", shield=True)._shield.obstacles == ObstacleCheckConfig()
    with pytest.raises(ValueError, match=r"^shield_obstacles must be True or False, got 'no'$"):
        registry.make("ppo", shield=True, shield_obstacles="no")
    assert ShieldedPolicy("rvo", obstacles={"horizon": 6}).shield.obstacles.horizon == 6
    with pytest.raises(ValueError, match=r"^shield obstacles: unknown field\(s\) 'steps'"):
        ShieldedPolicy("rvo", obstacles={"steps": 6})
    with pytest.raises(
        ValueError, match=r"^shield obstacles horizon must be an integer >= 1, got 0$"
    ):
        ShieldedPolicy("rvo", obstacles={"horizon": 0})


def test_with_the_look_ahead_a_failing_command_becomes_the_nearest_candidate_that_passes():
    from controllers.safety import TeamCheck

    env = fixed_env([(2.0, 5.0), (2.6, 5.15)], [(8.0, 5.0), (8.0, 2.0)])
    obs, _ = env.reset(seed=0)
    toward = np.array([1.0, 0.0], np.float32)  # into robot 1: fails the hard check
    still = np.zeros(2, np.float32)
    hard = CommandShield(obstacles=ObstacleCheckConfig(enabled=False))
    hard.reset(env)
    out_hard = hard.filter(obs, {"robot_0": toward, "robot_1": still})["robot_0"]
    full = CommandShield()  # no obstacles here: every candidate keeps clear of them
    full.reset(env)
    out_full = full.filter(obs, {"robot_0": toward, "robot_1": still})["robot_0"]
    # an independent check from the same start (robot 1 stops: its stop path)
    check = TeamCheck(
        np.array([(2.0, 5.0), (2.6, 5.15)]), np.zeros((2, 2)), dt=0.2, substeps=8,
        distance=0.53, lower=np.full(2, 0.27), upper=np.full(2, 9.73),
    )  # fmt: skip
    scaled = [s * toward for s in (0.75, 0.5, 0.25)]
    candidates = [*scaled, np.zeros(2), *escape_commands(1.0, 16)]
    passing = [c for c in candidates if check.safe(0, c.astype(np.float32).astype(float))]
    nearest = min(passing, key=lambda c: float(np.sum((c - toward) ** 2)))
    np.testing.assert_allclose(out_full, nearest, atol=1e-6)
    first_scaled = next(c for c in [*scaled, np.zeros(2)] if check.safe(0, c))
    np.testing.assert_allclose(out_hard, first_scaled, atol=1e-6)
    assert hard.events == [(0, 0, "scaled")] and full.events == [(0, 0, "escape")]
