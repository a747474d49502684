"""The MPC solvers behind one seam: :func:`solve` (paper §3.5, box-bounded commands).

Two solvers minimise the same cost (:mod:`controllers.cost`) under |u| <= v_max per
component, from the same warm start:

- ``"scipy"``: ``scipy.optimize.minimize(method="L-BFGS-B")`` with the analytic
  gradient, the paper's algorithm and the reference;
- ``"newton"``: a projected Newton method whose whole iteration loop is one numba
  function. Per iteration: the exact Hessian of the cost (16 × 16 for N = 8; the
  hinge² disc terms w·max(0, R − d)² contribute 2w·∇d∇dᵀ − 2w(R − d)·∇²d, indefinite
  deep inside a disc), or, where its free block is not positive definite, the
  Gauss–Newton one without the −2w(R − d)·∇²d curvature; a Cholesky solve on the free
  variables; on the ε-active bounds (Bertsekas 1982) a diagonally scaled gradient
  step; an Armijo backtracking line search (halving) along the projected path.

Chosen by measurement on the 1,809 problems ``benchmarks/bench_solver.py`` recorded
(seed 7, with the constant-velocity belief of the time), as share of J_newton / J_scipy
<= 1.005 / worst ratio / solves at the iteration cap: Gauss–Newton throughout 99.56% /
3.08 / 110; the exact Hessian with the Gauss–Newton fallback (this one) 99.67% / 1.65 /
81; that with the step capped at v_max 99.39% / 116 / 82; Gauss–Newton capped at 0.5
v_max 99.34% / 51 / 113; quadratic-interpolation backtracking 99.06% / 1.65 / 250;
Levenberg–Marquardt damping of the diagonal (λ₀ 0.3–3) 98.95–99.23% / 2.4–3.1, in 9–11
iterations instead of 6.
Newton needs about 6 iterations and 20 evaluations where L-BFGS-B needs 14 and 28, and
all of them run inside one compiled call: ~20× faster per solve. A compiled L-BFGS-B
was not built: Newton's gain is the iterations it saves, which compiling L-BFGS-B would
not. The worse costs left (0.3% of the problems) are other local minima of this
non-convex cost (passing an obstacle on its other side).

Both stop at the same tests as scipy's L-BFGS-B: the projected gradient's largest
component <= ``PGTOL`` (converged), a relative decrease <= ``FTOL`` (converged), an
iteration or evaluation budget reached (``"iteration cap"``, the paper's real-time
budget, not a failure), no decrease found by the line search (``"stalled"``; the finite
point is returned), a non-finite value or an error (``"failed"``; ``commands`` is the
start, unchanged, and ``cost`` is NaN).

Numba caches the compiled loop with :func:`controllers.cost._cost_kernel` linked in;
numba's cache does not notice an edit of ``cost.py`` alone, so after one delete
``controllers/__pycache__/solver*.nbi``/``.nbc`` (``tests/test_solver.py`` checks the
returned cost against :func:`controllers.cost.cost`, which fails on a stale cache).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import minimize

from controllers.cost import CostWeights, PlanningProblem, _cost_kernel, cost_and_gradient
from riskenv.checks import is_integer, is_number

SOLVERS = ("newton", "scipy")
DEFAULT_SOLVER = "newton"
OUTCOMES = ("converged", "iteration cap", "stalled", "failed")
MAX_EVALUATIONS = 100
"""Default cost-and-gradient evaluation budget per solve. The compiled solver checks it
before every evaluation; scipy (its ``maxfun``) after each line search, so it may
overshoot by one line search."""
PGTOL = 1e-5
"""Converged when max |x − P(x − ∇J)| <= PGTOL (scipy's L-BFGS-B default ``pgtol``)."""
FTOL = 1e7 * np.finfo(float).eps
"""Converged when (J_k − J_{k+1}) <= FTOL · max(|J_k|, |J_{k+1}|, 1) (scipy's default)."""
_ARMIJO = 1e-4  # sufficient-decrease constant of the line search
_BACKTRACKS = 20  # halvings of the step before the line search gives up ("stalled")
_EPS_ACTIVE = 1e-3  # ε of the ε-active set, as a fraction of v_max (Bertsekas 1982)
_STATUS = {0: "converged", 1: "iteration cap", 2: "stalled", 3: "failed"}


@dataclass(frozen=True, eq=False)
class SolveResult:
    """One solve: ``commands`` (N, 2) in m/s, ``cost`` J at them, ``iterations``,
    ``evaluations`` (of the cost and gradient) and ``outcome`` (one of ``OUTCOMES``)."""

    commands: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    outcome: str


def solve(
    problem: PlanningProblem,
    weights: CostWeights,
    start: np.ndarray,
    *,
    v_max: float,
    solver: str = DEFAULT_SOLVER,
    max_iterations: int = 18,
    max_evaluations: int = MAX_EVALUATIONS,
) -> SolveResult:
    """Minimise J(u) of ``problem`` under |u| <= ``v_max`` (m/s, per component) from
    ``start`` (N, 2) with ``solver``, within the iteration and evaluation budgets."""
    start = _check(problem, weights, start, v_max, solver, max_iterations, max_evaluations)
    run = _solve_newton if solver == "newton" else _solve_scipy
    try:
        return run(problem, weights, start, float(v_max), int(max_iterations), int(max_evaluations))
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return _failed(start, 0, 0)


def _check(problem, weights, start, v_max, solver, max_iterations, max_evaluations) -> np.ndarray:
    """The validated start as a fresh (N, 2) float array; ValueError naming a bad value."""
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if not isinstance(problem, PlanningProblem):
        raise ValueError(f"problem must be a PlanningProblem, got {type(problem).__name__}")
    if not isinstance(weights, CostWeights):
        raise ValueError(f"weights must be a CostWeights, got {weights!r}")
    if not (is_number(v_max) and v_max > 0):
        raise ValueError(f"v_max must be a finite number > 0, got {v_max!r}")
    for name, value in (("max_iterations", max_iterations), ("max_evaluations", max_evaluations)):
        if not (is_integer(value) and value >= 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    n = problem.horizon
    u = np.array(start, dtype=float)
    if u.shape != (n, 2):
        raise ValueError(f"start must have shape ({n}, 2) (the horizon N = {n}), got {u.shape}")
    if not np.isfinite(u).all():
        raise ValueError(f"start must be finite, got {u.tolist()}")
    return u


def _failed(start: np.ndarray, iterations: int, evaluations: int) -> SolveResult:
    return SolveResult(start.copy(), float("nan"), iterations, evaluations, "failed")


def _solve_scipy(problem, weights, start, v_max, max_iterations, max_evaluations) -> SolveResult:
    """L-BFGS-B through scipy (the reference); its status read as an outcome."""
    n = problem.horizon
    result = minimize(
        cost_and_gradient,
        start.ravel(),
        args=(problem, weights),
        jac=True,
        method="L-BFGS-B",
        bounds=[(-v_max, v_max)] * (2 * n),
        options={"maxiter": max_iterations, "maxfun": max_evaluations},
    )
    if not (np.isfinite(result.x).all() and np.isfinite(result.fun)):
        return _failed(start, int(result.nit), int(result.nfev))
    outcome = {0: "converged", 1: "iteration cap"}.get(int(result.status), "stalled")
    x = result.x.reshape(n, 2)
    return SolveResult(x, float(result.fun), int(result.nit), int(result.nfev), outcome)


def _solve_newton(problem, weights, start, v_max, max_iterations, max_evaluations) -> SolveResult:
    """The compiled projected Newton loop (:func:`_newton_kernel`)."""
    w = weights
    disc_w = np.where(problem._is_robot, w.robot, w.obstacle)
    u, value, iterations, evaluations, status = _newton_kernel(
        start, v_max, max_iterations, max_evaluations,
        problem.position, problem.goal, problem.last_command, problem.dt,
        problem._discs, problem._radii, problem._metric, disc_w, problem._mid, problem._half,
        w.goal, w.terminal, w.effort, w.smooth, w.wall,
    )  # fmt: skip
    if status == 3:
        return _failed(start, iterations, evaluations)
    return SolveResult(u, value, iterations, evaluations, _STATUS[status])


@njit(cache=True, fastmath=False)
def _hessian_kernel(
    u, p0, goal, dt, discs, radii, metric, disc_w, mid, half,
    w_goal, w_term, w_eff, w_smooth, w_wall, curvature,
):  # fmt: skip
    """The (2N, 2N) Gauss–Newton Hessian of the cost in u (see the module docstring).

    Each term depends on one position p_i, so d²J/dp² is block diagonal with 2 × 2
    blocks B_i; with p_i = p_0 + Δt·Σ_{k<i} u_k the (k, l) block in u is
    Δt²·Σ_{i >= max(k, l)} B_i; effort and smoothness add their constant tridiagonal.
    """
    n, k_discs = u.shape[0], discs.shape[1]
    blocks = np.zeros((n, 2, 2))
    px, py = p0[0], p0[1]
    for i in range(n):
        px += dt * u[i, 0]
        py += dt * u[i, 1]
        wg = w_goal + (w_term if i == n - 1 else 0.0)
        blocks[i, 0, 0] += 2.0 * wg
        blocks[i, 1, 1] += 2.0 * wg
        for k in range(k_discs):
            dx, dy = px - discs[i, k, 0], py - discs[i, k, 1]
            mx = metric[i, k, 0, 0] * dx + metric[i, k, 0, 1] * dy  # G e; ∇d = G e / d
            my = metric[i, k, 1, 0] * dx + metric[i, k, 1, 1] * dy
            d2 = max(dx * mx + dy * my, 0.0)
            if radii[i, k] - np.sqrt(d2) > 0.0 and d2 > 0.0:
                s = 2.0 * disc_w[k] / d2  # 2w ∇d ∇dᵀ
                h00, h01, h11 = s * mx * mx, s * mx * my, s * my * my
                if curvature:  # − 2w(R − d) ∇²d, ∇²d = (G − G e eᵀ G / d²) / d
                    d = np.sqrt(d2)
                    c = -2.0 * disc_w[k] * (radii[i, k] - d) / d
                    g01 = 0.5 * (metric[i, k, 0, 1] + metric[i, k, 1, 0])
                    h00 += c * (metric[i, k, 0, 0] - mx * mx / d2)
                    h01 += c * (g01 - mx * my / d2)
                    h11 += c * (metric[i, k, 1, 1] - my * my / d2)
                blocks[i, 0, 0] += h00
                blocks[i, 0, 1] += h01
                blocks[i, 1, 0] += h01
                blocks[i, 1, 1] += h11
        for axis in range(2):
            offset = (px if axis == 0 else py) - mid[axis]
            if abs(offset) - half[axis] > 0.0:
                blocks[i, axis, axis] += 2.0 * w_wall
    for i in range(n - 2, -1, -1):  # suffix sums: S_j = Σ_{i >= j} B_i
        blocks[i] += blocks[i + 1]
    hess = np.zeros((2 * n, 2 * n))
    for k in range(n):
        for m in range(n):
            j = max(k, m)
            for a in range(2):
                for b in range(2):
                    hess[2 * k + a, 2 * m + b] = dt * dt * blocks[j, a, b]
    for k in range(n):
        diag = 2.0 * w_eff + (4.0 if k < n - 1 else 2.0) * w_smooth
        for a in range(2):
            hess[2 * k + a, 2 * k + a] += diag
            if k > 0:
                hess[2 * k + a, 2 * (k - 1) + a] -= 2.0 * w_smooth
                hess[2 * (k - 1) + a, 2 * k + a] -= 2.0 * w_smooth
    return hess


@njit(cache=True, fastmath=False)
def _newton_direction(hess, grad, free, nan_if_indefinite):
    """Solve H_FF d_F = −g_F by Cholesky; d = −g_i / H_ii on the active bounds. If H_FF
    is not positive definite (all weights zero), d = −g (steepest descent)."""
    n = grad.size
    idx = np.nonzero(free)[0]
    m = idx.size
    low = np.zeros((m, m))
    ok = True
    for a in range(m):
        for b in range(a + 1):
            s = hess[idx[a], idx[b]]
            for c in range(b):
                s -= low[a, c] * low[b, c]
            if a == b:
                if s <= 0.0:
                    ok = False
                    break
                low[a, a] = np.sqrt(s)
            else:
                low[a, b] = s / low[b, b]
        if not ok:
            break
    d = np.empty(n)
    if not ok:
        for a in range(n):
            d[a] = np.nan if nan_if_indefinite else -grad[a]
        return d
    y = np.empty(m)
    for a in range(m):  # L y = −g_F, then Lᵀ d_F = y
        s = -grad[idx[a]]
        for c in range(a):
            s -= low[a, c] * y[c]
        y[a] = s / low[a, a]
    for a in range(m - 1, -1, -1):
        s = y[a]
        for c in range(a + 1, m):
            s -= low[c, a] * y[c]
        y[a] = s / low[a, a]
    for a in range(n):
        d[a] = -grad[a] / hess[a, a] if hess[a, a] > 0.0 else -grad[a]
    for a in range(m):
        d[idx[a]] = y[a]
    return d


@njit(cache=True, fastmath=False)
def _is_finite(value, grad):
    return np.isfinite(value) and np.all(np.isfinite(grad))


@njit(cache=True, fastmath=False)
def _newton_kernel(
    u0, v_max, max_iter, max_eval, p0, goal, last, dt, discs, radii, metric, disc_w, mid, half,
    w_goal, w_term, w_eff, w_smooth, w_wall,
):  # fmt: skip
    """Projected Newton on [−v_max, v_max]^{2N} from u0 (N, 2) → (u, J, iterations,
    evaluations, status 0 converged / 1 budget / 2 stalled / 3 non-finite)."""
    nv = 2 * u0.shape[0]
    x = np.minimum(np.maximum(u0, -v_max), v_max)  # like scipy: the start projected
    args = (p0, goal, last, dt, discs, radii, metric, disc_w, mid, half)
    f, grad = _cost_kernel(x, *args, w_goal, w_term, w_eff, w_smooth, w_wall)
    evals, it = 1, 0
    if not _is_finite(f, grad):
        return x, f, it, evals, 3
    free = np.empty(nv, dtype=np.bool_)
    while True:
        xf, g = x.reshape(nv), grad.reshape(nv)
        step = np.minimum(np.maximum(xf - g, -v_max), v_max) - xf  # projected gradient
        if np.max(np.abs(step)) <= PGTOL:
            return x, f, it, evals, 0
        if it >= max_iter or evals >= max_eval:
            return x, f, it, evals, 1
        hess = _hessian_kernel(
            x, p0, goal, dt, discs, radii, metric, disc_w, mid, half,
            w_goal, w_term, w_eff, w_smooth, w_wall, True,
        )  # fmt: skip
        eps = min(_EPS_ACTIVE * v_max, np.sqrt(np.sum(step * step)))
        for j in range(nv):  # ε-active: at (or within ε of) a bound, pushed outwards
            free[j] = not (
                (xf[j] <= -v_max + eps and g[j] > 0) or (xf[j] >= v_max - eps and g[j] < 0)
            )
        d = _newton_direction(hess, g, free, True)
        if np.isnan(d[0]):  # the exact H_FF is indefinite: Gauss–Newton instead
            hess = _hessian_kernel(
                x, p0, goal, dt, discs, radii, metric, disc_w, mid, half,
                w_goal, w_term, w_eff, w_smooth, w_wall, False,
            )  # fmt: skip
            d = _newton_direction(hess, g, free, False)
        d = d.reshape(x.shape)
        if not np.all(np.isfinite(d)):
            return x, f, it, evals, 3
        alpha, accepted = 1.0, False
        for _ in range(_BACKTRACKS):  # Armijo along the projected path x(α) = P(x + α d)
            if evals >= max_eval:
                break
            trial = np.minimum(np.maximum(x + alpha * d, -v_max), v_max)
            f_trial, g_trial = _cost_kernel(trial, *args, w_goal, w_term, w_eff, w_smooth, w_wall)
            evals += 1
            if not _is_finite(f_trial, g_trial):
                return x, f, it, evals, 3
            slope = np.sum(grad * (trial - x))
            if f_trial < f and f_trial <= f + _ARMIJO * min(slope, 0.0):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            return x, f, it, evals, (1 if evals >= max_eval else 2)
        it += 1
        decrease = f - f_trial
        scale = max(abs(f), abs(f_trial), 1.0)
        x, f, grad = trial, f_trial, g_trial
        if decrease <= FTOL * scale:
            return x, f, it, evals, 0
