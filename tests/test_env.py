"""The environment's behaviour: parking, episode end, rewards, costs, bad input."""

import warnings

import numpy as np
import pytest
from conftest import fixed_env

import riskenv
from riskenv.envs.rewards import TERMS

ZERO = np.zeros(2, dtype=np.float32)


def still(env):
    return {a: ZERO for a in env.agents}


def test_robot_at_goal_is_terminated_removed_and_parked_and_still_blocks():
    # robot_0 parks 0.4 m ahead (two steps); robot_1 then drives straight through that spot.
    env = fixed_env([(2.0, 5.0), (1.0, 5.0)], [(2.4, 5.0), (8.0, 5.0)])
    env.reset(seed=0)
    ahead = {"robot_0": np.array([1.0, 0.0]), "robot_1": np.array([1.0, 0.0])}
    _, _, terms, _, _ = env.step(ahead)
    assert not terms["robot_0"]
    obs, _, terms, _, infos = env.step(ahead)
    assert terms == {"robot_0": True, "robot_1": False}
    just_parked = env.observation_layout.decode(obs["robot_1"])
    np.testing.assert_array_equal(just_parked.other_velocities[0], [0.0, 0.0])  # still now
    assert infos["robot_0"]["reward_terms"]["goal"] == env.reward_weights.goal
    assert env.agents == ["robot_1"]
    parked = env.simulation.world.robot_positions()[0].copy()
    for _ in range(30):
        obs, *_ = env.step({"robot_1": np.array([1.0, 0.0])})
        p0, p1 = env.simulation.world.robot_positions()
        np.testing.assert_array_equal(p0, parked)
        assert p0[0] - p1[0] > 0.5 - 0.05
    seen = env.observation_layout.decode(obs["robot_1"])
    np.testing.assert_allclose(seen.other_positions[0], parked, atol=1e-5)
    np.testing.assert_array_equal(seen.other_velocities[0], [0.0, 0.0])
    assert any(e.pair == ("robot_0", "robot_1") for e in env.collision_events)


def test_truncation_at_max_steps_then_empty_steps():
    env = riskenv.parallel_env("paper-3r2o", max_steps=5)
    env.reset(seed=1)
    for k in range(5):
        _obs, _rewards, terms, truncs, _infos = env.step(still(env))
        assert all(truncs.values()) is (k == 4)
    assert env.agents == []
    assert not any(terms.values())
    assert env.step({}) == ({}, {}, {}, {}, {})
    assert env.step({"robot_0": ZERO}) == ({}, {}, {}, {}, {})  # finished: ignored
    with pytest.raises(ValueError, match="unknown agent 'robot_5'"):
        env.step({"robot_5": ZERO})


def test_max_cycles_is_an_alias_of_max_steps():
    assert riskenv.parallel_env(max_cycles=7).scenario.max_steps == 7
    with pytest.raises(ValueError, match="not both"):
        riskenv.parallel_env(max_cycles=7, max_steps=8)


def test_reward_is_the_sum_of_its_documented_terms():
    env = fixed_env([(2.0, 2.0)], [(6.0, 2.0)])
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step({"robot_0": np.array([1.0, 0.0])})
    terms = infos["robot_0"]["reward_terms"]
    w = env.reward_weights
    assert terms["progress"] == pytest.approx(w.progress * 0.2)
    assert terms["time"] == w.time
    assert terms["goal"] == terms["collision"] == 0.0
    assert rewards["robot_0"] == sum(terms.values())  # the same double, summed in order
    assert tuple(terms) == TERMS
    assert infos["robot_0"]["distance_to_goal"] == pytest.approx(3.8)


def test_cost_is_one_on_collision_steps_only():
    env = fixed_env([(2.0, 5.0), (2.7, 5.0)], [(2.0, 8.0), (2.7, 8.0)])
    env.reset(seed=0)
    _, _, _, _, infos = env.step(still(env))
    assert [infos[a]["cost"] for a in env.agents] == [0.0, 0.0]
    push = {"robot_0": np.array([1.0, 0.0]), "robot_1": np.array([-1.0, 0.0])}
    _, _rewards, _, _, infos = env.step(push)
    assert [infos[a]["cost"] for a in infos] == [1.0, 1.0]
    assert [infos[a]["collisions"] for a in infos] == [1, 1]
    assert infos["robot_0"]["reward_terms"]["collision"] == env.reward_weights.collision
    assert env.episode_metrics().collisions_robot == 1


