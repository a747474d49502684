"""ORCA: the half-plane construction, the linear programs, and the ``rvo`` policy closed loop."""

import math

import numpy as np
import pytest
from conftest import fixed_env

import riskenv
from baselines.orca import (
    linear_program,
    neighbors,
    obstacle_half_planes,
    orca_half_plane,
    orca_velocities,
    wall_half_planes,
)
from baselines.rvo import ORCAConfig, ORCAPolicy, RiskAwareORCA, preferred_velocities
from controllers.risk import kappa
from riskenv.envs import registry

S3 = math.sqrt(3.0)


def run(env, policy, seed):
    """One closed-loop episode: metrics, true trajectory, and every actions dict."""
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    actions = []
    while env.agents:
        actions.append(policy.act(obs))
        obs, *_ = env.step(actions[-1])
    return env.episode_metrics(), env.recorder.trajectory(), actions


# ------------------------------------------------------------------- half-planes

# Robot A at the origin, B at p = (2, 0), combined radius r = 1, τ = 2 s, v_B = 0.
# The VO^τ is the cone from the origin around p with half-angle asin(r/|p|) = 30°,
# cut by the disc of centre p/τ = (1, 0) and radius r/τ = 0.5.
HAND_CASES = {
    # v_A = (1, 0.5): w = v_rel − p/τ = (0, 0.5), w·p = 0 (not < 0), so the nearest
    # boundary point is on a leg; det(p, w) = 2·0.5 = 1 > 0: the left leg, p rotated
    # by +30°: direction (cos 30°, sin 30°) = (√3/2, 1/2). Projecting v_rel on it:
    # (v_rel·d) d = (√3/2 + 1/4)(√3/2, 1/2) = (3/4 + √3/8, √3/4 + 1/8), so
    # u = that − v_rel = (√3/8 − 1/4, √3/4 − 3/8) and point = v_A + u/2 =
    # (7/8 + √3/16, 5/16 + √3/8).
    "left leg": ((1.0, 0.5), (7 / 8 + S3 / 16, 5 / 16 + S3 / 8), (S3 / 2, 0.5)),
    # v_A = (1, −0.5): the mirror image; det(p, w) = −1 < 0: the right leg, whose
    # direction is −(p rotated by −30°)/|p| = (−√3/2, 1/2) so that the permitted side
    # stays on its left; point = (7/8 + √3/16, −5/16 − √3/8).
    "right leg": ((1.0, -0.5), (7 / 8 + S3 / 16, -5 / 16 - S3 / 8), (-S3 / 2, 0.5)),
    # v_A = 0: w = (−1, 0), w·p = −2 < 0 and (w·p)² = 4 > r²|w|² = 1: the cut-off disc.
    # |w| = 1, unit w = (−1, 0), u = (r/τ − |w|)·unit w = (0.5, 0); point = u/2 =
    # (0.25, 0), direction (w_y, −w_x) = (0, 1): permitted v_x <= 0.25.
    "cut-off": ((0.0, 0.0), (0.25, 0.0), (0.0, 1.0)),
}


@pytest.mark.parametrize("case", HAND_CASES)
def test_the_orca_half_plane_matches_the_hand_construction(case):
    v_a, point, direction = HAND_CASES[case]
    p, d = orca_half_plane([2.0, 0.0], v_a, v_a, combined_radius=1.0, time_horizon=2.0, dt=0.2)
    np.testing.assert_allclose(p, point, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d, direction, rtol=0, atol=1e-9)


