"""Ground truth of manoeuvres: a scripted obstacle reflects, is clamped, is pushed, and
meets another obstacle; each event is recorded once, at the right step, never observed."""

import numpy as np
import pytest

import riskenv
from riskenv.sim.obstacles import (
    OBSTACLE_CONTACT,
    REFLECTION,
    ROBOT_CONTACT,
    SPEED_CLAMP,
    obstacle_motion,
)

MODEL = {"radius": 0.35, "workspace": (10.0, 10.0), "dt": 0.2}


def world(obstacles, velocities, robot=(1.0, 1.0), goal=(1.0, 9.0), **fields):
    """A one-robot env with the obstacles placed and moving as given."""
    placement = riskenv.FixedPlacement(
        starts=(robot,), goals=(goal,), obstacle_positions=tuple(obstacles),
        obstacle_velocities=tuple(velocities),
    )  # fmt: skip
    sc = riskenv.Scenario(
        n_robots=1, n_obstacles=len(obstacles), placement=placement,
        **{"obstacle_velocity_noise": 0.0, **fields},
    )  # fmt: skip
    env = riskenv.RiskNavEnv(sc)
    env.reset(seed=0)
    return env


def run(env, steps, command=(0.0, 0.0)):
    for _ in range(steps):
        if env.agents:
            env.step({a: np.asarray(command, np.float32) for a in env.agents})
    return env.recorder.trajectory()["manoeuvres"]


def test_the_motion_model_flags_a_clamp_and_each_reflected_component():
    v = np.array([[0.7, 0.0], [0.3, -0.2], [0.1, 0.1]])
    p = np.array([[5.0, 5.0], [9.55, 0.42], [5.0, 5.0]])
    out = obstacle_motion(v, p, np.random.default_rng(0), noise_std=0.0, max_speed=0.6, **MODEL)
    np.testing.assert_allclose(out.velocities, [[0.6, 0.0], [-0.3, 0.2], [0.1, 0.1]])
    np.testing.assert_array_equal(out.clamped, [True, False, False])
    np.testing.assert_array_equal(out.reflected, [[False, False], [True, True], [False, False]])
    np.testing.assert_array_equal(out.manoeuvres, [SPEED_CLAMP, REFLECTION, 0])


def test_a_reflection_is_recorded_once_at_the_step_it_happens():
    # x = 9.3 at 0.3 m/s: the rule looks 2Δt ahead, ℓ = x + 0.12 > 9.65 first at x = 9.54,
    # after 4 steps, so the velocity of step 5 is reversed (row 5)
    env = world([(9.3, 5.0)], [(0.3, 0.0)])
    flags = run(env, 12)
    assert flags.shape == (13, 1) and flags.dtype == np.uint8
    assert np.flatnonzero(flags[:, 0]).tolist() == [5]
    assert flags[5, 0] == REFLECTION
    x = env.recorder.trajectory()["obstacles"][:, 0, 0]
    np.testing.assert_allclose(x[[4, 5, 6]], [9.54, 9.48, 9.42], atol=1e-6)


def test_a_speed_clamp_is_recorded_exactly_when_the_speed_was_capped():
    env = world([(5.0, 5.0)], [(0.4, 0.0)], obstacle_max_speed=0.4, obstacle_speed=(0.2, 0.4),
                obstacle_velocity_noise=0.01)  # fmt: skip
    flags = run(env, 15)
    track = env.recorder.trajectory()["obstacles"][:, 0]
    speed = np.hypot(*np.diff(track, axis=0).T) / 0.2  # the speed of each step
    capped = np.isclose(speed, 0.4, rtol=0, atol=1e-6)
    assert capped.any() and not capped.all()  # a walk at the cap: some steps capped, some not
    np.testing.assert_array_equal(flags[1:, 0] & SPEED_CLAMP > 0, capped)
    assert (speed <= 0.4 + 1e-6).all()


def test_a_push_by_a_robot_is_recorded_once_while_the_contact_lasts():
    # robot 0.7 m left of a still obstacle, driving into it at 1 m/s: contact in step 1
    env = world([(5.7, 5.0)], [(0.0, 0.0)], robot=(5.0, 5.0), goal=(9.0, 5.0))
    flags = run(env, 5, command=(1.0, 0.0))
    assert np.flatnonzero(flags[:, 0]).tolist() == [1]
    assert flags[1, 0] == ROBOT_CONTACT


def test_two_obstacles_meeting_are_each_recorded_once():
    # 1.0 m apart closing at 0.6 m/s: closer than 0.7 m during step 3
    env = world([(4.0, 5.0), (5.0, 5.0)], [(0.3, 0.0), (-0.3, 0.0)])
    flags = run(env, 8)
    for j in range(2):
        assert np.flatnonzero(flags[:, j]).tolist() == [3]
        assert flags[3, j] == OBSTACLE_CONTACT


@pytest.mark.parametrize("preset", riskenv.scenarios.names())
def test_manoeuvres_are_ground_truth_only(preset):
    env = riskenv.parallel_env(preset, max_steps=5)
    obs, infos = env.reset(seed=3)
    size = env.observation_layout.size
    for _ in range(5):
        obs, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        assert all(o.shape == (size,) for o in obs.values())
        assert all("manoeuvres" not in info for info in infos.values())
    flags = env.recorder.trajectory()["manoeuvres"]
    assert flags.shape == (6, env.scenario.n_obstacles) and not flags[0].any()