def test_actions_outside_the_box_are_clipped_and_flagged():
    env = fixed_env([(5.0, 5.0)], [(9.0, 9.0)])
    obs, _ = env.reset(seed=0)
    before = env.observation_layout.decode(obs["robot_0"]).position.copy()
    obs, _, _, _, infos = env.step({"robot_0": np.array([5.0, -3.0])})
    after = env.observation_layout.decode(obs["robot_0"])
    np.testing.assert_allclose(after.position - before, [0.2, -0.2], atol=1e-5)
    np.testing.assert_allclose(after.velocity, [1.0, -1.0], atol=1e-4)
    assert infos["robot_0"]["action_clipped"] is True


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        ({"robot_0": [np.nan, 0.0], "robot_1": [0, 0], "robot_2": [0, 0]}, r"robot_0.*nan"),
        ({"robot_0": [0, 0], "robot_1": [np.inf, 0.0], "robot_2": [0, 0]}, r"robot_1.*inf"),
        (
            {"robot_0": [0, 0, 0], "robot_1": [0, 0], "robot_2": [0, 0]},
            r"robot_0.*shape \(2,\).*\(3,\)",
        ),
        ({"robot_0": "fast", "robot_1": [0, 0], "robot_2": [0, 0]}, r"robot_0.*'fast'"),
        ({"robot_0": [0, 0], "robot_1": [0, 0], "robot_9": [0, 0]}, r"unknown agent 'robot_9'"),
        ({"robot_0": [0, 0], "robot_1": [0, 0]}, r"no action for robot_2"),
        ([[0, 0]] * 3, r"actions must be a dict"),
    ],
)
def test_bad_actions_raise_clear_errors(actions, message):
    env = riskenv.parallel_env("paper-3r2o")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(actions)


def test_actions_for_finished_agents_are_ignored():
    env = fixed_env([(2.0, 2.0), (5.0, 5.0)], [(2.05, 2.0), (8.0, 8.0)])
    env.reset(seed=0)
    env.step(still(env))
    assert env.agents == ["robot_1"]
    parked = env.simulation.world.robot_positions()[0].copy()
    _, rewards, *_ = env.step({"robot_0": np.array([1.0, 0.0]), "robot_1": ZERO})
    assert list(rewards) == ["robot_1"]
    np.testing.assert_array_equal(env.simulation.world.robot_positions()[0], parked)


def test_unknown_names_and_options_are_reported():
    with pytest.raises(
        ValueError, match=r"unknown scenario 'paper-9r9o'; known scenarios: .*paper-3r2o"
    ):
        riskenv.parallel_env("paper-9r9o")
    with pytest.raises(
        ValueError,
        match=r"unknown parallel_env\(\) option\(s\) 'n_robot'; render_mode, reward_weights and the Scenario fields: name, n_robots",
    ):
        riskenv.parallel_env(n_robot=4)
    with pytest.raises(ValueError, match="render_mode must be one of"):
        riskenv.parallel_env(render_mode="ascii")
    with pytest.raises(ValueError, match="unknown agent 'robot_7'"):
        riskenv.parallel_env().action_space("robot_7")
    with pytest.raises(RuntimeError, match="reset"):
        riskenv.parallel_env().step({})
    env = riskenv.parallel_env()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0, options={"speed": 2})
    assert any("ignores unknown options ['speed']" in str(w.message) for w in caught)


def test_overrides_reach_the_scenario():
    env = riskenv.parallel_env("paper-5r4o", sigma_meas=0.1, max_steps=50)
    assert (env.scenario.sigma_meas, env.scenario.max_steps, env.scenario.n_robots) == (0.1, 50, 5)
    assert env.possible_agents == [f"robot_{i}" for i in range(5)]


def test_reset_accepts_a_layout_for_one_episode():
    env = riskenv.parallel_env("paper-3r2o")
    layout = riskenv.Layout(
        np.array([[1.0, 1.0], [1.0, 3.0], [1.0, 5.0]]),
        np.array([[9.0, 1.0], [9.0, 3.0], [9.0, 5.0]]),
        np.array([[5.0, 8.0], [7.0, 8.0]]),
        np.zeros((2, 2)),
    )
    obs, _ = env.reset(seed=0, options={"layout": layout})
    np.testing.assert_allclose(env.observation_layout.decode(obs["robot_2"]).goal, [9.0, 5.0])
    bad = riskenv.Layout(
        layout.starts[[0, 0, 1]],
        layout.goals,
        layout.obstacle_positions,
        layout.obstacle_velocities,
    )
    with pytest.raises(riskenv.PlacementError, match="overlap"):
        env.reset(seed=0, options={"layout": bad})


def test_rgb_array_shows_robots_and_offered_overlays():
    env = riskenv.parallel_env("paper-3r2o", render_mode="rgb_array")
    env.reset(seed=7)
    image = env.render()
    assert image.shape == (640, 640, 3) and image.dtype == np.uint8
    assert (image != 255).any(axis=2).sum() > 1000  # robots, obstacles, goals drawn
    env.set_overlays([riskenv.Circle((5.0, 5.0), 4.9, color=(255, 0, 0), width=3)])
    ring = env.render()
    assert tuple(ring[320, 320 + round(4.9 * 64) - 1]) == (255, 0, 0)
    env.reset(seed=7)
    np.testing.assert_array_equal(env.render(), image)  # overlays are cleared on reset


def test_human_mode_draws_a_window_headless():
    env = riskenv.parallel_env("paper-3r2o", render_mode="human")
    env.reset(seed=0)
    env.step(still(env))
    assert env.render() is None
    env.close()


def test_metrics_before_reset_say_so():
    with pytest.raises(RuntimeError, match=r"call reset\(\) before episode_metrics\(\)"):
        riskenv.parallel_env().episode_metrics()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before render\(\)"):
        riskenv.parallel_env(render_mode="rgb_array").render()
