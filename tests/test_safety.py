"""The hard first-step check (controllers.safety, controllers.step_paths): geometry,
escalation, the induction."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import fixed_env
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import riskenv
from controllers import CostWeights, PlanningProblem, RiskBoundedMPC
from controllers.safety import (
    SafetyConfig,
    SafetyGuard,
    TeamCheck,
    obstacle_clearance,
    resolve,
)
from controllers.step_paths import coast_velocity, polyline_distance, step_path

DT, N_SUB, R = 0.2, 8, 0.25
H = DT / N_SUB
LIMIT = 2 * R + SafetyConfig().contact_margin  # 0.53 m
INSET = R + SafetyConfig().wall_margin  # 0.27 m
SOLVE = {"v_max": 1.0, "solver": "newton", "max_iterations": 18}


def scenario(n_robots):
    return riskenv.Scenario(n_robots=n_robots, n_obstacles=0)


def problem(position, goal):
    """A robot's problem with no obstacles and no robots in its cost (the cost is blind)."""
    return PlanningProblem(
        position=position, goal=goal, last_command=np.zeros(2), dt=DT,
        obstacle_means=np.zeros((8, 0, 2)), r_safe=np.zeros((8, 0)), others=np.zeros((0, 8, 2)),
        r_rr=0.6, lower=np.full(2, 0.3), upper=np.full(2, 9.7),
    )  # fmt: skip


def sampled_path(p0, coast_velocity_, command, samples=9 * 50 + 1):
    """Positions (T, 2) of a disc over one step and the next coast, sampled densely in
    time from the physics' description (riskenv.sim.world), not from the module's polyline.
    The grid holds every multiple of Δt/n, where the path has its corners."""
    c, d = H * np.asarray(coast_velocity_), DT * np.asarray(command)
    nxt = (N_SUB * np.asarray(command) - coast_velocity_) / (N_SUB - 1)  # velocity after
    t = np.linspace(0.0, DT + H, samples)[:, None]
    first = p0 + t * coast_velocity_
    rest = p0 + c + (t - H) * (d - c) / (DT - H)
    after = p0 + d + (t - DT) * nxt
    return np.where(t <= H, first, np.where(t <= DT, rest, after))


def guard_for(positions, velocities, live=None):
    positions = np.asarray(positions, dtype=float)
    guard = SafetyGuard(SafetyConfig(), scenario(len(positions)))
    live = np.ones(len(positions), bool) if live is None else np.asarray(live)
    # begin() estimates the coast from the mean velocity: with zero history, w = n v̄/(n−1)
    guard.begin(positions, np.asarray(velocities, dtype=float) * (N_SUB - 1) / N_SUB, live)
    return guard


# ------------------------------------------------------------------- geometry


def test_polyline_distance_against_hand_computed_values():
    square = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    assert polyline_distance(square) == pytest.approx(1.0)
    assert polyline_distance(np.array([[3.0, 4.0], [3.0, 4.0]])) == pytest.approx(5.0)
    through = np.array([[-2.0, 0.5], [2.0, 0.5], [2.0, 3.0]])
    assert polyline_distance(through) == pytest.approx(0.5)
    batch = np.stack([square, -square])
    assert np.array_equal(polyline_distance(batch), polyline_distance(-batch))


def test_step_path_is_the_physics_coast_then_the_command():
    path = step_path(np.array([1.0, 2.0]), np.array([0.1, 0.0]), np.array([0.0, 0.2]), N_SUB)
    expected = [[1.0, 2.0], [1.1, 2.0], [1.0, 2.2], [1.0 - 0.1 / 7, 2.2 + 0.2 / 7]]
    assert np.allclose(path, expected)
    assert coast_velocity(np.array([1.0, 0.0]), np.array([1.0, 0.0]), N_SUB) == pytest.approx(
        [1.0, 0.0]
    )  # steady motion: the disc ends the step at the commanded velocity


