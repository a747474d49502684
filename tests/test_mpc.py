"""The risk-bounded MPC as a policy: configuration, avoidance, closed loop, fallback."""

import numpy as np
import pytest
from conftest import fixed_env, problem

import controllers.mpc as mpc_module
import controllers.solver as solver_module
import controllers.warm_starts as warm_starts
import riskenv
from controllers import SOLVERS, CostWeights, MPCConfig, RiskBoundedMPC
from riskenv.envs import registry
from riskenv.episodes.loop import run_episode
from riskenv.episodes.records import EpisodeTask


def run(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    actions = []
    while env.agents:
        act = policy.act(obs)
        actions.append(act)
        obs, *_ = env.step(act)
    return env.episode_metrics(), actions


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"alpha": 1.5}, r"alpha must lie in \(0, 1\), got 1.5"),
        ({"alpha": 0.0}, r"alpha must lie in \(0, 1\), got 0.0"),
        ({"horizon": 0}, r"MPC horizon must be an integer >= 1, got 0"),
        ({"max_iterations": -3}, r"MPC max_iterations must be an integer >= 1, got -3"),
        (
            {"inflation": "max"},
            r"MPC inflation must be one of \('risk', 'ellipse', 'mean'\), got 'max'",
        ),
        ({"horizon": 2.5}, r"MPC horizon must be an integer >= 1, got 2.5"),
        ({"wall_margin": "0.1"}, r"MPC wall_margin must be a number >= 0, got '0.1'"),
        ({"weights": {"goal": 1.0}}, r"MPC weights must be a CostWeights, got \{'goal': 1.0\}"),
        ({"solver": "ipopt"}, r"MPC solver must be one of \('newton', 'scipy'\), got 'ipopt'"),
        ({"horizn": 8}, r"unknown RiskBoundedMPC option\(s\) 'horizn'; options are: alpha, belief"),
    ],
)
def test_bad_configuration_is_named(options, message):
    with pytest.raises(ValueError, match=message):
        RiskBoundedMPC(**options)


def test_defaults_are_the_papers_and_it_is_registered():
    cfg = MPCConfig()
    assert (cfg.alpha, cfg.horizon, cfg.max_iterations) == (0.95, 8, 18)
    assert MPCConfig(horizon=np.int64(6)).horizon == 6
    policy = registry.make("mpc", alpha=0.99)
    assert isinstance(policy, RiskBoundedMPC) and policy.config.alpha == 0.99
    assert registry.accepts("mpc", "alpha")


def lone_robot_past_a_still_obstacle():
    return fixed_env([(1.5, 5.0)], [(8.5, 5.0)], obstacles=[(5.0, 5.1)], max_steps=150)


def test_a_robot_goes_around_a_still_obstacle_at_r_safe_and_a_larger_alpha_keeps_it_farther():
    clearance = {}
    for alpha in (0.90, 0.99):
        env, policy = lone_robot_past_a_still_obstacle(), RiskBoundedMPC(alpha=alpha)
        obs, _ = env.reset(seed=3)
        policy.reset(env, 3)
        margins = []
        while env.agents:
            obs, *_ = env.step(policy.act(obs))
            if not env.agents:
                break
            # The planned next position against the inflated disc the robot believes in:
            # its R_safe at step 1 around the predicted obstacle mean (paper §3.4).
            (disc,), (path,) = [
                [s for s in policy.overlays() if isinstance(s, t)]
                for t in (riskenv.Circle, riskenv.Polyline)
            ]
            margins.append(np.hypot(*np.subtract(path.points[0], disc.centre)) / disc.radius)
        metrics = env.episode_metrics()
        assert metrics.success and metrics.collisions == 0
        assert min(margins) >= 0.97  # soft penalty: at most 3% inside R_safe, by plan
        # True clearance is smaller by the belief's error (a still obstacle, a 0.6 m/s
        # velocity prior): measured ~0.9 R_safe; it still clears R_robot + R_obs + b_obs.
        assert metrics.min_d_ro_m >= 0.25 + 0.35 + 0.15
        clearance[alpha] = metrics.min_d_ro_m
    assert clearance[0.99] > clearance[0.90] + 0.05


