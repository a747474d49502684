"""Negative information: a miss conditions the belief (controllers/negative.py)."""

import math

import numpy as np
import pytest

from controllers.belief import BeliefConfig, KnownWorld, ObstacleBelief
from controllers.negative import MissModel, miss_likelihood, missed_update, quadrature, visible
from riskenv import Scenario
from riskenv.scenarios.sensor import SensorConfig

NODES = quadrature()


def test_the_quadrature_has_the_standard_normals_first_two_moments():
    assert NODES.shape == (12 * 32, 2)
    np.testing.assert_allclose(NODES.mean(axis=0), [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(NODES.T @ NODES / len(NODES), np.eye(2), atol=1e-12)


def test_a_half_plane_miss_gives_the_truncated_normals_moments_and_moves_the_velocity():
    # N(0, I) in position, cov(x, vx) = 0.5, var vx = 1; the miss rules out x < 0:
    # E[x | x > 0] = sqrt(2/π) = 0.798, var = 1 − 2/π = 0.363; vx follows by regression
    x = np.zeros((1, 4))
    P = np.eye(4)[None].copy()
    P[0, 0, 2] = P[0, 2, 0] = 0.5
    like = (NODES[:, 0] > 0).astype(float)[None]
    post, Pp = missed_update(x, P, like, NODES)
    assert post[0, 0] == pytest.approx(math.sqrt(2 / math.pi), abs=0.01)
    assert Pp[0, 0, 0] == pytest.approx(1 - 2 / math.pi, abs=0.015)
    assert post[0, 1] == pytest.approx(0.0, abs=1e-12)  # symmetric across y
    assert post[0, 2] == pytest.approx(0.5 * post[0, 0], abs=1e-12)  # E[vx | x] = 0.5 x
    assert Pp[0, 2, 2] == pytest.approx(1 - 0.25 + 0.25 * Pp[0, 0, 0], abs=1e-12)
    assert Pp[0, 0, 2] == pytest.approx(0.5 * Pp[0, 0, 0], abs=1e-12)
    np.testing.assert_allclose(Pp[0, 3], [0, 0, 0, 1], atol=1e-12)  # vy untouched


def test_an_even_or_empty_likelihood_leaves_the_belief_unchanged():
    x = np.array([[1.0, 2.0, 0.3, -0.1]])
    P = np.diag([0.2, 0.3, 0.05, 0.05])[None]
    for like in (np.full((1, len(NODES)), 0.1), np.zeros((1, len(NODES)))):
        post, Pp = missed_update(x, P, like, NODES)
        assert np.array_equal(post, x) and np.array_equal(Pp, P)


def test_visibility_by_hand_range_and_a_tangent_or_cutting_disc():
    o = np.array([0.0, 0.0])
    points = np.array([[3.0, 0.0], [5.0, 0.0]])
    none = np.empty((0, 2)), np.empty(0)
    assert visible(points, o, 4.0, *none).tolist() == [True, False]
    tangent = np.array([[1.5, 0.5]]), np.array([0.5])  # touches y = 0: does not block
    inside = np.array([[1.5, 0.499]]), np.array([0.5])
    assert visible(points[:1], o, 4.0, *tangent).tolist() == [True]
    assert visible(points[:1], o, 4.0, *inside).tolist() == [False]
    behind = np.array([[-1.0, 0.0]]), np.array([0.5])  # behind the observer
    assert visible(points[:1], o, 4.0, *behind).tolist() == [True]


def test_the_miss_likelihood_is_p_miss_where_visible_one_elsewhere_zero_outside():
    points = np.array([[1.0, 1.0], [9.0, 9.0], [0.1, 5.0]])
    like = miss_likelihood(points, np.array([1.0, 2.0]), p_miss=0.1, max_range=4.0,
                           discs=np.empty((0, 2)), radii=np.empty(0),
                           arena=(np.array([0.35, 0.35]), np.array([9.65, 9.65])))  # fmt: skip
    assert like.tolist() == [0.1, 1.0, 0.0]
    assert miss_likelihood(points, None, p_miss=0.1, max_range=4.0, discs=np.empty((0, 2)),
                           radii=np.empty(0), arena=(np.zeros(2), np.full(2, 10.0))).tolist() == [
        1.0, 1.0, 1.0]  # fmt: skip


def test_the_miss_model_from_a_scenario_raises_p_miss_to_the_floor():
    sc = Scenario(sensor=SensorConfig(model="range_bearing", max_range=4.0, occlusion=True))
    model = MissModel.from_scenario(sc, 0.05)
    assert (model.p_miss, model.max_range, model.occlusion) == (0.05, 4.0, True)
    assert model.lower == (0.35, 0.35) and model.upper == (9.65, 9.65)
    other = sc.replace(sensor=SensorConfig(p_miss=0.2))
    assert MissModel.from_scenario(other, 0.05).p_miss == 0.2


LIDAR = SensorConfig(model="range_bearing", max_range=4.0)
WORLD = KnownWorld((10.0, 10.0), 0.35, 0.6)


def reflect(kalman="batched", misses=True, when="always"):
    model = MissModel(0.05, 4.0, False, 0.25, 0.35, (0.35, 0.35), (9.65, 9.65), when)
    return ObstacleBelief(1, dt=0.2, sigma_meas=0.25, position_noise=0.0, velocity_noise=0.02,
                          initial_speed_std=0.3, world=WORLD, sensor=LIDAR, kalman=kalman,
                          misses=model if misses else None)  # fmt: skip


@pytest.mark.parametrize("kalman", ["batched", "filterpy"])
def test_a_miss_at_the_edge_of_range_pushes_the_track_out_of_the_sensors_view(kalman):
    # seen 3.9 m away; then missed from 4.0 m, half the belief within range: the belief
    # moves away from the robot and narrows along the line of sight
    beliefs = {k: reflect(kalman, k) for k in (True, False)}
    for b in beliefs.values():
        b.update([[5.0, 5.0]], observer=[1.1, 5.0])
        b.update([[0.0, 0.0]], np.array([False]), observer=[1.0, 5.0])
    near, far = beliefs[True], beliefs[False]
    np.testing.assert_allclose(far.mean[0], [5.0, 5.0], atol=1e-12)  # predicted only
    assert near.mean[0, 0] > 5.1 and near.mean[0, 1] == pytest.approx(5.0, abs=1e-9)
    assert near.covariance[0, 0, 0] < 0.5 * far.covariance[0, 0, 0]
    assert near.velocity[0, 0] > 0.0 == far.velocity[0, 0]  # it is probably moving away


@pytest.mark.parametrize("kalman", ["batched", "filterpy"])
def test_a_miss_with_the_whole_belief_in_view_changes_nothing(kalman):
    # from 1.5 m every node is visible: the likelihood is p_miss everywhere
    beliefs = {k: reflect(kalman, k) for k in (True, False)}
    for b in beliefs.values():
        b.update([[5.0, 5.0]], observer=[1.1, 5.0])
        b.update([[0.0, 0.0]], np.array([False]), observer=[3.5, 5.0])
    assert np.array_equal(beliefs[True].state, beliefs[False].state)
    assert np.array_equal(beliefs[True].state_covariance, beliefs[False].state_covariance)


def test_a_miss_with_the_mean_out_of_view_counts_only_when_always():
    # missed from 4.3 m: the mean is out of range, part of the belief within it
    beliefs = {w: reflect(when=w) for w in ("always", "mean")}
    plain = reflect(misses=False)
    for b in (*beliefs.values(), plain):
        b.update([[5.0, 5.0]], observer=[1.1, 5.0])
        b.update([[0.0, 0.0]], np.array([False]), observer=[0.7, 5.0])
    assert beliefs["always"].mean[0, 0] > 5.01
    assert np.array_equal(beliefs["mean"].state, plain.state)  # far from the walls


def test_the_batched_and_filterpy_beliefs_agree_on_misses():
    rng = np.random.default_rng(3)
    a, b, plain = reflect("batched"), reflect("filterpy"), reflect("batched", misses=False)
    truth = np.array([5.0, 5.0])
    for t in range(30):
        robot = np.array([1.0 + 0.2 * t, 5.0 + 0.1 * t])
        seen = np.array([rng.random() < 0.4])
        z = (truth + 0.2 * rng.standard_normal(2))[None]
        for belief in (a, b, plain):
            belief.update(z, seen, observer=robot, robots=robot[None])
    assert np.abs(a.state - plain.state).max() > 0.005  # the misses counted
    np.testing.assert_allclose(a.state, b.state, atol=1e-9)
    np.testing.assert_allclose(a.state_covariance, b.state_covariance, atol=1e-9)


def test_the_belief_config_checks_its_miss_fields():
    with pytest.raises(
        ValueError,
        match=r"negative_information must be one of \('always', 'mean', 'off'\), got True",
    ):
        BeliefConfig(negative_information=True)
    with pytest.raises(ValueError, match=r"miss_floor must lie in \[0, 1\], got 1.5"):
        BeliefConfig(miss_floor=1.5)
    with pytest.raises(ValueError, match=r"miss_floor must be a number >= 0, got -0\.1"):
        BeliefConfig(miss_floor=-0.1)


def test_from_scenario_gives_the_reflect_belief_misses_and_the_paper_filter_none():
    sc = Scenario(sensor=SensorConfig(model="range_bearing", max_range=4.0))
    assert ObstacleBelief.from_scenario(sc).misses.max_range == 4.0
    assert ObstacleBelief.from_scenario(sc, BeliefConfig(model="cv")).misses is None
    off = BeliefConfig(negative_information="off")
    assert ObstacleBelief.from_scenario(sc, off).misses is None
    mean = BeliefConfig(negative_information="mean")
    assert ObstacleBelief.from_scenario(sc, mean).misses.when == "mean"


def test_a_missed_track_at_a_wall_is_kept_inside_the_arena():
    # a wide belief centred on the wall line x = 0.35: half its mass is outside the
    # arena, which a miss removes: the mean moves in, the spread across the wall narrows
    model = MissModel(0.1, math.inf, False, 0.25, 0.35, (0.35, 0.35), (9.65, 9.65))
    x = np.array([[0.35, 5.0, 0.0, 0.0]])
    P = np.diag([0.25, 0.25, 0.01, 0.01])[None]
    post, Pp = model.condition(x, P, None, None, np.empty((0, 2)))
    assert 0.35 + 0.3 < post[0, 0] < 0.35 + 0.5  # half-normal mean 0.5·sqrt(2/π) = 0.40
    assert Pp[0, 0, 0] < 0.5 * P[0, 0, 0]
    assert post[0, 1] == pytest.approx(5.0, abs=1e-12) and Pp[0, 1, 1] == P[0, 1, 1]


def test_an_mpc_episode_under_the_lidar_sensor_replays_exactly_and_the_misses_count():
    import hashlib

    import riskenv
    from riskenv.envs import registry

    def actions(negative):
        env = riskenv.parallel_env("paper-5r4o-lidar")
        policy = registry.make("mpc", alpha=0.95, belief={"negative_information": negative})
        obs, _ = env.reset(seed=3)
        policy.reset(env, 3)
        h = hashlib.sha256()
        for _ in range(30):
            act = policy.act(obs)
            for a in sorted(act):
                h.update(np.asarray(act[a]).tobytes())
            obs, *_ = env.step(act)
        return h.hexdigest()

    first = actions("always")
    assert actions("always") == first
    assert actions("off") != first