def test_the_coast_estimate_matches_the_physics_bodies():
    env = riskenv.parallel_env(riskenv.scenarios.get("crossing"))
    policy = RiskBoundedMPC()
    obs, _ = env.reset(seed=1)
    policy.reset(env, 1)
    world, worst, moving = env.unwrapped.simulation.world, 0.0, 0.0
    for _ in range(25):
        true = np.array([b.velocity for b in world._bodies[: world.n_robots]])
        actions = policy.act(obs)
        worst = max(worst, float(np.abs(policy._guard._coasts - true).max()))
        moving = max(moving, float(np.abs(true).max()))
        obs, *_ = env.step(actions)
    assert moving > 0.5 and worst < 1e-5  # float32 observations: exact to ~1e-6 m/s


# ------------------------------------------------------------- hand-built cases


def test_a_step_inside_r_rr_is_caught_and_the_applied_one_is_safe():
    guard = guard_for([(2.0, 5.0), (2.65, 5.0)], [(0, 0), (0, 0)], live=[True, False])
    prob = problem(np.array([2.0, 5.0]), np.array([8.0, 5.0]))
    blind = resolve(prob, np.zeros((8, 2)), CostWeights(), **SOLVE)  # robot 1 unseen
    assert np.hypot(*([2.0, 5.0] + DT * blind[0] - np.array([2.65, 5.0]))) < 2 * R  # contact
    assert not guard.team.safe(0, blind[0])
    applied = guard.filter(0, prob, blind, blind, CostWeights(), lambda s, w: None)
    path = sampled_path(np.array([2.0, 5.0]), np.zeros(2), applied[0])
    assert np.hypot(*(path - [2.65, 5.0]).T).min() >= LIMIT - 1e-9
    assert guard.statistics()["safety_interventions"] == 1
    assert guard.statistics()["safety_resolutions"]["scaled"] == 1  # 0.5·u: 0.55 m ≥ 0.53


def test_a_step_past_the_wall_is_caught_and_the_applied_one_is_safe():
    guard = guard_for([(9.6, 5.0)], [(0.0, 0.0)])
    prob = problem(np.array([9.6, 5.0]), np.array([12.0, 5.0]))
    blind = resolve(prob, np.zeros((8, 2)), CostWeights(wall=0.0), **SOLVE)
    assert 9.6 + DT * blind[0, 0] > 10.0 - INSET
    applied = guard.filter(
        0, prob, blind, blind, CostWeights(), lambda s, w: resolve(prob, s, w, **SOLVE)
    )
    path = sampled_path(np.array([9.6, 5.0]), np.zeros(2), applied[0])
    assert path[:, 0].max() <= 10.0 - INSET + 1e-9 and applied[0, 0] > 0
    assert guard.statistics()["safety_interventions"] == 1


def test_coasting_is_part_of_the_step():
    """A robot moving at 1 m/s toward a parked one 0.55 m ahead coasts 2.5 cm before a
    stop command takes: a stop is then still safe against the parked robot (0.525 m),
    but the pair's limit shrinks to that; without the coast the check would miss it."""
    guard = guard_for([(2.0, 5.0), (2.55, 5.0)], [(1.0, 0.0), (0.0, 0.0)], live=[True, False])
    assert guard.team.limits[0, 1] == pytest.approx(0.55 - H * 1.0)
    assert guard.team.safe(0, np.zeros(2)) and not guard.team.safe(0, np.array([0.2, 0.0]))


# ------------------------------------------------------------------ escalation


def escalation(other, solution, shifted, goal=(8.0, 5.0), resolver=lambda s, w: None):
    guard = guard_for([(2.0, 5.0), other], [(0, 0), (0, 0)], live=[True, False])
    prob = problem(np.array([2.0, 5.0]), np.array(goal))
    sol = np.tile(np.asarray(solution, float), (8, 1))
    shift = np.tile(np.asarray(shifted, float), (8, 1))
    applied = guard.filter(0, prob, sol, shift, CostWeights(), resolver)
    ((_, robot, name),) = guard.statistics()["safety_events"]
    assert robot == 0
    return applied[0], name