def test_the_deterministic_inflation_comes_closer_than_the_risk_inflation():
    risk, _ = run(lone_robot_past_a_still_obstacle(), RiskBoundedMPC(alpha=0.95), seed=3)
    mean, _ = run(lone_robot_past_a_still_obstacle(), RiskBoundedMPC(inflation="mean"), seed=3)
    assert mean.success and risk.success
    assert risk.min_d_ro_m > mean.min_d_ro_m


def test_closed_loop_on_paper_3r2o_succeeds_without_collisions_and_replays():
    env = riskenv.parallel_env("paper-3r2o")
    policy = RiskBoundedMPC()
    first, actions_a = run(env, policy, seed=7)
    stats = policy.statistics()
    assert first.success and first.collisions == 0
    assert stats["solver_failures"] == 0
    n_solves = sum(len(a) for a in actions_a)
    assert len(stats["solve_times_s"]) == len(stats["iterations"]) == n_solves
    assert len(stats["solve_outcomes"]) == n_solves and "failed" not in stats["solve_outcomes"]
    assert set(stats["solve_outcomes"]) <= {"converged", "iteration cap", "stalled"}
    # the paper's cap of 18 per start, for each of the two warm starts
    assert max(stats["iterations"]) <= 18 * 2 and sum(stats["iterations"]) > 0
    second, actions_b = run(env, RiskBoundedMPC(), seed=7)
    np.testing.assert_equal(first.as_dict(), second.as_dict())
    for a, b in zip(actions_a, actions_b, strict=True):
        assert a.keys() == b.keys()
        for agent in a:
            np.testing.assert_array_equal(a[agent], b[agent])


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("failure", ["raises", "nan"])
def test_a_solver_failure_falls_back_to_the_shifted_plan_and_is_counted(
    monkeypatch, failure, solver
):
    env = riskenv.parallel_env("paper-3r2o", max_steps=5)
    policy = RiskBoundedMPC(solver=solver)
    obs, _ = env.reset(seed=0)
    policy.reset(env, 0)
    first = policy.act(obs)  # a real plan per robot
    plans = {a: policy._plans[int(a[-1])].copy() for a in first}
    if failure == "raises":

        def broken(*args):
            raise ValueError("solver exploded")

        monkeypatch.setattr(solver_module, f"_solve_{solver}", broken)
    else:  # finite weights whose goal term overflows to inf: a non-finite cost
        monkeypatch.setattr(policy, "_weights", lambda problem: CostWeights(goal=1e308))
    obs, *_ = env.step(first)
    fallback = policy.act({a: obs[a] for a in env.agents})
    stats = policy.statistics()
    assert stats["solver_failures"] == 3 and stats["solve_outcomes"][-3:] == ["failed"] * 3
    for agent in env.agents:
        np.testing.assert_array_equal(fallback[agent], plans[agent][1].astype(np.float32))


def test_the_solver_option_picks_the_solver_and_both_close_the_loop(monkeypatch):
    calls = []
    real = mpc_module.solve

    def spy(*args, **kwargs):
        calls.append(kwargs["solver"])
        return real(*args, **kwargs)

    monkeypatch.setattr(mpc_module, "solve", spy)
    for solver in SOLVERS:
        env = riskenv.parallel_env("paper-3r2o", max_steps=30)
        policy = RiskBoundedMPC(solver=solver)
        metrics, actions = run(env, policy, seed=7)
        stats = policy.statistics()
        assert metrics.collisions == 0 and stats["solver_failures"] == 0
        solves = sum(len(a) for a in actions)  # one or two starts per solve
        assert set(calls) == {solver} and solves <= len(calls) <= 2 * solves
        assert len(stats["evaluations"]) == solves
        assert all(e >= i for e, i in zip(stats["evaluations"], stats["iterations"], strict=True))
        calls.clear()
    assert MPCConfig().solver == "newton"


