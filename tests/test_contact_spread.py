"""``belief={contacts="spread"}``: the push, and a velocity variance that grows with the
probability of a contact (:func:`controllers.motion.contact_probability`, hand values)."""

import math

import numpy as np
import pytest
from scipy.stats import norm

import riskenv
from controllers.belief import BeliefConfig, ObstacleBelief
from controllers.motion import contact_probability

RADII = {"radius": 0.35, "robot_radius": 0.25}


def state(*positions):
    x = np.zeros((len(positions), 4))
    x[:, :2] = positions
    return x


def covariance(m, var_x, var_y):
    P = np.zeros((m, 4, 4))
    P[:, 0, 0], P[:, 1, 1], P[:, 2, 2], P[:, 3, 3] = var_x, var_y, 1.0, 1.0
    return P


def test_two_tracks_at_contact_touch_with_probability_one_half():
    x = state([2.0, 2.0], [2.7, 2.0], [6.0, 6.0])  # the first two 0.7 m = 2·R_obs apart
    np.testing.assert_allclose(contact_probability(x, covariance(3, 0.01, 0.04), None, **RADII),
                               [0.5, 0.5, 0.0], atol=1e-12)  # fmt: skip


def test_the_spread_is_taken_along_the_line_between_the_means():
    # 0.8 m apart along y: σ² = Σ_yy + Σ_yy = 0.08, so π = Φ((0.7 − 0.8) / √0.08)
    x = state([2.0, 2.0], [2.0, 2.8])
    expected = norm.cdf(-0.1 / math.sqrt(0.08))
    got = contact_probability(x, covariance(2, 0.01, 0.04), None, **RADII)
    np.testing.assert_allclose(got, [expected, expected], rtol=1e-12)


def test_a_robot_counts_with_the_tracks_spread_alone_and_fixed_means_with_twice_it():
    x = state([2.0, 2.0])
    P = covariance(1, 0.04, 0.01)
    robot = contact_probability(x, P, np.array([[2.7, 2.0]]), **RADII)  # 0.7 m; reach 0.6
    np.testing.assert_allclose(robot, [norm.cdf(-0.1 / 0.2)], rtol=1e-12)
    fixed = contact_probability(x, P, None, fixed=np.array([[2.8, 2.0]]), **RADII)
    np.testing.assert_allclose(fixed, [norm.cdf(-0.1 / math.sqrt(0.08))], rtol=1e-12)
    both = contact_probability(x, P, np.array([[2.7, 2.0]]), fixed=np.array([[2.0, 2.6]]),
                               **RADII)  # fmt: skip
    np.testing.assert_allclose(both, [max(norm.cdf(-0.1 / 0.2), norm.cdf(0.1 / math.sqrt(0.02)))])


def test_a_correlated_covariance_is_taken_along_the_line_between_the_means():
    # along n = (1, 1)/√2: nᵀΣn = (Σxx + 2Σxy + Σyy)/2 = (0.02 + 0.02 + 0.02)/2 = 0.03
    x = state([2.0, 2.0])
    P = covariance(1, 0.02, 0.02)
    P[0, 0, 1] = P[0, 1, 0] = 0.01
    robot = np.array([[2.0 + 0.5, 2.0 + 0.5]])  # 0.7071 m away, reach 0.6
    expected = norm.cdf((0.6 - math.sqrt(0.5)) / math.sqrt(0.03))
    np.testing.assert_allclose(contact_probability(x, P, robot, **RADII), [expected], rtol=1e-12)


def test_coinciding_means_touch_for_certain_and_an_untracked_row_touches_nothing():
    x = state([3.0, 3.0], [3.0, 3.0], [np.nan, np.nan])
    got = contact_probability(x, covariance(3, 0.01, 0.01), None, **RADII)
    np.testing.assert_array_equal(got, [1.0, 1.0, 0.0])
    assert contact_probability(np.zeros((0, 4)), np.zeros((0, 4, 4)), None, **RADII).shape == (0,)


def beliefs(contacts):
    scenario = riskenv.scenarios.get("paper-5r4o")
    return ObstacleBelief.from_scenario(scenario, BeliefConfig(contacts=contacts))