def test_a_safe_solution_is_applied_without_escalation():
    calls = []
    guard = guard_for([(2.0, 5.0), (5.0, 5.0)], [(0, 0), (0, 0)])
    prob = problem(np.array([2.0, 5.0]), np.array([8.0, 5.0]))
    sol = np.tile([1.0, 0.3], (8, 1))
    applied = guard.filter(0, prob, sol, sol, CostWeights(), lambda s, w: calls.append(s))
    assert np.array_equal(applied[0], sol[0].astype(np.float32)) and not calls
    assert np.array_equal(applied[1:], sol[1:])  # only the applied command is rounded
    assert guard.statistics()["safety_interventions"] == 0


def test_stage_one_is_the_continuation_from_the_solution_with_raised_weights():
    seen = []

    def resolver(start, weights):
        seen.append((start.copy(), weights))
        return np.tile([0.0, 1.0], (8, 1))  # north: safe

    applied, name = escalation((2.55, 5.0), (1.0, 0.0), (1.0, 0.0), resolver=resolver)
    assert name == "continuation" and np.array_equal(applied, [0.0, 1.0])
    start, weights = seen[0]
    assert np.array_equal(start, np.tile([1.0, 0.0], (8, 1)))
    assert (weights.robot, weights.wall, weights.goal) == (4000.0, 4000.0, 1.0)


def test_then_the_shifted_plan():
    applied, name = escalation((2.55, 5.0), (1.0, 0.0), (0.0, 1.0), goal=(2.0, 8.0))
    assert name == "shifted" and np.array_equal(applied, [0.0, 1.0])


def test_then_a_scaled_first_command():
    applied, name = escalation((2.72, 5.0), (1.0, 0.0), (1.0, 0.0))
    assert name == "scaled" and np.array_equal(applied, [0.75, 0.0])


def test_then_stopping():
    applied, name = escalation((2.55, 5.0), (1.0, 0.0), (1.0, 0.0))
    assert name == "stop" and np.array_equal(applied, [0.0, 0.0])


def test_a_broken_induction_is_counted_unresolved_and_the_least_unsafe_is_applied():
    guard = guard_for([(2.0, 5.0), (2.6, 5.0)], [(0, 0), (0, 0)])
    guard.team.commit(0, np.array([1.0, 0.0]))  # robot 0 steps into robot 1 unchecked
    prob = problem(np.array([2.6, 5.0]), np.array([2.0, 5.0]))
    sol = np.tile([-1.0, 0.0], (8, 1))
    applied = guard.filter(1, prob, sol, sol, CostWeights(), lambda s, w: None)
    assert guard.statistics()["safety_resolutions"]["unresolved"] == 1
    assert applied[0, 0] >= 0  # it backs away as far as the candidates allow: stop


# -------------------------------------------------------------- the induction


@st.composite
def teams(draw):
    n = draw(st.integers(2, 6))
    points = []
    for _ in range(n):
        p = np.array(draw(st.tuples(*[st.floats(0.25, 3.0)] * 2)))
        assume(all(np.hypot(*(p - q)) >= 2 * R for q in points))  # contact-free start
        points.append(p)
    vel = st.tuples(*[st.floats(-1.0, 1.0)] * 2)
    velocities = np.array(draw(st.lists(vel, min_size=n, max_size=n)))
    live = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    plans = np.array(draw(st.lists(st.lists(vel, min_size=3, max_size=3), min_size=n, max_size=n)))
    return np.array(points), velocities * live[:, None], live, plans


