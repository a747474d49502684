"""Obstacle motion: constant velocity plus noise, capped speed, reflection off walls."""

import numpy as np
import pytest

import riskenv
from riskenv.sim.obstacles import next_velocities

KW = {"max_speed": 1.0, "radius": 0.35, "workspace": (10.0, 10.0), "dt": 0.2}


def test_a_component_two_steps_from_the_wall_is_kept():
    v = np.array([[-0.5, 0.0]])
    out = next_velocities(v, np.array([[0.56, 5.0]]), np.random.default_rng(0), noise_std=0.0, **KW)
    np.testing.assert_array_equal(out, v)  # 0.56 - 0.2 >= R


def test_without_noise_far_from_walls_velocity_is_constant():
    v = np.array([[0.3, -0.2]])
    out = next_velocities(v, np.array([[5.0, 5.0]]), np.random.default_rng(0), noise_std=0.0, **KW)
    np.testing.assert_array_equal(out, v)


def test_a_component_heading_into_a_wall_within_dt_is_reversed():
    v = np.array([[-0.5, 0.2], [0.4, 0.5]])
    p = np.array([[0.5, 5.0], [5.0, 9.5]])  # two steps ahead: 0.5 - 0.2 < R; 9.5 + 0.2 > 10 - R
    out = next_velocities(v, p, np.random.default_rng(0), noise_std=0.0, **KW)
    np.testing.assert_array_equal(out, [[0.5, 0.2], [0.4, -0.5]])


def test_speed_above_the_cap_is_scaled_back():
    out = next_velocities(
        np.array([[3.0, 4.0]]),
        np.array([[5.0, 5.0]]),
        np.random.default_rng(0),
        noise_std=0.0,
        **KW,
    )
    np.testing.assert_allclose(out, [[0.6, 0.8]])


def test_process_noise_is_a_gaussian_velocity_increment():
    rng = np.random.default_rng(1)
    v = np.zeros((50_000, 2))
    p = np.full((50_000, 2), 5.0)
    inc = next_velocities(v, p, rng, noise_std=0.02, **{**KW, "max_speed": 10.0})
    assert inc.std() == pytest.approx(0.02, rel=0.01)
    assert abs(inc.mean()) < 3e-4


def test_obstacles_stay_inside_and_move_through_a_long_episode():
    env = riskenv.parallel_env("paper-5r4o", max_steps=1500)
    env.reset(seed=4)
    while env.agents:
        env.step({a: np.zeros(2) for a in env.agents})
    track = env.recorder.trajectory()["obstacles"]
    r = env.scenario.obstacle_radius
    # Reflection keeps a free obstacle off the walls; one pushed by another disc may
    # press into a wall by at most a centimetre before the contact pushes it back.
    assert track.min() >= r - 0.01 and track.max() <= 10.0 - r + 0.01
    speed = np.linalg.norm(np.diff(track, axis=0), axis=2) / env.scenario.dt
    # Free obstacles never exceed the cap; contacts (obstacles meet robots and each
    # other here) may briefly push one faster.
    assert np.mean(speed <= env.scenario.obstacle_max_speed + 1e-6) > 0.99
    assert speed.mean() > 0.1  # they keep moving
