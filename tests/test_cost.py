"""The MPC cost (paper §3.5): hand values, the exact gradient, shapes and a solver smoke test."""

import math
import re

import numpy as np
import pytest
from conftest import DT, problem
from scipy.optimize import minimize

from controllers.cost import (
    CostWeights,
    PlanningProblem,
    cost,
    cost_and_gradient,
    rollout,
)


def central_differences(u: np.ndarray, pr: PlanningProblem, w: CostWeights) -> np.ndarray:
    step = 1e-6
    grad = np.empty_like(u)
    for k in range(u.size):
        du = np.zeros_like(u)
        du[k] = step
        grad[k] = (cost(u + du, pr, w) - cost(u - du, pr, w)) / (2 * step)
    return grad


def random_case(seed: int) -> tuple[np.ndarray, PlanningProblem, CostWeights]:
    """Random commands and a problem whose discs and walls lie both inside and outside."""
    rng = np.random.default_rng(seed)
    n, m, r = int(rng.integers(1, 9)), int(rng.integers(0, 6)), int(rng.integers(0, 4))
    p0 = rng.uniform(1.0, 4.0, 2)
    u = rng.uniform(-1.0, 1.0, (n, 2))
    path = p0 + DT * np.cumsum(u, axis=0)

    def around(radius: np.ndarray, count: int) -> np.ndarray:
        """Centres at 0.05–2 radii from the planned positions: half inside, half out."""
        angle = rng.uniform(0.0, 2 * math.pi, (n, count))
        dist = rng.uniform(0.05, 2.0, (n, count)) * radius
        offset = dist[..., None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        return path[:, None, :] + offset

    r_safe = rng.uniform(0.75, 1.5, (n, m))
    r_rr = float(rng.uniform(0.5, 0.7))
    pr = PlanningProblem(
        position=p0,
        goal=rng.uniform(0.0, 5.0, 2),
        last_command=rng.uniform(-1.0, 1.0, 2),
        dt=DT,
        obstacle_means=around(r_safe, m),
        r_safe=r_safe,
        others=around(np.full((n, r), r_rr), r).transpose(1, 0, 2),
        r_rr=r_rr,
        lower=p0 - rng.uniform(0.0, 0.6, 2),
        upper=p0 + rng.uniform(0.0, 0.6, 2),
    )
    scale = rng.uniform(0.5, 2.0, 7)  # distinct obstacle and robot weights too
    w = CostWeights(*(scale * [1.0, 5.0, 0.05, 0.2, 400.0, 400.0, 400.0]))
    return u.ravel(), pr, w


SEEDS = range(50)


@pytest.mark.parametrize("seed", SEEDS)
def test_gradient_matches_central_differences(seed):
    u, pr, w = random_case(seed)
    _, grad = cost_and_gradient(u, pr, w)
    assert grad.shape == (u.size,)
    numeric = central_differences(u, pr, w)
    assert np.linalg.norm(grad - numeric) / np.linalg.norm(grad) < 1e-5


def test_random_cases_exercise_every_penalty_both_inside_and_outside():
    obstacles_in = obstacles_out = robots_in = robots_out = walls_in = walls_out = 0
    for seed in SEEDS:
        u, pr, _ = random_case(seed)
        p = pr.position + DT * np.cumsum(u.reshape(-1, 2), axis=0)
        d_obs = np.linalg.norm(p[:, None, :] - pr.obstacle_means, axis=-1)
        d_rob = np.linalg.norm(p[None] - pr.others, axis=-1)
        outside = (p < pr.lower) | (p > pr.upper)
        obstacles_in += (d_obs < pr.r_safe).sum()
        obstacles_out += (d_obs > pr.r_safe).sum()
        robots_in += (d_rob < pr.r_rr).sum()
        robots_out += (d_rob > pr.r_rr).sum()
        walls_in += outside.sum()
        walls_out += (~outside).sum()
    counts = [obstacles_in, obstacles_out, robots_in, robots_out, walls_in, walls_out]
    assert min(counts) >= 20, counts


def test_hand_value_and_gradient_of_one_step_with_nothing_around():
    # p_1 = (1, 2) + 0.2·(1, −0.5) = (1.2, 1.9); p_1 − g = (−1.8, 0.9), ||·||² = 4.05.
    w = CostWeights(goal=1.0, terminal=5.0, effort=0.05, smooth=0.2)
    pr = problem((1.0, 2.0), (3.0, 1.0), last_command=(0.5, 0.0))
    value, grad = cost_and_gradient(np.array([1.0, -0.5]), pr, w)
    # goal 4.05 + terminal 5·4.05 + effort 0.05·1.25 + smooth 0.2·(0.5² + 0.5²)
    assert value == pytest.approx(4.05 + 20.25 + 0.0625 + 0.1, abs=1e-12)
    # Δt·2·(1 + 5)·(−1.8, 0.9) + 2·0.05·u + 2·0.2·(u − u_{−1})
    np.testing.assert_allclose(grad, [-4.32 + 0.1 + 0.2, 2.16 - 0.05 - 0.2], atol=1e-12)


def test_rollout_of_a_hand_sequence_from_either_shape():
    pr = problem((1.0, 2.0), horizon=3)
    u = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
    expected = [[1.2, 2.0], [1.2, 2.2], [1.0, 2.0]]
    np.testing.assert_allclose(rollout(u, pr), expected, atol=1e-12)
    np.testing.assert_allclose(rollout(u.ravel(), pr), expected, atol=1e-12)


def test_obstacle_penalty_of_a_robot_0_3_m_inside_r_safe():
    # Robot and goal at the origin, u = 0: only the obstacle acts, d = 0.7, R_safe = 1.0.
    pr = problem(obstacles=[(0.7, 0.0)], r_safe=1.0)
    value, grad = cost_and_gradient(np.zeros(2), pr, CostWeights(obstacle=400.0))
    assert value == pytest.approx(400.0 * 0.09, abs=1e-12)
    # dJ/du = Δt·(−2·400·0.3)·(p − μ)/d = 0.2·240·(1, 0): descending moves away (−x).
    np.testing.assert_allclose(grad, [48.0, 0.0], atol=1e-12)


def test_every_horizon_step_inside_r_safe_adds_its_penalty():
    pr = problem(horizon=8, obstacles=[(0.7, 0.0)], r_safe=1.0)
    value = cost(np.zeros(16), pr, CostWeights(obstacle=400.0))
    assert value == pytest.approx(8 * 400.0 * 0.09, abs=1e-9)


def test_robot_and_wall_penalties_by_hand():
    # Other robot 0.5 m away with R_rr 0.6; p 0.1 m below lower.x and 0.2 m above upper.y.
    w = CostWeights(robot=300.0, wall=50.0)
    robots = problem(others=[(0.0, 0.5)], r_rr=0.6)
    assert cost(np.zeros(2), robots, w) == pytest.approx(300.0 * 0.01, abs=1e-12)
    walls = problem(lower=(0.1, -1.0), upper=(1.0, -0.2))
    value, grad = cost_and_gradient(np.zeros(2), walls, w)
    assert value == pytest.approx(50.0 * (0.01 + 0.04), abs=1e-12)
    np.testing.assert_allclose(grad, [DT * 2 * 50.0 * -0.1, DT * 2 * 50.0 * 0.2], atol=1e-12)


@pytest.mark.parametrize("excess", [1e-3, 0.3])
@pytest.mark.parametrize(("axis", "side"), [(0, "lower"), (1, "lower"), (0, "upper"), (1, "upper")])
def test_wall_penalty_of_one_axis_and_side(excess, axis, side):
    # p = (0, 0) lies `excess` beyond one wall; the other three walls are 1 m away.
    lower, upper = np.full(2, -1.0), np.full(2, 1.0)
    (lower if side == "lower" else upper)[axis] = excess if side == "lower" else -excess
    value, grad = cost_and_gradient(np.zeros(2), problem(lower=lower, upper=upper))
    assert value == pytest.approx(400.0 * excess**2, rel=1e-12)
    expected = np.zeros(2)
    expected[axis] = DT * 2 * 400.0 * excess * (-1 if side == "lower" else 1)
    np.testing.assert_allclose(grad, expected, rtol=1e-12)


def test_obstacle_and_robot_weights_apply_to_their_own_discs():
    pr = problem(obstacles=[(0.9, 0.0)], r_safe=1.0, others=[(0.0, -0.5)], r_rr=0.6)
    w = CostWeights(obstacle=100.0, robot=300.0)
    assert cost(np.zeros(2), pr, w) == pytest.approx(100.0 * 0.01 + 300.0 * 0.01, abs=1e-12)


@pytest.mark.parametrize("gap", [1e-3, 0.2])
def test_penalties_vanish_outside_the_radii_and_act_inside(gap):
    u = np.array([0.3, -0.2, 0.5, 0.1])
    base = problem((0.0, 0.0), (2.0, 1.0), horizon=2)
    p = rollout(u, base)
    obstacle, robot = np.array([1.0, 1.0]), np.array([-0.5, 0.2])

    def around(r_safe: float, r_rr: float, lo, hi) -> PlanningProblem:
        args = dict(obstacles=[obstacle], r_safe=r_safe, others=[robot], r_rr=r_rr)
        return problem((0.0, 0.0), (2.0, 1.0), horizon=2, lower=lo, upper=hi, **args)

    # Radii `gap` short of the nearest planned position, walls `gap` beyond the path.
    d_obs = np.linalg.norm(p - obstacle, axis=1).min()
    d_rob = np.linalg.norm(p - robot, axis=1).min()
    lo, hi = p.min(axis=0) - gap, p.max(axis=0) + gap
    value, grad = cost_and_gradient(u, around(d_obs - gap, d_rob - gap, lo, hi))
    expected_value, expected_grad = cost_and_gradient(u, base)
    assert value == expected_value
    np.testing.assert_array_equal(grad, expected_grad)
    # Radii `gap` too long, and both positions `gap` or more below the lower wall on both
    # axes: each disc adds at least w·gap², the walls 2 steps × 2 axes of w·gap² each.
    lo = p.max(axis=0) + gap
    value = cost(u, around(d_obs + gap, d_rob + gap, lo, lo + 1.0))
    assert value >= expected_value + 0.99 * (400.0 + 400.0 + 4 * 400.0) * gap**2


@pytest.mark.parametrize("angle", np.linspace(0.0, 2 * math.pi, 7, endpoint=False))
def test_obstacle_gradient_pushes_the_robot_away(angle):
    # N = 8, u = 0: every p_i sits at the origin, 0.4 m from an obstacle with R_safe 1.0.
    direction = np.array([math.cos(angle), math.sin(angle)])
    pr = problem(horizon=8, obstacles=[0.4 * direction])
    _, grad = cost_and_gradient(np.zeros(16), pr, CostWeights(goal=0.0, terminal=0.0))
    descent = -grad.reshape(8, 2)
    cosine = descent @ -direction / np.linalg.norm(descent, axis=1)
    np.testing.assert_allclose(cosine, 1.0, atol=1e-12)
    # Earlier commands move more of the horizon: their push is larger (Δt·(N − k)·…).
    assert np.all(np.diff(np.linalg.norm(descent, axis=1)) < 0)


def test_robot_exactly_on_a_predicted_centre_stays_finite():
    pr = problem(obstacles=[(0.0, 0.0)], r_safe=1.0)
    value, grad = cost_and_gradient(np.zeros(2), pr, CostWeights(obstacle=400.0))
    assert value == pytest.approx(400.0, abs=1e-12)
    assert np.all(np.isfinite(grad))


def test_cost_matches_cost_and_gradient_and_leaves_u_untouched():
    u, pr, w = random_case(3)
    before = u.copy()
    value, _ = cost_and_gradient(u, pr, w)
    assert cost(u, pr, w) == value
    np.testing.assert_array_equal(u, before)


@pytest.mark.parametrize(("m", "r"), [(0, 0), (0, 2), (3, 0)])
def test_no_obstacles_or_no_robots_work(m, r):
    pr = problem(
        (0.0, 0.0), (1.0, 1.0), horizon=4, obstacles=[(0.3, 0.0)] * m, others=[(0.0, 0.3)] * r
    )
    assert pr.horizon == 4
    assert pr.obstacle_means.shape == (4, m, 2) and pr.others.shape == (r, 4, 2)
    value, grad = cost_and_gradient(np.full(8, 0.5), pr)
    assert math.isfinite(value) and grad.shape == (8,)
    alone = problem((0.0, 0.0), (1.0, 1.0), horizon=4)
    assert (value > cost(np.full(8, 0.5), alone)) == (m + r > 0)


GOOD = dict(
    position=np.zeros(2),
    goal=np.ones(2),
    last_command=np.zeros(2),
    dt=DT,
    obstacle_means=np.zeros((8, 2, 2)),
    r_safe=np.ones((8, 2)),
    others=np.zeros((3, 8, 2)),
    r_rr=0.6,
    lower=np.zeros(2),
    upper=np.ones(2),
)


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("position", np.zeros(3), "position must have shape (2,), got (3,)"),
        ("goal", np.zeros((1, 2)), "goal must have shape (2,), got (1, 2)"),
        ("last_command", np.zeros(1), "last_command must have shape (2,), got (1,)"),
        (
            "obstacle_means",
            np.zeros((8, 2)),
            "obstacle_means must have shape (N, M, 2), N >= 1, got (8, 2)",
        ),
        (
            "obstacle_means",
            np.zeros((0, 2, 2)),
            "obstacle_means must have shape (N, M, 2), N >= 1, got (0, 2, 2)",
        ),
        ("r_safe", np.ones((8, 3)), "r_safe must have shape (N, M) = (8, 2), got (8, 3)"),
        (
            "others",
            np.zeros((3, 7, 2)),
            "others must have shape (R, N, 2) = (3, 8, 2), got (3, 7, 2)",
        ),
        ("others", np.zeros((8, 2)), "others must have shape (R, N, 2) = (R, 8, 2), got (8, 2)"),
        ("lower", np.zeros(3), "lower must have shape (2,), got (3,)"),
        ("upper", np.zeros(()), "upper must have shape (2,), got ()"),
        ("goal", np.array([0.0, math.nan]), "goal must be finite, got [0.0, nan]"),
        ("dt", 0.0, "dt must be a finite number > 0, got 0.0"),
        ("r_rr", -0.1, "r_rr must be a finite number >= 0, got -0.1"),
        ("r_safe", -np.ones((8, 2)), "r_safe must be >= 0"),
        ("lower", np.full(2, 2.0), "lower must not exceed upper, got [2. 2.] and [1. 1.]"),
    ],
)
def test_a_bad_problem_raises_naming_the_array(name, value, message):
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        PlanningProblem(**{**GOOD, name: value})


