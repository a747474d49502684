"""The per-robot MPC cost and its exact gradient (paper §3.5), as one compiled loop.

One robot plans velocity commands u_0 … u_{N-1} for the single integrator
p_i = p_0 + Δt·Σ_{k<i} u_k, i = 1…N. The cost J(u) sums goal reaching, control effort,
smoothness and soft hinge² penalties when a predicted distance falls below R_safe
(obstacles, per horizon step, §3.4), below R_rr (robots), or a centre leaves the allowed
box. The gradient is analytic: dJ/dp_i for every step, then dJ/du_k = Δt·Σ_{i>k} dJ/dp_i.
scipy's L-BFGS-B calls it 20–40 times per solve, so the arithmetic is one loop compiled
by numba (``cache=True``: compiled once per machine, then loaded from ``__pycache__``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from riskenv.checks import is_number

_TINY = 1e-12
"""Floor of a distance before dividing by it: a robot exactly on a predicted centre gets
a zero (sub)gradient from that disc instead of NaN; the cost value is unaffected."""


@dataclass(frozen=True)
class CostWeights:
    """Every weight of the MPC cost in one place (the paper gives none, §3.5).

    Attributes:
        goal: on Σ_i ||p_i − g||² over the horizon (m⁻²); pulls the whole plan to g.
        terminal: on the extra ||p_N − g||²; keeps the plan going when far from g.
        effort: on Σ_k ||u_k||² ((m/s)⁻²); small, so that v_max is actually used.
        smooth: on Σ_k ||u_k − u_{k−1}||², u_{−1} = the command applied last step.
        obstacle: on Σ_i Σ_j max(0, R_safe_ij − d_ij)², d_ij = ||p_i − μ_ij||_G, the
            Euclidean distance, or with ``obstacle_metric`` G_ij the elliptical one
            sqrt(eᵀ G e) (the ``"ellipse"`` inflation).
        robot: on Σ_i Σ_r max(0, R_rr − ||p_i − q_ri||)².
        wall: on Σ_i Σ_axis max(0, lo − p_i)² + max(0, p_i − hi)².

    Penalties at 400: a penetration δ pushes back with 2·400·δ against a goal pull of
    2·(1 + 5)·D at D metres to go, so the terminal step settles ≈ 1.5 cm per metre inside.
    Measured (tests/test_cost.py set-up: still obstacle on the way, R_safe 1.0, 18
    iterations from u = 0): 100 lets the plan come to 0.83–0.92 R_safe, 400 keeps it at
    ≥ 0.95 R_safe (one open-loop solve), 1000 gains 3 cm but takes ~30 % more
    evaluations and detours less. In closed loop the plan keeps ≥ 0.97 R_safe from the
    belief (tests/test_mpc.py); the true clearance is lower by the belief's error.
    Effort and smoothness stay small so that a free robot still saturates v_max.
    """

    goal: float = 1.0
    terminal: float = 5.0
    effort: float = 0.05
    smooth: float = 0.2
    obstacle: float = 400.0
    robot: float = 400.0
    wall: float = 400.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (is_number(value) and value >= 0):
                raise ValueError(
                    f"CostWeights {f.name} must be a finite number >= 0, got {value!r}"
                )


DEFAULT_WEIGHTS = CostWeights()


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """One robot's problem at one control cycle; arrays 1-D per quantity, batched (N, …).

    Arrays are copied to read-only float arrays and checked on construction (ValueError
    names the array, the expected and the actual shape); ``eq=False`` because arrays have
    no single truth value. M = 0 obstacles or R = 0 robots are empty arrays of shape
    (N, 0, 2), (N, 0) and (0, N, 2).

    Attributes:
        position: (2,) p_0 in m. goal: (2,) g in m. last_command: (2,) u_{−1} in m/s.
        dt: Δt in s (> 0).
        obstacle_means: (N, M, 2) predicted obstacle positions μ_{k+i}, i = 1…N (§3.3).
        r_safe: (N, M) R_safe per horizon step and obstacle in m (§3.4).
        others: (R, N, 2) the other robots' planned positions at steps 1…N.
        r_rr: R_rr robot–robot separation in m (§3.4).
        lower, upper: (2,) lowest and highest allowed robot centre (wall + radius + margin).
        obstacle_metric: (N, M, 2, 2) symmetric positive definite G_ij per step and
            obstacle, or ``None`` for the identity: the distance to obstacle j at step i
            is then d_ij = sqrt(eᵀ G_ij e), e = p_i − μ_ij, so that the penalised set
            d_ij < R_safe_ij is an ellipse (:func:`controllers.risk.ellipse_inflation`).
    """

    position: np.ndarray
    goal: np.ndarray
    last_command: np.ndarray
    dt: float
    obstacle_means: np.ndarray
    r_safe: np.ndarray
    others: np.ndarray
    r_rr: float
    lower: np.ndarray
    upper: np.ndarray
    obstacle_metric: np.ndarray | None = None

    def __post_init__(self) -> None:
        n_steps, n_obs = (
            np.shape(self.obstacle_means)[:2] if np.ndim(self.obstacle_means) == 3 else (0, 0)
        )
        if self.obstacle_metric is None:  # Euclidean distances: G = I for every disc
            object.__setattr__(
                self, "obstacle_metric", np.broadcast_to(np.eye(2), (n_steps, n_obs, 2, 2))
            )
        for name in _ARRAYS:  # private read-only copies: the derived arrays below stay valid
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        self.validate()
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "r_rr", float(self.r_rr))
        # Obstacles and robots are one set of discs (centre, radius) so that one loop
        # serves both; the walls are a box centre and half-width.
        n, m, r = self.horizon, self.obstacle_means.shape[1], self.others.shape[0]
        discs = np.concatenate([self.obstacle_means, self.others.transpose(1, 0, 2)], axis=1)
        radii = np.concatenate([self.r_safe, np.full((n, r), self.r_rr)], axis=1)
        object.__setattr__(self, "_discs", discs)
        object.__setattr__(self, "_radii", radii)
        eye = np.broadcast_to(np.eye(2), (n, r, 2, 2))
        metric = np.ascontiguousarray(np.concatenate([self.obstacle_metric, eye], axis=1))
        object.__setattr__(self, "_metric", metric)
        object.__setattr__(self, "_is_robot", np.arange(m + r) >= m)
        object.__setattr__(self, "_mid", 0.5 * (self.lower + self.upper))
        object.__setattr__(self, "_half", 0.5 * (self.upper - self.lower))

    @property
    def horizon(self) -> int:
        """N, the number of planned steps (from ``obstacle_means``)."""
        return self.obstacle_means.shape[0] if self.obstacle_means.ndim == 3 else 0

    def validate(self) -> None:
        """Raise ValueError for a wrong shape, a non-finite entry or an impossible value."""
        means, others = self.obstacle_means, self.others
        if means.ndim != 3 or means.shape[0] < 1 or means.shape[2] != 2:
            raise ValueError(f"obstacle_means must have shape (N, M, 2), N >= 1, got {means.shape}")
        n, m = means.shape[:2]
        r = others.shape[0] if others.ndim == 3 else "R"
        expected = {
            "position": ("(2,)", (2,)),
            "goal": ("(2,)", (2,)),
            "last_command": ("(2,)", (2,)),
            "r_safe": ("(N, M)", (n, m)),
            "others": ("(R, N, 2)", (r, n, 2)),
            "lower": ("(2,)", (2,)),
            "upper": ("(2,)", (2,)),
            "obstacle_metric": ("(N, M, 2, 2)", (n, m, 2, 2)),
        }
        for name, (symbols, shape) in expected.items():
            value = getattr(self, name)
            if value.shape != shape:
                want = symbols if symbols == "(2,)" else f"{symbols} = {shape}".replace("'", "")
                raise ValueError(f"{name} must have shape {want}, got {value.shape}")
        for name in _ARRAYS:
            value = getattr(self, name)
            if not np.isfinite(value).all():
                raise ValueError(f"{name} must be finite, got {value.tolist()}")
        if not (is_number(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite number > 0, got {self.dt!r}")
        if not (is_number(self.r_rr) and self.r_rr >= 0):
            raise ValueError(f"r_rr must be a finite number >= 0, got {self.r_rr!r}")
        if (self.r_safe < 0).any():
            raise ValueError(f"r_safe must be >= 0, got {self.r_safe.tolist()}")
        if (self.lower > self.upper).any():
            raise ValueError(f"lower must not exceed upper, got {self.lower} and {self.upper}")
        g = self.obstacle_metric
        det = g[..., 0, 0] * g[..., 1, 1] - g[..., 0, 1] * g[..., 1, 0]
        off, back = g[..., 0, 1], g[..., 1, 0]  # np.allclose(G, Gᵀ) on the off-diagonal, cheaper
        good = (np.abs(off - back) <= 1e-8 + 1e-5 * np.abs(back)) & (g[..., 0, 0] > 0) & (det > 0)
        if not good.all():
            step, obstacle = (int(v) for v in np.argwhere(~good)[0])
            raise ValueError(
                "obstacle_metric must hold symmetric positive definite 2x2 matrices, got "
                f"{g[step, obstacle].tolist()} at step {step}, obstacle {obstacle}"
            )


_ARRAYS = tuple(f.name for f in fields(PlanningProblem) if f.name not in ("dt", "r_rr"))


def _commands(u: ArrayLike, horizon: int) -> np.ndarray:
    """u as (N, 2), from (N, 2) or flat (2N,)."""
    u = np.asarray(u, dtype=float)
    if u.size != 2 * horizon or u.ndim not in (1, 2) or (u.ndim == 2 and u.shape[1] != 2):
        raise ValueError(f"u must have shape ({horizon}, 2) or ({2 * horizon},), got {u.shape}")
    return u.reshape(horizon, 2)


def rollout(u: ArrayLike, problem: PlanningProblem) -> np.ndarray:
    """Positions p_1 … p_N, shape (N, 2) in m, of commands u, shape (N, 2) or (2N,)."""
    u = _commands(u, problem.horizon)
    return problem.position + problem.dt * np.cumsum(u, axis=0)


def cost_and_gradient(
    u_flat: ArrayLike, problem: PlanningProblem, weights: CostWeights = DEFAULT_WEIGHTS
) -> tuple[float, np.ndarray]:
    """J(u) and its exact gradient dJ/du, shape (2N,), for u of shape (2N,) or (N, 2).

    Pass it to ``scipy.optimize.minimize(..., jac=True, args=(problem, weights))``.
    The arithmetic is one compiled loop (:func:`_cost_kernel`): scipy's L-BFGS-B calls
    this 20–40 times per solve, and numpy's per-call overhead on these tiny arrays
    would otherwise be most of the solve time.
    """
    u = np.ascontiguousarray(_commands(u_flat, problem.horizon))
    w = weights
    disc_weights = np.where(problem._is_robot, w.robot, w.obstacle)
    value, grad = _cost_kernel(
        u, problem.position, problem.goal, problem.last_command, problem.dt,
        problem._discs, problem._radii, problem._metric, disc_weights, problem._mid, problem._half,
        w.goal, w.terminal, w.effort, w.smooth, w.wall,
    )  # fmt: skip
    return value, grad.ravel()


@njit(cache=True, fastmath=False)
def _cost_kernel(
    u, p0, goal, last, dt, discs, radii, metric, disc_w, mid, half,
    w_goal, w_term, w_eff, w_smooth, w_wall,
):  # fmt: skip
    """J and dJ/du for the single-integrator rollout; see the module docstring.

    Per step i: goal w_goal·||p_i − g||² (+ w_term on p_N), each disc k
    w_k·max(0, R_ik − d_ik)² with d_ik = sqrt(eᵀ G_ik e), e = p_i − c_ik (G = I for a
    round disc; ∂d/∂p = G e / d), walls w_wall·Σ_axis max(0, |p_i − mid| − half)²; per
    command: w_eff·||u_k||² + w_smooth·||u_k − u_{k−1}||². Then dJ/du_k = Δt·Σ_{i>k}
    dJ/dp_i plus the direct terms.
    """
    n, k_discs = u.shape[0], discs.shape[1]
    grad = np.zeros((n, 2))
    value = 0.0
    px, py = p0[0], p0[1]
    gx_acc, gy_acc = np.zeros(n), np.zeros(n)  # dJ/dp_i per step
    for i in range(n):
        px += dt * u[i, 0]
        py += dt * u[i, 1]
        ex, ey = px - goal[0], py - goal[1]
        wg = w_goal + (w_term if i == n - 1 else 0.0)
        value += wg * (ex * ex + ey * ey)
        gx, gy = 2.0 * wg * ex, 2.0 * wg * ey
        for k in range(k_discs):
            dx, dy = px - discs[i, k, 0], py - discs[i, k, 1]
            mx = metric[i, k, 0, 0] * dx + metric[i, k, 0, 1] * dy  # G e
            my = metric[i, k, 1, 0] * dx + metric[i, k, 1, 1] * dy
            d = np.sqrt(max(dx * mx + dy * my, 0.0))
            h = radii[i, k] - d
            if h > 0.0:
                value += disc_w[k] * h * h
                scale = -2.0 * disc_w[k] * h / max(d, _TINY)
                gx += scale * mx
                gy += scale * my
        for axis in range(2):
            offset = (px if axis == 0 else py) - mid[axis]
            out = abs(offset) - half[axis]
            if out > 0.0:
                value += w_wall * out * out
                g = 2.0 * w_wall * out * (1.0 if offset > 0 else -1.0)
                if axis == 0:
                    gx += g
                else:
                    gy += g
        gx_acc[i], gy_acc[i] = gx, gy
    sx = sy = 0.0  # reverse cumulative sum: dJ/du_k = Δt·Σ_{i>=k} dJ/dp_i (p_{k+1} on)
    for i in range(n - 1, -1, -1):
        sx += gx_acc[i]
        sy += gy_acc[i]
        grad[i, 0] = dt * sx
        grad[i, 1] = dt * sy
    prev_x, prev_y = last[0], last[1]
    for i in range(n):
        ux, uy = u[i, 0], u[i, 1]
        dux, duy = ux - prev_x, uy - prev_y
        value += w_eff * (ux * ux + uy * uy) + w_smooth * (dux * dux + duy * duy)
        grad[i, 0] += 2.0 * w_eff * ux + 2.0 * w_smooth * dux
        grad[i, 1] += 2.0 * w_eff * uy + 2.0 * w_smooth * duy
        if i > 0:
            grad[i - 1, 0] -= 2.0 * w_smooth * dux
            grad[i - 1, 1] -= 2.0 * w_smooth * duy
        prev_x, prev_y = ux, uy
    return value, grad


def cost(
    u_flat: ArrayLike, problem: PlanningProblem, weights: CostWeights = DEFAULT_WEIGHTS
) -> float:
    """J(u) alone; the same value as :func:`cost_and_gradient`."""
    return cost_and_gradient(u_flat, problem, weights)[0]
