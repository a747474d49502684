"""The solver seam: the compiled projected Newton against scipy's L-BFGS-B, budgets, errors."""

import dataclasses
import re

import numpy as np
import pytest
from test_cost import problem, random_case

import controllers.solver as solver_module
from controllers import SOLVERS, CostWeights, SolveResult, cost, cost_and_gradient, rollout, solve
from controllers.solver import _hessian_kernel

W = CostWeights()
N = 8
ZERO = np.zeros((N, 2))
WALLS = {"lower": (0.3, 0.3), "upper": (9.7, 9.7)}


def both(pr, start=ZERO, v_max=1.0, **keywords) -> dict[str, SolveResult]:
    return {s: solve(pr, W, start, v_max=v_max, solver=s, **keywords) for s in SOLVERS}


def free_space():
    return problem((1.0, 5.0), (4.0, 5.0), horizon=N, **WALLS)


def obstacle_in_the_way():
    return problem((1.0, 5.0), (4.0, 5.0), horizon=N, obstacles=[(2.2, 5.05)], **WALLS)


def far_goal():  # every command wants more than v_max = 0.5 along both axes
    return problem((1.0, 1.0), (9.0, 9.0), horizon=N, **WALLS)


def on_a_centre():  # the robot stands on the obstacle's predicted centre at every step
    return problem((3.0, 5.0), (6.0, 5.0), horizon=N, obstacles=[(3.0, 5.0)], **WALLS)


CASES = {
    "free space": (free_space, 1.0),
    "a still obstacle in the way": (obstacle_in_the_way, 1.0),
    "active bounds": (far_goal, 0.5),
    "a robot on a predicted centre": (on_a_centre, 1.0),
}


@pytest.mark.parametrize("case", CASES)
def test_newton_reaches_scipys_cost_or_lower_within_the_bounds(case):
    make, v_max = CASES[case]
    pr = make()
    results = both(pr, v_max=v_max)
    newton, scipy = results["newton"], results["scipy"]
    assert newton.cost <= 1.005 * scipy.cost
    for result in results.values():
        assert result.commands.shape == (N, 2)
        assert np.all(np.abs(result.commands) <= v_max)
        assert result.cost == pytest.approx(cost(result.commands, pr, W), rel=1e-12)
        assert result.evaluations >= result.iterations >= 1
    assert newton.outcome == "converged"
    assert newton.iterations <= 18


def test_free_space_is_one_newton_step_to_the_minimiser_of_the_quadratic():
    pr = problem((1.0, 5.0), (1.3, 5.1), horizon=N, **WALLS)  # no bound or penalty acts
    _, g0 = cost_and_gradient(ZERO, pr, W)
    columns = [cost_and_gradient(e, pr, W)[1] - g0 for e in np.eye(2 * N)]
    exact = np.linalg.solve(np.array(columns).T, -g0).reshape(N, 2)  # ∇J is affine here
    result = solve(pr, W, ZERO, v_max=1.0, solver="newton")
    np.testing.assert_allclose(result.commands, exact, atol=1e-9)
    assert result.iterations <= 2 and result.outcome == "converged"


def test_active_bounds_hold_exactly_and_the_plan_still_heads_for_the_goal():
    result = solve(far_goal(), W, ZERO, v_max=0.5, solver="newton")
    np.testing.assert_array_equal(result.commands, np.full((N, 2), 0.5))


def test_the_obstacle_is_passed_at_r_safe_and_on_a_centre_the_robot_leaves_it():
    pr = obstacle_in_the_way()
    path = rollout(solve(pr, W, ZERO, v_max=1.0).commands, pr)
    assert np.linalg.norm(path - (2.2, 5.05), axis=1).min() >= 0.9
    pr = on_a_centre()
    path = rollout(solve(pr, W, ZERO, v_max=1.0).commands, pr)
    assert np.all(np.isfinite(path)) and np.linalg.norm(path[-1] - (3.0, 5.0)) > 0.5


def test_the_same_problem_gives_bit_identical_commands():
    pr = obstacle_in_the_way()
    start = np.random.default_rng(0).uniform(-1, 1, (N, 2))
    first = solve(pr, W, start, v_max=1.0, solver="newton")
    for _ in range(3):
        again = solve(pr, W, start, v_max=1.0, solver="newton")
        np.testing.assert_array_equal(again.commands, first.commands)
        assert (again.cost, again.iterations, again.evaluations) == (
            first.cost,
            first.iterations,
            first.evaluations,
        )


@pytest.mark.parametrize("name", SOLVERS)
def test_one_iteration_stops_after_one_and_says_so(name):
    result = solve(obstacle_in_the_way(), W, ZERO, v_max=1.0, solver=name, max_iterations=1)
    assert result.iterations == 1 and result.outcome == "iteration cap"
    assert result.cost < cost(ZERO, obstacle_in_the_way(), W)


