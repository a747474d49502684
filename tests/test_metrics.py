"""The episode recorder against hand-computed columns."""

import math

import numpy as np
import pytest
from conftest import fixed_env

from riskenv.sim.metrics import EpisodeRecorder, after_obstacle_hit
from riskenv.sim.world import CollisionEvent


def test_recorder_computes_the_papers_columns_by_hand():
    rec = EpisodeRecorder(dt=0.2)
    goals = np.array([[2.0, 0.0], [0.0, 3.0]])
    rec.reset(np.array([[0.0, 0.0], [0.0, 1.0]]), np.array([[5.0, 0.0]]), goals)
    # step 1: robot 0 moves 1 m right, robot 1 moves 1 m up
    rec.record(np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([[4.0, 0.0]]), np.array([False, False]))
    # step 2: robot 0 arrives (moves 1 m), robot 1 moves 1 m up and arrives
    rec.record(np.array([[2.0, 0.0], [0.0, 3.0]]), np.array([[3.0, 0.0]]), np.array([True, True]))
    m = rec.metrics()
    assert m.success is True
    assert m.time_to_finish_s == pytest.approx(0.4)
    assert m.arrival_time_s == pytest.approx((0.4, 0.4))
    assert m.min_d_rr_m == pytest.approx(1.0)  # at the start, (0,0)-(0,1)
    assert m.min_d_ro_m == pytest.approx(1.0)  # at step 2, (2,0)-(3,0)
    assert m.path_length_m == pytest.approx((2.0, 2.0))
    assert m.control_cycles == 2 and m.collisions == 0


def test_arrival_times_and_collisions_by_kind():
    rec = EpisodeRecorder(dt=0.2)
    rec.reset(np.array([[0.0, 0.0], [0.0, 5.0]]), np.empty((0, 2)), np.zeros((2, 2)))
    events = [
        CollisionEvent(0.1, 0, "robot", 1, 0.49),
        CollisionEvent(0.15, 1, "wall", -1, 0.24),
    ]
    rec.record(np.array([[0, 0], [0, 5.0]]), np.empty((0, 2)), np.array([True, False]), events)
    rec.record(np.array([[0, 0], [0, 5.0]]), np.empty((0, 2)), np.array([True, False]))
    m = rec.metrics()
    assert m.arrival_time_s[0] == pytest.approx(0.2)  # the first arrival counts
    assert math.isnan(m.arrival_time_s[1]) and math.isnan(m.time_to_finish_s)
    assert math.isnan(m.min_d_ro_m)  # no obstacles
    assert (m.collisions, m.collisions_robot, m.collisions_wall, m.collisions_obstacle) == (
        2,
        1,
        1,
        0,
    )
    assert m.success is False
    assert m.as_dict()["path_length_m"] == [0.0, 0.0]
    traj = rec.trajectory()
    assert traj["robots"].shape == (3, 2, 2) and traj["obstacles"].shape == (3, 0, 2)
    np.testing.assert_allclose(traj["time"], [0.0, 0.2, 0.4])


def test_a_collision_spoils_success_even_when_all_arrive():
    rec = EpisodeRecorder(dt=0.2)
    rec.reset(np.zeros((1, 2)), np.empty((0, 2)), np.zeros((1, 2)))
    rec.record(
        np.zeros((1, 2)),
        np.empty((0, 2)),
        np.array([True]),
        [CollisionEvent(0.1, 0, "wall", -1, 0.2)],
    )
    m = rec.metrics()
    assert m.time_to_finish_s == pytest.approx(0.2) and m.success is False
    assert math.isnan(m.min_d_rr_m)  # a single robot has no pair


def test_env_feeds_the_recorder_with_ground_truth():
    env = fixed_env([(2.0, 5.0), (2.0, 7.0)], [(4.0, 5.0), (4.0, 7.0)], obstacles=[(8.0, 5.0)])
    env.reset(seed=0)
    while env.agents:
        env.step({a: np.array([1.0, 0.0]) for a in env.agents})
    m = env.episode_metrics()
    assert m.success and m.control_cycles == 10
    assert m.time_to_finish_s == pytest.approx(2.0)
    assert m.min_d_rr_m == pytest.approx(2.0)
    assert m.min_d_ro_m == pytest.approx(4.0)  # the still obstacle at (8, 5) vs (4, 5)
    assert m.path_length_m == pytest.approx((2.0, 2.0))


def test_contacts_after_an_obstacle_hit_are_told_apart():
    # (time s, robot, kind 0 robot / 1 obstacle / 2 wall, other)
    events = np.array([
        [1.0, 2, 1, 0],  # obstacle 0 hits robot 2
        [1.4, 2, 2, -1],  # robot 2 at the wall 0.4 s later: pushed
        [1.5, 0, 0, 2],  # robot 0 meets robot 2 (the other party was hit): pushed
        [2.5, 2, 2, -1],  # 1.5 s after the hit: its own
        [0.5, 1, 2, -1],  # before any hit: its own
        [1.2, 3, 0, 4],  # neither robot was hit: its own
    ])  # fmt: skip
    assert after_obstacle_hit(events).tolist() == [False, True, True, False, False, False]
    assert after_obstacle_hit(events, window=2.0)[3]
    assert after_obstacle_hit(np.zeros((0, 4))).shape == (0,)
    for bad in (-1, float("inf"), "1"):
        with pytest.raises(ValueError, match="window must be a finite number of seconds >= 0"):
            after_obstacle_hit(events, window=bad)
    with pytest.raises(ValueError, match=r"collisions must be \(k, 4\) rows, got shape \(4, 3\)"):
        after_obstacle_hit(np.zeros((4, 3)))