@settings(max_examples=150, deadline=None)
@given(teams())
def test_the_applied_first_steps_of_a_whole_team_keep_every_limit(team):
    """Random starts, coasts, parked robots and adversarial plans (solution, shifted,
    re-solve): the team's applied steps, sampled in time from the physics' model, keep
    every pair at its limit min(0.53 m, stop distance) and every robot inside the walls."""
    positions, velocities, live, plans = team
    guard = guard_for(positions, velocities, live)
    coasts, limits = guard._coasts.copy(), guard.team.limits.copy()
    applied = np.zeros_like(positions)
    for i in np.flatnonzero(live):
        sol, shift, again = (np.tile(p, (8, 1)) for p in plans[i])
        prob = problem(positions[i], positions[i] + 5 * plans[i, 0])
        applied[i] = guard.filter(i, prob, sol, shift, CostWeights(), lambda s, w, a=again: a)[0]
    assert guard.statistics()["safety_resolutions"]["unresolved"] == 0
    paths = [sampled_path(positions[k], coasts[k], applied[k]) for k in range(len(positions))]
    for a in range(len(paths)):
        stop = sampled_path(positions[a], coasts[a], np.zeros(2))  # never worse than stopping
        assert (paths[a] >= np.minimum(INSET, stop.min(axis=0)) - 1e-9).all()
        assert (paths[a] <= np.maximum(10 - INSET, stop.max(axis=0)) + 1e-9).all()
        for b in range(a + 1, len(paths)):
            gap = np.hypot(*(paths[a] - paths[b]).T).min()
            assert gap >= limits[a, b] - 1e-6  # sampled: ≥ the exact polyline distance


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 6))
def test_adversarial_teams_never_touch_over_many_cycles(seed, n):
    """Robots 0.53 m apart in a 3 m box, every one pushing straight at another robot or a
    wall every cycle: over 15 cycles no two centres come within 2·R, none within R of a
    wall (the physics' coast included)."""
    rng = np.random.default_rng(seed)
    positions = np.array([[0.5 + 0.6 * k, 0.5 + 0.6 * (k % 2)] for k in range(n)])
    coast = np.zeros_like(positions)
    corridor = SimpleNamespace(  # what the guard reads of a scenario: a 4 x 1.5 m corridor
        dt=DT, physics_substeps=N_SUB, robot_radius=R, workspace=(4.0, 1.5), n_robots=n
    )
    guard = SafetyGuard(SafetyConfig(), corridor)
    for _cycle in range(15):
        mean_velocity = ((N_SUB - 1) * coast + guard._coasts) / N_SUB  # as observed
        guard.begin(positions, mean_velocity, np.ones(n, bool))
        assert np.allclose(guard._coasts, coast)
        applied = np.zeros_like(positions)
        for i in range(n):
            target = positions[rng.integers(n)] if rng.random() < 0.7 else rng.uniform(-1, 5, 2)
            push = np.clip((target - positions[i]) * 10, -1, 1)
            sol = np.tile(push, (8, 1))
            prob = problem(positions[i], target)
            applied[i] = guard.filter(i, prob, sol, -sol, CostWeights(), lambda s, w: None)[0]
        paths = [sampled_path(positions[k], coast[k], applied[k]) for k in range(n)]
        for a in range(n):
            assert (paths[a] > R).all() and (paths[a] < [4.0 - R, 1.5 - R]).all()
            for b in range(a + 1, n):
                assert np.hypot(*(paths[a] - paths[b]).T).min() > 2 * R
        velocity_after = (N_SUB * applied - coast) / (N_SUB - 1)
        positions, coast = positions + DT * applied, velocity_after


# ------------------------------------------------------------------ closed loop


@pytest.mark.parametrize("enabled", [False, True])
def test_a_swap_with_a_blind_cost_touches_only_without_the_check(enabled):
    """With the robot penalty off, two robots swapping head-on drive into each other;
    the check alone keeps them apart."""
    env = fixed_env([(2.0, 5.0), (8.0, 5.05)], [(8.0, 5.0), (2.0, 5.05)], max_steps=150)
    policy = RiskBoundedMPC(weights=CostWeights(robot=0.0), safety=SafetyConfig(enabled=enabled))
    obs, _ = env.reset(seed=0)
    policy.reset(env, 0)
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
    metrics, stats = env.unwrapped.episode_metrics(), policy.statistics()
    if enabled:
        assert metrics.collisions_robot == 0 and stats["safety_interventions"] > 0
        assert metrics.min_d_rr_m >= LIMIT - 1e-3
    else:
        assert metrics.collisions_robot > 0 and stats["safety_interventions"] == 0