def test_it_offers_inflated_discs_and_planned_paths():
    env = riskenv.parallel_env("paper-5r4o")
    policy = RiskBoundedMPC(alpha=0.95)
    obs, _ = env.reset(seed=1)
    policy.reset(env, 1)
    policy.act(obs)
    shapes = policy.overlays()
    discs = [s for s in shapes if isinstance(s, riskenv.Circle)]
    paths = [s for s in shapes if isinstance(s, riskenv.Polyline)]
    assert len(discs) == 4 and len(paths) == 5
    assert all(d.radius > 0.75 for d in discs)  # R_robot + R_obs + b_obs + κσ_max
    assert all(len(p.points) == 8 for p in paths)
    with pytest.raises(RuntimeError, match=r"call reset\(env\) before act\(\)"):
        RiskBoundedMPC().act(obs)


@pytest.mark.parametrize("starts", [(), ("shifted", "shifted"), ("nope",), ("goal", "sideways")])
def test_bad_warm_starts_are_named(starts):
    with pytest.raises(
        ValueError,
        match=(
            r"MPC warm_starts must be distinct names from "
            r"\('shifted', 'goal', 'stop', 'left', 'right'\)"
        ),
    ):
        MPCConfig(warm_starts=starts)


def test_one_warm_start_may_be_given_by_name():
    assert MPCConfig(warm_starts="goal").warm_starts == ("goal",)
    assert MPCConfig().warm_starts == ("shifted", "stop", "left", "right")
    assert MPCConfig().side_trigger == "retreat"


def test_a_bad_side_trigger_is_named():
    with pytest.raises(
        ValueError,
        match=r"MPC side_trigger must be one of \('retreat', 'penalised'\), got 'always'",
    ):
        MPCConfig(side_trigger="always")


def _episode(scenario, seed, **options):
    task = EpisodeTask("mpc", 0.99, scenario, seed, options=tuple(options.items()))
    return run_episode(task)


def test_without_a_penalty_the_other_starts_are_skipped():
    """Free space: the first start's solution is the global minimum, so the default
    runs exactly as the paper's single start, solve for solve."""
    sc = riskenv.Scenario(n_robots=1, n_obstacles=0, max_steps=40)
    default, single = _episode(sc, 3), _episode(sc, 3, warm_starts=("shifted",))
    assert default.record.success and single.record.success
    np.testing.assert_array_equal(default.trajectory["robots"], single.trajectory["robots"])


def test_the_other_starts_find_the_way_round_two_obstacles():
    """paper-3r2o seed 7 at α 0.99: from its one start robot_2 keeps a detour round the
    top of the room (18 s); with the stop start it waits for the obstacles to pass."""
    sc = riskenv.scenarios.get("paper-3r2o")
    default, single = _episode(sc, 7), _episode(sc, 7, warm_starts=("shifted",))
    assert default.record.success and single.record.success
    assert default.record.time_to_finish_s <= 10.0 < single.record.time_to_finish_s


@pytest.mark.parametrize(
    ("name", "goal", "expected"),
    [
        ("goal", (3.0, 2.0), [1.0, 0.5]),
        ("left", (3.0, 2.0), [-0.5, 1.0]),
        ("right", (3.0, 2.0), [0.5, -1.0]),
        ("stop", (3.0, 2.0), [0.0, 0.0]),
        ("left", (1.1, 1.0), [0.0, 0.5]),
        ("right", (1.0, 1.0), [0.0, 0.0]),
    ],
)
def test_each_warm_start_heads_as_named(name, goal, expected):
    """From (1, 1) to the goal (3, 2): the way (2, 1), its faster axis at v_max = 1;
    left and right turn it by ±90° first: (−1, 2) and (1, −2). Within v_max·Δt of the
    goal a start covers the way in one step (0.1 m in 0.2 s: 0.5 m/s); at it, none."""
    start = warm_starts.warm_start(
        name, np.ones((8, 2)), problem((1.0, 1.0), goal, horizon=8), v_max=1.0
    )
    np.testing.assert_allclose(start, np.tile(expected, (8, 1)))


