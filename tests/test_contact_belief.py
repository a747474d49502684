"""The belief's contact model (``belief={contacts="push"}``): overlapping means pushed
apart as the physics does (hand cases), velocities untouched, and the option's checks."""

import math

import numpy as np
import pytest

import riskenv
from controllers.belief import BeliefConfig, ObstacleBelief
from controllers.motion import pushed_apart

RADII = {"radius": 0.35, "robot_radius": 0.25}


def test_a_mean_inside_a_robot_moves_out_along_the_line_of_centres_to_contact():
    # 0.3 m from the robot along (3, 4)/5: out to R_obs + R_robot = 0.6 m
    out = pushed_apart(np.array([[5.18, 5.24]]), np.array([[5.0, 5.0]]), **RADII)
    np.testing.assert_allclose(out, [[5.36, 5.48]], atol=1e-12)


def test_two_overlapping_means_each_move_back_by_half_the_overlap():
    # 0.5 m apart, contact at 0.7 m: each moves 0.1 m along x
    out = pushed_apart(np.array([[4.0, 5.0], [4.5, 5.0], [8.0, 8.0]]), None, **RADII)
    np.testing.assert_allclose(out, [[3.9, 5.0], [4.6, 5.0], [8.0, 8.0]], atol=1e-12)


def test_means_apart_and_untracked_rows_are_left_as_they_are():
    positions = np.array([[2.0, 2.0], [np.nan, np.nan], [2.75, 2.0]])
    out = pushed_apart(positions, np.array([[3.4, 2.0]]), **RADII)
    # rows 0 and 2 are 0.75 m apart (> 2·R_obs) and row 2 is 0.65 m from the robot
    # (> R_obs + R_robot); a NaN row (no track) neither moves nor pushes
    np.testing.assert_array_equal(out[[0, 2]], positions[[0, 2]])
    assert np.isnan(out[1]).all()


def test_the_robots_win_over_a_pair_push_and_fixed_means_push_by_half():
    # the pair pushes row 1 (0.5 m from row 0) +0.1 m into the robot at (5.05, 5); the
    # robot pass comes last, so row 1 ends at contact with it, 0.6 m away
    out = pushed_apart(np.array([[4.0, 5.0], [4.5, 5.0]]), np.array([[5.05, 5.0]]), **RADII)
    np.testing.assert_allclose(out, [[3.9, 5.0], [4.45, 5.0]], atol=1e-12)
    # a fixed mean 0.5 m away moves the row back by half the 0.2 m overlap
    out = pushed_apart(np.array([[4.0, 5.0]]), None, fixed=np.array([[4.0, 5.5]]), **RADII)
    np.testing.assert_allclose(out, [[4.0, 4.9]], atol=1e-12)


def head_on(contacts, kalman="batched"):
    """Two obstacles measured exactly for 10 steps coming at each other along x at
    0.5 m/s, then predicted 12 steps: the predicted means."""
    scenario = riskenv.Scenario(name="two", n_robots=1, n_obstacles=2, sigma_meas=0.01)
    belief = ObstacleBelief.from_scenario(scenario, BeliefConfig(contacts=contacts, kalman=kalman))
    for t in range(10):
        z = np.array([[2.0 + 0.1 * t, 5.0], [6.0 - 0.1 * t, 5.0]])
        belief.update(z, robots=np.array([[9.0, 1.0]]))
    return belief, belief.predict(12)[0]


def test_predicted_head_on_tracks_stop_at_contact_and_keep_their_velocities():
    ignored, free = head_on("ignore")
    pushed, blocked = head_on("push")
    gap_free = np.abs(free[:, 1, 0] - free[:, 0, 0])
    gap = np.abs(blocked[:, 1, 0] - blocked[:, 0, 0])
    assert gap_free.min() < 0.7  # without contacts the means pass through each other
    np.testing.assert_allclose(gap[gap_free < 0.7], 0.7, atol=1e-9)  # blocked at 2·R_obs
    np.testing.assert_allclose(blocked[-4:, 0, 0], 3.65, atol=1e-9)  # and held there
    np.testing.assert_allclose(blocked[gap_free >= 0.7], free[gap_free >= 0.7])
    # 2.9 and 5.1 m now, 2.2 m apart closing at 1 m/s: still apart, the filters alike
    np.testing.assert_allclose(pushed.velocity, ignored.velocity, atol=1e-12)