def test_spread_adds_the_contact_noise_squared_times_the_contact_probability():
    push, spread = beliefs("push"), beliefs("spread")
    assert spread.contact_noise == 0.15 * 0.6 and push.contact_noise is None  # of the cap
    assert spread.contact_radii == push.contact_radii == (0.35, 0.25)
    x = state([2.0, 2.0], [2.75, 2.0], [5.0, 5.0], [8.0, 8.0])
    x[:, 2:] = [[0.5, 0.0], [-0.5, 0.0], [0.0, 0.3], [0.2, 0.2]]
    P = covariance(4, 0.02, 0.02)
    robots = np.array([[5.0, 5.6]])
    x_push, P_push = push._prior(x.copy(), P.copy(), 0.02, robots)
    x_spread, P_spread = spread._prior(x.copy(), P.copy(), 0.02, robots)
    np.testing.assert_array_equal(x_spread, x_push)  # the means are the push's
    stepped = push._step(x.copy(), P.copy(), 0.02)
    pi = contact_probability(*stepped, robots, **RADII)
    assert pi[3] < 1e-20 and pi[2] > 0.01 and pi[0] > 0.5  # far, near the robot, closing in
    extra = P_spread - P_push
    np.testing.assert_allclose(extra[:, 2, 2], 0.09**2 * pi, atol=1e-15)
    np.testing.assert_allclose(extra[:, 3, 3], 0.09**2 * pi, atol=1e-15)
    extra[:, [2, 3], [2, 3]] = 0.0
    np.testing.assert_array_equal(extra, 0.0)


def test_far_from_every_contact_spread_is_push_exactly():
    push, spread = beliefs("push"), beliefs("spread")
    for t in range(15):  # four tracks far apart, moving slowly, no robot near
        z = np.array([[2.0 + 0.02 * t, 2.0], [8.0, 2.0], [2.0, 8.0], [8.0, 8.0 - 0.02 * t]])
        for b in (push, spread):
            b.update(z, robots=np.array([[5.0, 5.0]]))
    np.testing.assert_array_equal(spread.state, push.state)
    np.testing.assert_array_equal(spread.state_covariance, push.state_covariance)


def test_spread_needs_the_reflect_model_and_the_ppo_features_refuse_it():
    from baselines.ppo.features import FeatureConfig

    scenario = riskenv.scenarios.overridden(
        riskenv.scenarios.get("paper-5r4o"), {"obstacle_max_speed": 1.2}
    )
    assert BeliefConfig(contacts="spread").contact_spread == 0.15  # recorded as it runs
    assert BeliefConfig(contacts="push").contact_spread is None
    config = BeliefConfig(contacts="spread", contact_spread=0.5)
    assert ObstacleBelief.from_scenario(scenario, config).contact_noise == 0.6
    with pytest.raises(ValueError, match=r"^BeliefConfig contact_spread is for contacts='spread', "
                       r"got contact_spread=0.5 with contacts='push'$"):  # fmt: skip
        BeliefConfig(contacts="push", contact_spread=0.5)
    assert BeliefConfig(contact_spread=0.5).contact_spread == 0.5  # the default is "spread"
    with pytest.raises(ValueError, match=r"^BeliefConfig contact_spread must be a number >= 0, "):
        BeliefConfig(contacts="spread", contact_spread=-1.0)
    with pytest.raises(ValueError, match=r"^BeliefConfig contacts='spread' needs model='reflect'"):
        BeliefConfig(model="cv", contacts="spread")
    with pytest.raises(ValueError, match=r"features' belief has no contact model .*'spread'; "):
        FeatureConfig(belief={"model": "reflect", "contacts": "spread"})


def test_the_compiled_contact_probability_equals_the_reference():
    from controllers import kalman

    rng = np.random.default_rng(1)
    for case in range(200):
        m = int(rng.integers(0, 8))
        x = state(*rng.uniform(0.0, 3.0, (m, 2))) if m else np.zeros((0, 4))
        if m > 2 and case % 3 == 0:
            x[1, :2] = np.nan  # an untracked row
        if m > 3 and case % 5 == 0:
            x[3, :2] = x[2, :2]  # coinciding means
        a = rng.normal(size=(m, 2, 2)) * 0.2
        P = np.zeros((m, 4, 4))
        P[:, :2, :2] = a @ a.transpose(0, 2, 1) + 1e-4 * np.eye(2)
        robots = rng.uniform(0.0, 3.0, (int(rng.integers(0, 4)), 2))
        fixed = rng.uniform(0.0, 3.0, (int(rng.integers(0, 3)), 2))
        ref = contact_probability(x, P, robots, fixed=fixed, **RADII)
        got = kalman.contact_probability(x, P, robots, fixed=fixed, **RADII)
        np.testing.assert_allclose(got, ref, atol=1e-12, rtol=0)


def closing(contacts, kalman="batched", missed_from=None):
    """A paper-5r4o belief after 12 updates of two tracks closing in along x until they
    touch, two far away and a robot 0.7 m from one of those; from update ``missed_from``
    on, the second track is not measured."""
    scenario = riskenv.scenarios.get("paper-5r4o")
    belief = ObstacleBelief.from_scenario(scenario, BeliefConfig(contacts=contacts, kalman=kalman))
    for t in range(12):
        z = np.array([[3.5 + 0.1 * t, 5.0], [5.8 - 0.1 * t, 5.0], [8.0, 8.0], [2.0, 8.0]])
        measured = np.array([True, missed_from is None or t < missed_from, True, True])
        belief.update(z, measured, robots=np.array([[8.0, 8.7]]))
    return belief