@pytest.mark.parametrize(
    ("step", "retreats"),
    [([-1.0, 0.0], True), ([1.0, -1.9], False), ([1.0, -2.1], True), ([-1.0, 2.0], False)],
)
def test_a_plan_retreats_when_it_moves_away_from_the_goal(step, retreats):
    """The way to the goal is (2, 1): a displacement d retreats when d·(2, 1) < 0, so
    (1, −1.9) (0.1) does not and (1, −2.1) (−0.1) does; straight across, (−1, 2), is 0."""
    commands = np.tile(step, (8, 1))
    assert warm_starts.retreats(commands, problem((1.0, 1.0), (3.0, 2.0), horizon=8)) is retreats


@pytest.mark.parametrize(
    ("trigger", "shifted", "solved"),
    [
        ("retreat", [0.5, 0.25], ["shifted", "stop"]),  # the best heads for the goal
        ("retreat", [-0.5, -0.25], ["shifted", "stop", "left", "right"]),  # it retreats
        ("penalised", [0.5, 0.25], ["shifted", "stop", "left", "right"]),
    ],
)
def test_the_side_starts_run_as_their_trigger_says(monkeypatch, trigger, shifted, solved):
    """A fake solver that returns its start, penalised (a cost far above the free
    part's): the shifted plan wins over standing still, so whether it retreats decides
    whether the side starts run, which they do either way under "penalised"."""
    starts = []

    def fake_solve(problem, weights, start, **_):
        starts.append(start.copy())
        cost = 1e6 * (1 + len(starts))  # the first start (shifted) is the cheapest
        return solver_module.SolveResult(start, cost, 1, 1, "iteration cap")

    policy = RiskBoundedMPC(side_trigger=trigger)
    policy.reset(fixed_env([(1.0, 1.0)], [(3.0, 2.0)]))  # its warm-up solves for real
    monkeypatch.setattr(mpc_module, "solve", fake_solve)
    room, plan = problem((1.0, 1.0), (3.0, 2.0), horizon=8), np.tile(shifted, (8, 1))
    commands = policy._solve(0, room, plan, CostWeights())
    np.testing.assert_array_equal(commands, plan)
    v_max = policy._scenario.v_max
    expected = [warm_starts.warm_start(n, plan, room, v_max=v_max) for n in solved]
    assert len(starts) == len(expected)
    for got, want in zip(starts, expected, strict=True):
        np.testing.assert_allclose(got, want)
    assert policy.statistics()["iterations"] == [len(solved)]


def test_the_side_starts_go_round_a_pair_it_cannot_pass_between():
    """paper-5r4o-lidar seed 97720 at α 0.99: from the paper's and the stop start alone
    robot 0 backs away before two obstacles into the corner, where they hit it and
    press it into the walls (docs/sensing.md); the default's side starts run once it
    retreats, and it goes round them: every robot arrives without a contact, as with
    the side starts run at every penalised solve."""
    sc = riskenv.scenarios.get("paper-5r4o-lidar")
    without = _episode(sc, 97720, warm_starts=("shifted", "stop"))
    default = _episode(sc, 97720)
    always = _episode(sc, 97720, side_trigger="penalised")
    assert without.record.collisions_wall > 0 and not without.record.success
    for run in (default, always):
        assert run.record.collisions == 0 and run.record.success


def test_belief_and_safety_may_be_given_as_mappings():
    """As the CLI's --option 'belief={model="cv"}' and 'safety={enabled=false}' give them."""
    config = MPCConfig(belief={"model": "cv"}, safety={"enabled": False})
    assert config.belief.model == "cv" and config.safety.enabled is False
    with pytest.raises(ValueError, match=r"MPC safety: unknown field\(s\) 'enabld'; fields are: "):
        MPCConfig(safety={"enabld": False})
    with pytest.raises(ValueError, match=r"MPC belief: unknown field\(s\) 'modl'; fields are: "):
        MPCConfig(belief={"modl": "cv"})