def test_the_same_seed_gives_the_same_interventions():
    runs = []
    for _ in range(2):
        env = riskenv.parallel_env(riskenv.scenarios.get("crossing").replace(max_steps=60))
        policy = RiskBoundedMPC()
        obs, _ = env.reset(seed=3)
        policy.reset(env, 3)
        while env.agents:
            obs, *_ = env.step(policy.act(obs))
        runs.append(policy.statistics())
    assert runs[0]["safety_events"] == runs[1]["safety_events"]
    assert runs[0]["safety_interventions"] > 0 and not math.isnan(runs[0]["obstacle_reports"])


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"contact_margin": -0.1}, r"safety contact_margin must be a number >= 0, got -0.1"),
        ({"wall_margin": "0"}, r"safety wall_margin must be a number >= 0, got '0'"),
        ({"continuation": 0.5}, r"safety continuation must be a number >= 1, got 0.5"),
        ({"scales": (0.5, 1.5)}, r"safety scales must lie in \(0, 1\), got \(0.5, 1.5\)"),
        ({"enabled": 1}, r"safety enabled must be True or False, got 1"),
    ],
)
def test_bad_safety_configuration_is_named(options, message):
    with pytest.raises(ValueError, match=message):
        SafetyConfig(**options)
    with pytest.raises(ValueError, match=r"MPC safety must be a SafetyConfig, got 3"):
        RiskBoundedMPC(safety=3)


def test_team_check_limits_are_symmetric_and_never_above_the_contact_limit():
    rng = np.random.default_rng(4)
    team = TeamCheck(
        rng.uniform(0, 3, (6, 2)), rng.uniform(-1, 1, (6, 2)), dt=DT, substeps=N_SUB,
        distance=LIMIT, lower=np.full(2, INSET), upper=np.full(2, 10 - INSET),
    )  # fmt: skip
    assert np.array_equal(team.limits, team.limits.T) and (team.limits <= LIMIT).all()


def obstacle_problem(position, obstacle, r_safe=0.9):
    return PlanningProblem(
        position=position, goal=np.array([8.0, 5.0]), last_command=np.zeros(2), dt=DT,
        obstacle_means=np.tile(obstacle, (8, 1, 1)), r_safe=np.full((8, 1), r_safe),
        others=np.zeros((0, 8, 2)), r_rr=0.6, lower=np.full(2, 0.3), upper=np.full(2, 9.7),
    )  # fmt: skip


def test_obstacles_are_reported_not_blocked_and_unavoidable_is_counted_apart():
    assert obstacle_clearance(
        obstacle_problem(np.array([2.0, 5.0]), [[3.0, 5.0]]), np.array([1.0, 0.0])
    ) == pytest.approx(0.8 - 0.9)  # p_1 = (2.2, 5) is 0.8 m from μ_1, R_safe 0.9
    guard = guard_for([(2.0, 5.0)], [(0.0, 0.0)])
    east = np.tile([1.0, 0.0], (8, 1))
    ahead = obstacle_problem(np.array([2.0, 5.0]), [[3.0, 5.0]])  # stopping keeps R_safe
    applied = guard.filter(0, ahead, east, east, CostWeights(), lambda s, w: None)
    assert np.array_equal(applied[0], [1.0, 0.0])  # a report, not a block
    guard.begin(np.array([[2.2, 5.0]]), np.array([[1.0, 0.0]]), np.ones(1, bool))
    on_top = obstacle_problem(np.array([2.2, 5.0]), [[2.4, 5.0]])  # nothing keeps R_safe
    guard.filter(0, on_top, east, east, CostWeights(), lambda s, w: None)
    stats = guard.statistics()
    assert (stats["obstacle_reports"], stats["unavoidable"], stats["safety_interventions"]) == (
        2,
        1,
        0,
    )