def blocked(contacts, kalman="batched", latency=0):
    """Two tracks measured exactly as two obstacles do that come at each other along x at
    0.5 m/s and, from step 8, stand blocked at contact (0.7 m apart) with their velocities
    unchanged, as the physics has it; 20 updates in all."""
    scenario = riskenv.Scenario(name="two", n_robots=1, n_obstacles=2, sigma_meas=0.01)
    if latency:
        scenario = riskenv.scenarios.overridden(
            scenario, {"sensor": {"model": "gaussian", "latency_steps": latency}}
        )
    belief = ObstacleBelief.from_scenario(
        scenario, BeliefConfig(contacts=contacts, kalman=kalman, innovation_gate=0)
    )
    for t in range(20):
        a = 3.5 + 0.1 * min(t, 8)
        b = 5.8 - 0.1 * min(t, 8)  # 2.3 m apart at first, 0.7 m from step 8 on
        belief.update(np.array([[a, 5.0], [b, 5.0]]), robots=np.array([[9.0, 1.0]]))
    return belief


def test_a_blocked_pair_keeps_its_velocities_with_push_and_loses_them_without():
    ignored, pushed = blocked("ignore"), blocked("push")
    # the push explains the blocked displacement: the velocities stay those the obstacles
    # still have (0.5 m/s towards each other); read as motion, they decay towards 0
    np.testing.assert_allclose(pushed.velocity[:, 0], [0.5, -0.5], atol=0.05)
    assert np.all(np.abs(ignored.velocity[:, 0]) < 0.3)
    np.testing.assert_allclose(pushed.mean[:, 0], [4.3, 5.0], atol=0.02)
    prediction = pushed.predict(5)[0]  # held at contact, not run into each other
    np.testing.assert_allclose(prediction[:, 1, 0] - prediction[:, 0, 0], 0.7, atol=1e-9)


def test_the_push_is_the_same_in_the_filterpy_reference_and_under_latency():
    for latency in (0, 2):
        batched = blocked("push", latency=latency)
        reference = blocked("push", "filterpy", latency)
        np.testing.assert_allclose(reference.state, batched.state, atol=1e-9)
        np.testing.assert_allclose(reference.state_covariance, batched.state_covariance, atol=1e-9)


def test_an_unknown_contact_model_is_refused_with_the_value():
    with pytest.raises(
        ValueError,
        match=r"^BeliefConfig contacts must be one of \('ignore', 'push', 'spread'\), got 'bounce'$",
    ):
        BeliefConfig(contacts="bounce")
    with pytest.raises(ValueError, match=r"^BeliefConfig contacts='push' needs model='reflect'"):
        BeliefConfig(model="cv", contacts="push")


def test_spread_is_the_reflect_default_and_cv_knows_no_contacts():
    # resolved when built, so that what a run records (policies.json) says what ran
    assert BeliefConfig().contacts == "spread" and BeliefConfig().contact_spread == 0.15
    assert BeliefConfig(model="cv").contacts == "ignore"
    assert BeliefConfig(contacts="ignore").contacts == "ignore"
    scenario = riskenv.scenarios.get("paper-5r4o")
    assert ObstacleBelief.from_scenario(scenario).contact_radii == (0.35, 0.25)
    assert (
        ObstacleBelief.from_scenario(scenario, BeliefConfig(contacts="ignore")).contact_radii
        is None
    )
    assert ObstacleBelief.from_scenario(scenario, BeliefConfig(model="cv")).contact_radii is None
    # the default belief is the explicit "spread" one, and not the push: two tracks
    # about to touch (π_c > 0.5), one time update each
    x = np.array([[2.0, 2.0, 0.5, 0.0], [2.75, 2.0, -0.5, 0.0]])
    P = np.tile(np.diag([0.02, 0.02, 0.02, 0.02]), (2, 1, 1))
    priors = {
        c: ObstacleBelief.from_scenario(scenario, BeliefConfig(contacts=c))._prior(
            x.copy(), P.copy(), 0.02
        )
        for c in (None, "spread", "push")
    }
    np.testing.assert_array_equal(priors[None][1], priors["spread"][1])
    assert (priors[None][1][:, 2, 2] > priors["push"][1][:, 2, 2] + 1e-3).all()