def test_only_the_tracks_measured_now_spread():
    # an unmeasured track's contacts with other broad beliefs would compound its growth
    push, spread = beliefs("push"), beliefs("spread")
    x = state([2.0, 2.0], [2.75, 2.0], [5.0, 5.0], [8.0, 8.0])
    x[:, 2:] = [[0.5, 0.0], [-0.5, 0.0], [0.0, 0.3], [0.2, 0.2]]
    P = covariance(4, 0.02, 0.02)
    measured = np.array([True, False, True, True])
    _, P_push = push._prior(x.copy(), P.copy(), 0.02)
    _, P_spread = spread._prior(x.copy(), P.copy(), 0.02, spread=measured)
    _, P_all = spread._prior(x.copy(), P.copy(), 0.02)
    np.testing.assert_array_equal(P_spread[1], P_push[1])  # in contact, but not measured
    np.testing.assert_array_equal(P_spread[0], P_all[0])  # its partner, measured, spreads
    assert P_spread[0, 2, 2] > P_push[0, 2, 2] + 1e-3
    # and both Kalman paths hold to it while a track is missed
    batched = closing("spread", missed_from=6)
    reference = closing("spread", "filterpy", missed_from=6)
    np.testing.assert_allclose(reference.state, batched.state, atol=1e-9)
    np.testing.assert_allclose(reference.state_covariance, batched.state_covariance, atol=1e-9)
    # through update() on each path: the missed track's time update is the push's, its
    # measured partner's spreads
    z = np.array([[3.5, 5.0], [4.2, 5.0], [8.0, 8.0], [2.0, 8.0]])
    for kalman in ("batched", "filterpy"):
        scenario = riskenv.scenarios.get("paper-5r4o")
        pushed, spreading = (
            ObstacleBelief.from_scenario(scenario, BeliefConfig(contacts=c, kalman=kalman))
            for c in ("push", "spread")
        )
        for belief in (pushed, spreading):
            belief.update(z)
            belief.update(z, measured)
        P_pushed, P_spreading = pushed.state_covariance, spreading.state_covariance
        np.testing.assert_array_equal(P_spreading[1], P_pushed[1])
        assert P_spreading[0, 2, 2] > P_pushed[0, 2, 2] + 1e-3


def test_the_compiled_skip_keeps_a_pair_just_inside_nine_sigma():
    from controllers import kalman

    # an anisotropic Σ (trace 0.0101, along the diagonal n: 0.00505 per track) and a pair
    # on the diagonal 8.9 σ beyond contact: π = Φ(−8.9) ≈ 3e-19, kept, not skipped
    sigma = math.sqrt(2 * 0.00505)
    d = 0.7 + 8.9 * sigma
    x = state([1.0, 1.0], [1.0 + d / math.sqrt(2), 1.0 + d / math.sqrt(2)])
    P = covariance(2, 0.01, 0.0001)
    ref = contact_probability(x, P, None, **RADII)
    got = kalman.contact_probability(x, P, None, **RADII)
    assert 0 < ref[0] < 1e-15
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_spread_is_the_same_in_the_filterpy_reference():
    batched, reference = closing("spread"), closing("spread", "filterpy")
    np.testing.assert_allclose(reference.state, batched.state, atol=1e-9)
    np.testing.assert_allclose(reference.state_covariance, batched.state_covariance, atol=1e-9)
    pushed = closing("push").state_covariance
    assert (batched.state_covariance[:2, 2:, 2:] > pushed[:2, 2:, 2:] + 1e-6).any()
    # the predictions over the horizon are the push's in both paths, not widened
    for belief in (batched, reference):
        means, covs = belief.predict(10)
        x, P = belief._now()
        push_means, push_covs = batch_push_predict(belief, x, P)
        np.testing.assert_allclose(means, push_means, atol=1e-9)
        np.testing.assert_allclose(covs, push_covs, atol=1e-9)


def batch_push_predict(belief, x, P):
    from controllers import kalman

    w = belief.world
    return kalman.reflected_predict(
        x, P, 10, dt=belief.dt, q_vel=belief.velocity_noise, q_pos=belief.position_noise,
        workspace=np.asarray(w.workspace), radius=w.radius, max_speed=w.max_speed,
        contact_radius=belief.contact_radii[0],
    )  # fmt: skip