def test_a_good_problem_is_frozen_and_read_only():
    pr = PlanningProblem(**GOOD)
    assert pr.horizon == 8
    with pytest.raises(ValueError, match="read-only"):
        pr.goal[0] = 5.0
    assert GOOD["goal"].flags.writeable  # the caller's array was copied, not frozen


@pytest.mark.parametrize("u", [np.zeros(15), np.zeros((8, 3)), np.zeros((2, 4, 2))])
def test_commands_of_the_wrong_shape_raise(u):
    pr = PlanningProblem(**GOOD)
    with pytest.raises(
        ValueError, match=re.escape(f"u must have shape (8, 2) or (16,), got {u.shape}")
    ):
        cost_and_gradient(u, pr)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, "1", True])
@pytest.mark.parametrize("field", ["goal", "smooth", "obstacle", "wall"])
def test_weights_must_be_finite_and_non_negative(field, bad):
    with pytest.raises(ValueError, match=f"CostWeights {field} .* got {re.escape(repr(bad))}$"):
        CostWeights(**{field: bad})


def solve(pr: PlanningProblem) -> np.ndarray:
    n = pr.horizon
    result = minimize(
        cost_and_gradient,
        np.zeros(2 * n),
        args=(pr, CostWeights()),
        jac=True,
        method="L-BFGS-B",
        bounds=[(-1.0, 1.0)] * (2 * n),
        options={"maxiter": 18},
    )
    assert np.all(np.abs(result.x) <= 1.0)
    return result.x