def test_overlapping_discs_must_separate_within_one_step():
    # p = (0.5, 0) with r = 1: overlapping, so the VO is the disc (p/Δt, r/Δt) for
    # Δt = 0.5: centre (1, 0), radius 2. v_rel = 0: w = (−1, 0), u = (2 − 1)(−1, 0),
    # point = u/2 = (−0.5, 0), direction (0, 1): A backs off at >= 0.5 m/s, B too, and
    # the gap grows by 0.5 m in 0.5 s, to r. Full responsibility: point (−1, 0).
    kwargs = {"combined_radius": 1.0, "time_horizon": 2.0, "dt": 0.5}
    p, d = orca_half_plane([0.5, 0.0], [0.0, 0.0], [0.0, 0.0], **kwargs)
    np.testing.assert_allclose(p, [-0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(d, [0.0, 1.0], atol=1e-12)
    p, _ = orca_half_plane([0.5, 0.0], [0.0, 0.0], [0.0, 0.0], responsibility=1.0, **kwargs)
    np.testing.assert_allclose(p, [-1.0, 0.0], atol=1e-12)


def test_an_obstacle_takes_full_responsibility_and_alpha_inflates_its_radius():
    # Robot still at the origin, a still obstacle at (3, 0), τ = 2: the cut-off case
    # with w = −(1.5, 0), so u = (1.5 − r/2, 0) and, with full responsibility, the
    # constraint is v_x <= 1.5 − r/2. r = 0.25 + 0.35 = 0.6 → 1.2. With α = 0.95 and
    # Σ = diag(0.04, 0.01), σ_max = 0.2: r = 0.6 + 0.2·κ(0.95).
    cov = np.diag([0.04, 0.01])[None]
    kwargs = {"robot_radius": 0.25, "obstacle_radius": 0.35, "time_horizon": 2.0, "dt": 0.2}
    args = ([0.0, 0.0], [0.0, 0.0], [[3.0, 0.0]], [[0.0, 0.0]], cov)
    p, d = obstacle_half_planes(*args, **kwargs)
    np.testing.assert_allclose(p, [[1.2, 0.0]], atol=1e-12)
    np.testing.assert_allclose(d, [[0.0, 1.0]], atol=1e-12)
    p, _ = obstacle_half_planes(*args, alpha=0.95, **kwargs)
    np.testing.assert_allclose(p, [[1.5 - (0.6 + 0.2 * kappa(0.95)) / 2, 0.0]], atol=1e-12)


def test_wall_half_planes_limit_the_speed_toward_a_near_wall():
    # x = 0.5 in a 10 m room, clearance 0.3: gap 0.2 m to the left wall, so
    # v_x >= −0.2/τ = −0.1 (point (−0.1, 0), direction (0, −1)). x = 0.2 already
    # overlaps by 0.1 m: v_x >= 0.1/Δt = 0.5. The other walls are > τ·v_max away.
    points, directions, valid = wall_half_planes(
        [[0.5, 5.0], [0.2, 5.0]], (10.0, 10.0), clearance=0.3, time_horizon=2.0, dt=0.2,
        max_speed=1.0,
    )  # fmt: skip
    assert valid.tolist() == [[True, False, False, False]] * 2
    np.testing.assert_allclose(points[:, 0], [[-0.1, 0.0], [0.5, 0.0]], atol=1e-12)
    np.testing.assert_allclose(directions[:, 0], [[0.0, -1.0]] * 2)
    v, _ = linear_program(points[0], directions[0], [-1.0, 0.0], 1.0, valid=valid[0])
    np.testing.assert_allclose(v, [-0.1, 0.0], atol=1e-12)


def test_neighbours_are_the_closest_within_range_like_a_brute_force_search():
    x = np.random.default_rng(0).uniform(0, 10, (200, 2))
    index, valid = neighbors(x, neighbor_dist=1.5, max_neighbors=6)
    d = np.hypot(*(x[:, None] - x[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    for i in range(len(x)):
        expected = [j for j in np.argsort(d[i], kind="stable")[:6] if d[i, j] < 1.5]
        assert index[i][valid[i]].tolist() == expected
    assert valid.sum(axis=1).max() == 6 and valid.sum(axis=1).min() < 6


# --------------------------------------------------------------- linear programs


def closest_feasible(points, directions, preferred, radius):
    """Brute force: the optimum lies at the preferred velocity, on one line, on the
    circle, or at a vertex; enumerate all of them and keep the closest feasible one."""
    cands = [preferred, preferred * min(1.0, radius / np.linalg.norm(preferred))]
    for i, (p, d) in enumerate(zip(points, directions, strict=True)):
        cands.append(p + np.dot(preferred - p, d) * d)
        b, c = np.dot(p, d), np.dot(p, p) - radius**2
        if b * b - c >= 0:
            cands += [p + (-b + s * math.sqrt(b * b - c)) * d for s in (-1, 1)]
        for q, e in zip(points[:i], directions[:i], strict=True):
            det = d[0] * e[1] - d[1] * e[0]
            if abs(det) > 1e-12:
                t = (e[0] * (p[1] - q[1]) - e[1] * (p[0] - q[0])) / det
                cands.append(p + t * d)

    def feasible(v):
        left = directions[:, 0] * (v[1] - points[:, 1]) - directions[:, 1] * (v[0] - points[:, 0])
        return np.linalg.norm(v) <= radius + 1e-9 and np.all(left >= -1e-9)

    return min((v for v in cands if feasible(v)), key=lambda v: np.linalg.norm(v - preferred))


def test_the_2d_program_returns_the_closest_feasible_velocity():
    rng = np.random.default_rng(1)
    binding = 0
    for _ in range(200):
        n = int(rng.integers(1, 7))
        angle = rng.uniform(0, 2 * np.pi, n)
        d = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        inside = rng.uniform(-0.5, 0.5, 2)  # a feasible velocity, with slack
        p = inside - rng.uniform(0.0, 0.8, (n, 1)) * np.stack([-d[:, 1], d[:, 0]], axis=1)
        preferred = rng.uniform(-2, 2, 2)
        v, fallback = linear_program(p, d, preferred, 1.0)
        expected = closest_feasible(p, d, preferred, 1.0)
        assert not fallback
        np.testing.assert_allclose(v, expected, atol=1e-9)
        binding += np.linalg.norm(expected - preferred) > 1e-6
    assert binding > 150  # most sets do constrain the preferred velocity


def test_an_infeasible_set_takes_the_3d_fallback_and_minimises_the_worst_violation():
    # v_x >= 0.5 and v_x <= −0.5 cannot both hold; the least worst violation is 0.5
    # for both, at v_x = 0. The LP then goes as far as it can along the second line's
    # inward normal (0, 1)·… within the disc: v = (0, 1).
    points = [[0.5, 0.0], [-0.5, 0.0]]
    directions = [[0.0, -1.0], [0.0, 1.0]]
    v, fallback = linear_program(points, directions, [1.0, 0.0], 1.0)
    assert fallback and np.all(np.isfinite(v))
    np.testing.assert_allclose(v, [0.0, 1.0], atol=1e-12)
    # A hard line (a wall: v_y <= −0.2) stays satisfied while the soft ones are relaxed.
    hard = ([[0.0, -0.2]], [[-1.0, 0.0]])
    v, fallback = linear_program(hard[0] + points, hard[1] + directions, [1.0, 0.0], 1.0, n_hard=1)
    assert fallback
    np.testing.assert_allclose(v, [0.0, -0.2], atol=1e-12)


def test_two_agents_whose_programs_are_feasible_are_collision_free_for_tau():
    """ORCA's guarantee: both picking from their ORCA half-planes keeps them apart for τ."""
    rng = np.random.default_rng(2)
    r, tau, tested, on_course = 0.5, 2.0, 0, 0
    for _ in range(300):
        x = np.array([[0.0, 0.0], rng.uniform(-3, 3, 2)])
        if np.linalg.norm(x[1]) <= r:
            continue
        toward = x[1] / np.linalg.norm(x[1])  # bias the pair onto collision courses
        v = rng.uniform(-0.3, 0.3, (2, 2)) + np.array([0.4, -0.4])[:, None] * toward
        pref = rng.uniform(-1, 1, (2, 2))
        new = orca_velocities(
            x, v, pref, radius=r / 2, max_speed=1.0, neighbor_dist=10.0, max_neighbors=5,
            time_horizon=tau, dt=0.2,
        )  # fmt: skip
        pts, dirs = orca_half_plane(
            x[::-1] - x, v - v[::-1], v, combined_radius=r, time_horizon=tau, dt=0.2
        )
        alone, fallback = linear_program(pts[:, None], dirs[:, None], pref, 1.0)
        np.testing.assert_allclose(new, alone, atol=1e-12)
        if fallback.any():
            continue
        tested += 1
        on_course += min_distance(x[1], v[1] - v[0], tau) < r
        assert min_distance(x[1], new[1] - new[0], tau) >= r - 1e-9
    assert tested > 200 and on_course > 50  # many pairs were headed for a collision


def min_distance(p, v, tau):
    """Smallest ||p + v t|| over t in [0, τ]."""
    t = np.clip(-np.dot(p, v) / max(np.dot(v, v), 1e-300), 0.0, tau)
    return float(np.linalg.norm(p + v * t))


# ----------------------------------------------------------------------- policy


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"time_horizon": -1.0}, r"ORCA time_horizon must be a number > 0, got -1.0"),
        ({"time_horizon_obstacles": 0}, r"ORCA time_horizon_obstacles must be a number > 0, got 0"),
        (
            {"alpha": 0.9},
            r"unknown ORCAPolicy option\(s\) 'alpha'.*\(for α use RiskAwareORCA, policy rvo-risk\)",
        ),
        ({"max_neighbors": 0}, r"ORCA max_neighbors must be an integer >= 1, got 0"),
        ({"max_neighbors": 2.5}, r"ORCA max_neighbors must be an integer >= 1, got 2.5"),
        ({"neighbor_dist": -2.0}, r"ORCA neighbor_dist must be a number > 0, got -2.0"),
        ({"perturbation": -0.1}, r"ORCA perturbation must be a number >= 0, got -0.1"),
        (
            {"belief": "nope"},
            r"ORCA belief must be a BeliefConfig or a mapping of its fields, got 'nope'",
        ),
        ({"belief": {"modl": "cv"}}, r"ORCA belief: unknown field\(s\) 'modl'; fields are: "),
        ({"horizon": 2.0}, r"unknown ORCAPolicy option\(s\) 'horizon'; options are: belief"),
    ],
)
def test_bad_configuration_is_named(options, message):
    with pytest.raises(ValueError, match=message):
        ORCAPolicy(**options)


@pytest.mark.parametrize("alpha", [1.5, 0.0, -0.2])
def test_the_risk_aware_variant_checks_alpha(alpha):
    with pytest.raises(ValueError, match=rf"alpha must lie in \(0, 1\), got {alpha}"):
        RiskAwareORCA(alpha=alpha)


def test_defaults_and_loading_by_module_path():
    cfg = ORCAConfig()
    assert (cfg.neighbor_dist, cfg.max_neighbors, cfg.time_horizon) == (5.0, 10, 2.0)
    assert cfg.alpha is None and cfg.time_horizon_obstacles == 2.0
    policy = registry.make("baselines.rvo:RiskAwareORCA", alpha=0.9)
    assert isinstance(policy, RiskAwareORCA) and policy.config.alpha == 0.9
    assert RiskAwareORCA().config.alpha == 0.95


def test_it_is_registered_as_rvo_and_rvo_risk():
    assert registry.load("rvo") is ORCAPolicy and not registry.accepts("rvo", "alpha")
    assert registry.load("rvo-risk") is RiskAwareORCA and registry.accepts("rvo-risk", "alpha")


def test_the_preferred_velocity_slows_inside_the_last_metre():
    v = preferred_velocities(np.zeros((3, 2)), np.array([[3.0, 4.0], [0.0, 0.5], [0, 0]]), 1.0, 1.0)
    np.testing.assert_allclose(v, [[0.6, 0.8], [0.0, 0.5], [0.0, 0.0]])


HEAD_ON = {"starts": [(2.0, 5.0), (8.0, 5.0)], "goals": [(8.0, 5.0), (2.0, 5.0)]}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_robots_head_on_swerve_to_opposite_sides_and_arrive(seed):
    env = fixed_env(HEAD_ON["starts"], HEAD_ON["goals"], max_steps=150)
    metrics, trajectory, _ = run(env, ORCAPolicy(), seed)
    assert metrics.success and metrics.collisions == 0 and metrics.min_d_rr_m >= 0.5
    dy = trajectory["robots"][:, :, 1] - 5.0  # (T+1, 2) sideways offsets
    side = dy[np.argmax(np.abs(dy), axis=0), [0, 1]]  # each robot's largest swerve
    assert side[0] * side[1] < 0 and np.all(np.abs(side) > 0.2)


def test_an_exact_head_on_deadlocks_without_the_perturbation():
    """Documents why the perturbation exists: perfect symmetry stalls ORCA (and RVO2)."""
    env = fixed_env(HEAD_ON["starts"], HEAD_ON["goals"], max_steps=100)
    metrics, trajectory, _ = run(env, ORCAPolicy(perturbation=0.0), 0)
    assert not metrics.success and np.isnan(metrics.arrival_time_s).all()
    np.testing.assert_allclose(trajectory["robots"][:, :, 1], 5.0, atol=1e-6)
    assert metrics.collisions == 0


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_circle_8_ends_with_every_robot_home_and_no_collision(seed):
    env = riskenv.parallel_env("circle-8")
    metrics, _, actions = run(env, ORCAPolicy(), seed)
    assert metrics.success and metrics.collisions == 0
    assert np.isfinite(metrics.arrival_time_s).all()
    speeds = np.array([np.hypot(*a) for step in actions for a in step.values()])
    assert speeds.max() <= env.scenario.v_max + 1e-6  # the disc inside the per-axis box
    assert speeds.max() > 0.99 * env.scenario.v_max  # and it is used


def test_circle_20_ends_with_every_robot_home(capsys):
    env = riskenv.parallel_env("circle-20")
    policy = ORCAPolicy()
    metrics, _, _ = run(env, policy, env.scenario.seed)
    assert np.isfinite(metrics.arrival_time_s).all()  # every robot reached its goal
    with capsys.disabled():
        print(
            f"\ncircle-20 seed {env.scenario.seed}: time {metrics.time_to_finish_s} s, "
            f"collisions {metrics.collisions}, min d(R,R) {metrics.min_d_rr_m:.3f} m, "
            f"3D fallbacks {policy.statistics()['lp3_fallbacks']}"
        )


def test_the_same_seed_replays_the_same_actions_and_another_differs():
    env = riskenv.parallel_env("paper-5r2o", max_steps=20)
    first, second, other = (run(env, ORCAPolicy(), s)[2] for s in (3, 3, 4))
    flat = [np.concatenate([np.concatenate(list(a.values())) for a in acts]) for acts in (first, second, other)]  # fmt: skip
    np.testing.assert_array_equal(flat[0], flat[1])
    assert not np.array_equal(flat[0][:10], flat[2][:10])


def lone_robot_past_a_still_obstacle():
    return fixed_env([(1.5, 5.0)], [(8.5, 5.0)], obstacles=[(5.0, 5.1)], max_steps=150)


def test_alpha_inflates_the_obstacles_so_a_still_one_is_passed_farther_away():
    blind, risk = [], []
    for seed in range(3):
        blind.append(run(lone_robot_past_a_still_obstacle(), ORCAPolicy(), seed)[0])
        risk.append(run(lone_robot_past_a_still_obstacle(), RiskAwareORCA(alpha=0.99), seed)[0])
    assert all(m.success and m.collisions == 0 for m in risk)
    clearance = [np.mean([m.min_d_ro_m for m in ms]) for ms in (blind, risk)]
    assert clearance[1] > clearance[0] + 0.15
    policy = RiskAwareORCA(alpha=0.99)
    env = lone_robot_past_a_still_obstacle()
    obs, _ = env.reset(seed=0)
    policy.reset(env, 0)
    policy.act(obs)
    # The disc the robot's centre must stay out of: R_robot + buffer + R_obs + κ(α)·σ_max,
    # and after one measurement the belief's position covariance is σ_meas² I.
    (disc,) = policy.overlays()
    assert disc.radius == pytest.approx(0.25 + 0.05 + 0.35 + kappa(0.99) * 0.25, abs=1e-12)