def test_the_evaluation_budget_is_a_cap_too():
    results = both(obstacle_in_the_way(), max_evaluations=3)
    assert {r.outcome for r in results.values()} == {"iteration cap"}
    assert results["newton"].evaluations == 3  # never over: checked before each evaluation
    assert results["scipy"].iterations == 1  # scipy checks maxfun after its line search


@pytest.mark.parametrize("name", SOLVERS)
def test_a_non_finite_cost_is_a_failure_that_returns_the_start(name):
    start = np.full((N, 2), 0.25)
    huge = CostWeights(goal=1e308)  # finite weights, but J = 1e308·||p − g||² overflows
    result = solve(free_space(), huge, start, v_max=1.0, solver=name)
    assert result.outcome == "failed" and np.isnan(result.cost)
    np.testing.assert_array_equal(result.commands, start)


def test_an_error_inside_a_solver_is_a_failure(monkeypatch):
    def broken(*args):
        raise ArithmeticError("solver exploded")

    monkeypatch.setattr(solver_module, "_solve_newton", broken)
    result = solve(free_space(), W, ZERO, v_max=1.0, solver="newton")
    assert result.outcome == "failed" and (result.iterations, result.evaluations) == (0, 0)


@pytest.mark.parametrize(
    ("keywords", "message"),
    [
        ({"start": np.zeros(2 * N)}, "start must have shape (8, 2) (the horizon N = 8), got (16,)"),
        ({"start": np.zeros((N - 1, 2))}, "start must have shape (8, 2) (the horizon N = 8), got (7, 2)"),
        ({"start": np.full((N, 2), np.nan)}, "start must be finite, got [[nan, nan], "),
        ({"solver": "ipopt"}, "solver must be one of ('newton', 'scipy'), got 'ipopt'"),
        ({"v_max": 0.0}, "v_max must be a finite number > 0, got 0.0"),
        ({"v_max": np.inf}, "v_max must be a finite number > 0, got inf"),
        ({"max_iterations": 0}, "max_iterations must be an integer >= 1, got 0"),
        ({"max_evaluations": 2.5}, "max_evaluations must be an integer >= 1, got 2.5"),
        ({"problem": "p"}, "problem must be a PlanningProblem, got str"),
        ({"weights": {"goal": 1}}, "weights must be a CostWeights, got {'goal': 1}"),
    ],
)  # fmt: skip
def test_bad_input_is_named(keywords, message):
    args = {"problem": free_space(), "weights": W, "start": ZERO, "v_max": 1.0, **keywords}
    with pytest.raises(ValueError, match=re.escape(message)):
        solve(args.pop("problem"), args.pop("weights"), args.pop("start"), **args)


def _hessian(u, pr, w, curvature):
    disc_w = np.where(pr._is_robot, w.robot, w.obstacle)
    return _hessian_kernel(
        np.ascontiguousarray(u.reshape(-1, 2)), pr.position, pr.goal, pr.dt, pr._discs,
        pr._radii, pr._metric, disc_w, pr._mid, pr._half,
        w.goal, w.terminal, w.effort, w.smooth, w.wall, curvature,
    )  # fmt: skip


def _elliptic(pr, seed):
    """The problem with a random symmetric positive definite metric per obstacle disc."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.0, 1.0, (*pr.r_safe.shape, 2, 2))
    metric = a @ np.swapaxes(a, -1, -2) + 0.3 * np.eye(2)
    return dataclasses.replace(pr, obstacle_metric=metric)


@pytest.mark.parametrize("seed", range(20))
def test_the_exact_hessian_matches_central_differences_of_the_gradient(seed):
    u, pr, w = random_case(seed)
    pr = _elliptic(pr, seed)
    step = 1e-6
    numeric = np.array(
        [
            (cost_and_gradient(u + step * e, pr, w)[1] - cost_and_gradient(u - step * e, pr, w)[1])
            / (2 * step)
            for e in np.eye(u.size)
        ]
    )
    exact = _hessian(u, pr, w, True)
    np.testing.assert_allclose(exact, numeric, rtol=1e-4, atol=1e-4 * np.abs(numeric).max())


@pytest.mark.parametrize("seed", range(20))
def test_the_gauss_newton_hessian_is_symmetric_positive_semidefinite(seed):
    u, pr, w = random_case(seed)
    gauss_newton = _hessian(u, _elliptic(pr, seed), w, False)
    np.testing.assert_array_equal(gauss_newton, gauss_newton.T)
    assert np.linalg.eigvalsh(gauss_newton).min() > -1e-9