def test_solver_moves_a_free_robot_toward_its_goal():
    pr = problem((1.0, 5.0), (4.0, 5.0), horizon=8, lower=(0.3, 0.3), upper=(9.7, 9.7))
    p = rollout(solve(pr), pr)
    to_goal = np.linalg.norm(p - pr.goal, axis=1)
    assert to_goal[-1] < 3.0 - 1.0
    assert np.all(np.diff(to_goal) < 0)


@pytest.mark.parametrize("offset", [0.0, 0.05])
def test_solver_keeps_clear_of_an_obstacle_on_the_way(offset):
    obstacle = (2.2, 5.0 + offset)
    pr = problem(
        (1.0, 5.0),
        (4.0, 5.0),
        horizon=8,
        obstacles=[obstacle],
        r_safe=1.0,
        lower=(0.3, 0.3),
        upper=(9.7, 9.7),
    )
    free = rollout(solve(problem((1.0, 5.0), (4.0, 5.0), horizon=8)), pr)
    assert np.linalg.norm(free - obstacle, axis=1).min() < 0.5  # without it: straight through
    p = rollout(solve(pr), pr)
    assert np.linalg.norm(p - obstacle, axis=1).min() >= 0.9 * 1.0
    assert np.linalg.norm(p[-1] - pr.goal) < 3.0  # still progresses
    if offset:  # an obstacle a little above the line is passed below it
        assert p[-1, 1] < 5.0 - 0.5