def test_the_ppo_features_belief_knows_no_contacts():
    from baselines.ppo.features import FeatureConfig

    assert FeatureConfig().belief.contacts == "ignore"
    assert FeatureConfig(belief={"model": "reflect"}).belief.contacts == "ignore"
    assert FeatureConfig(belief=BeliefConfig(contacts="ignore")).belief.model == "reflect"
    with pytest.raises(
        ValueError,
        match=r"features' belief has no contact model .*'spread' \(the \"reflect\" default\)",
    ):
        FeatureConfig(belief=BeliefConfig())
    with pytest.raises(ValueError, match=r"features' belief has no contact model .*'push'"):
        FeatureConfig(belief={"model": "reflect", "contacts": "push"})


def test_the_compiled_push_equals_the_reference_bit_for_bit():
    from numba import njit

    from controllers import kalman

    rng = np.random.default_rng(6)
    for _ in range(500):
        m, k, f = rng.integers(0, 10), rng.integers(0, 4), rng.integers(0, 3)
        positions = rng.uniform(0, 2, size=(m, 2))
        if m:
            positions[rng.integers(0, m)] = np.nan
        robots = rng.uniform(0, 2, size=(k, 2)) if k else None
        fixed = rng.uniform(0, 2, size=(f, 2)) if f else None
        ours = kalman.pushed_apart(positions, robots, fixed=fixed, **RADII)
        reference = pushed_apart(positions, robots, fixed=fixed, **RADII)
        np.testing.assert_array_equal(ours, reference)

    @njit
    def hypots(a, b):
        out = np.empty(len(a))
        for i in range(len(a)):
            out[i] = kalman._hypot(a[i], b[i])
        return out

    a, b = rng.normal(size=(2, 20000)) * rng.choice([1e-3, 1.0, 1e3], size=(2, 20000))
    expected = [math.hypot(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)]
    np.testing.assert_array_equal(hypots(a, b), expected)  # CPython's, not C's hypot


def test_the_compiled_prediction_pushes_as_the_step_by_step_one():
    # "filterpy" predicts step by step with controllers.motion (the reference)
    _, compiled = head_on("push")
    _, stepwise = head_on("push", kalman="filterpy")
    np.testing.assert_allclose(compiled, stepwise, atol=1e-12)
    assert np.abs(compiled[-1, 1, 0] - compiled[-1, 0, 0]) >= 0.7 - 1e-9  # held at contact


def test_a_resume_over_episodes_of_the_belief_before_is_refused(tmp_path, capsys):
    # a directory written before contacts existed records no contacts key: it is not
    # read as the default, since the default is resolved ("spread") when recorded
    import json

    from riskenv.evaluate import main

    out = str(tmp_path / "out")
    args = ["--policy", "mpc", "--scenario", "paper-3r2o", "--episodes", "1", "--max-steps", "3"]
    assert main([*args, "--out", out, "--quiet"]) == 0
    policies = tmp_path / "out" / "policies.json"
    rows = json.loads(policies.read_text())
    assert rows["mpc"]["options"]["belief"]["contacts"] == "spread"
    del rows["mpc"]["options"]["belief"]["contacts"]
    policies.write_text(json.dumps(rows))
    with pytest.raises(SystemExit) as exit_:
        main([*args, "--episodes", "2", "--out", out, "--resume", "--quiet"])
    assert exit_.value.code == 2
    assert "options.belief.contacts=None there, 'spread' now" in capsys.readouterr().err
