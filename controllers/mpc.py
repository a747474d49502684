"""The risk-bounded MPC (paper §3.5): per robot, a bounded solve over N velocity commands.

Each control cycle the robots plan in a fixed order (``robot_0`` first). Robot i
updates its own Kalman belief with its own measurements, predicts the obstacles over
the horizon, inflates each one to R_safe = R_robot + R_obs + b_obs + κ(α)·σ_max, and
minimises the cost of :mod:`controllers.cost` under the box bounds with
:func:`controllers.solver.solve` (re-exported here), warm-started from its previous plan
shifted one step. The other robots are deterministic moving discs:
plans made earlier this cycle, else their last plans shifted, else constant-velocity
extrapolation of what the robot observes (a parked robot stays put).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from controllers.belief import BeliefConfig, ObstacleBelief, belief_config
from controllers.clearance import view_bounded
from controllers.cost import CostWeights, PlanningProblem, cost_and_gradient, rollout
from controllers.risk import B_OBS, ellipse_inflation, kappa, r_rr, r_safe
from controllers.safety import SafetyConfig, SafetyGuard, resolve
from controllers.solver import DEFAULT_SOLVER, SOLVERS, SolveResult, solve
from controllers.warm_starts import (
    SIDE_TRIGGERS,
    SIDES,
    WARM_STARTS,
    penalised,
    retreats,
    warm_start,
)
from riskenv import Circle, Polyline
from riskenv.checks import from_fields, is_integer, is_number
from riskenv.envs.policy import configure
from riskenv.sim.overlays import PALETTE

INFLATIONS = ("risk", "ellipse", "mean")
__all__ = ["INFLATIONS", "SOLVERS", "MPCConfig", "RiskBoundedMPC", "SolveResult", "solve"]

_BLAS = ThreadpoolController()
"""L-BFGS-B's small dense products run many times slower on multi-threaded OpenBLAS
(measured here: 55 ms instead of 0.8 ms per solve), so planning pins BLAS to one thread."""


@dataclass(frozen=True)
class MPCConfig:
    """Settings of the MPC; defaults are the paper's (α 0.95, N 8, 18 iterations).

    Attributes:
        alpha: risk coefficient α ∈ (0, 1) of κ(α) (paper §3.4).
        horizon: N, planning steps of Δt (1.6 s at the paper's Δt).
        max_iterations: the solver's iteration cap per solve (paper §3.5: 18 L-BFGS-B
            iterations).
        inflation: ``"risk"`` adds κ(α)·σ_max to R_safe (the paper); ``"ellipse"`` keeps
            the robot outside the α-confidence ellipse of the full covariance grown by
            the radii (:func:`controllers.risk.ellipse_inflation`); ``"mean"`` plans
            against the belief means with R_safe = R_robot + R_obs + b_obs (the
            deterministic MPC).
        wall_margin: extra clearance (m) the cost keeps between a robot and the walls.
        weights: cost weights; belief: the Kalman filters' noise choices.
        solver: one of ``SOLVERS`` (:mod:`controllers.solver`): ``"newton"``, the
            compiled projected Newton (the default: the faster at equal cost,
            ``benchmarks/bench_solver.py``), or ``"scipy"``, the paper's L-BFGS-B.
        warm_starts: the starts a solve runs from, the lowest cost winning, from
            ``WARM_STARTS``: ``"shifted"`` (the last plan shifted one step, the paper's
            only start), ``"goal"`` (straight at the goal at v_max), ``"stop"``
            (standing still), and ``"left"`` and ``"right"`` (at v_max across the way
            to the goal, turned by ±90°; like ``"goal"``, slower within v_max·Δt of
            the goal, and none at it: with them a robot faced by two obstacles too
            close together to pass between at a high α goes round them, where from
            the others it backs away before them, into a wall; docs/sensing.md); the
            default is ``("shifted", "stop", "left", "right")``, the sides run as
            ``side_trigger`` says. Beyond the
            paper: from its one start, a robot caught between two obstacles it cannot
            pass between keeps the detour it began (paper-3r2o seed 7 at α 0.99 took
            18 s instead of 8.6 s); from standing still it finds that waiting for them
            to pass is cheaper (``"goal"`` adds nothing on that seed, at a third more
            solve time). The starts after the first are skipped
            when it converged clear of every penalty (then it is the global minimum);
            the solve time, iterations and evaluations count every start (at most
            ``max_iterations`` each).
        side_trigger: when the side starts run. ``"retreat"`` (the default): only when
            the best plan of the starts before them is not converged clear of every
            penalty (as for any start) *and* retreats, its
            displacement over the horizon pointing away from the goal (the way a robot
            backs into a wall), so that they cost a solve only where they can help;
            ``"penalised"``: like every other start, whenever the best so far is not
            converged clear of every penalty.
        safety: the hard check of each first step (:mod:`controllers.safety`).
        view_bound: with ``"risk"`` inflation, cut the disc of a track missed for long
            so that it leaves out the ball the sensor saw clear
            (:func:`controllers.clearance.view_bounded`); ``False``: the disc as it was.
    """

    alpha: float = 0.95
    horizon: int = 8
    max_iterations: int = 18
    inflation: str = "risk"
    wall_margin: float = 0.05
    weights: CostWeights = field(default_factory=CostWeights)
    belief: BeliefConfig = field(default_factory=BeliefConfig)
    solver: str = DEFAULT_SOLVER
    warm_starts: tuple[str, ...] = ("shifted", "stop", "left", "right")
    side_trigger: str = "retreat"
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    view_bound: bool = True

    def __post_init__(self) -> None:
        starts = self.warm_starts
        starts = (starts,) if isinstance(starts, str) else tuple(starts)
        if (
            not starts
            or any(s not in WARM_STARTS for s in starts)
            or len(set(starts)) < len(starts)
        ):
            raise ValueError(
                f"MPC warm_starts must be distinct names from {WARM_STARTS}, "
                f"got {self.warm_starts!r}"
            )
        object.__setattr__(self, "warm_starts", starts)
        if self.side_trigger not in SIDE_TRIGGERS:
            raise ValueError(
                f"MPC side_trigger must be one of {SIDE_TRIGGERS}, got {self.side_trigger!r}"
            )
        kappa(self.alpha)  # raises "alpha must lie in (0, 1), got …"
        for key in ("horizon", "max_iterations"):
            value = getattr(self, key)
            if not (is_integer(value) and value >= 1):
                raise ValueError(f"MPC {key} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, key, int(value))
        if self.inflation not in INFLATIONS:
            raise ValueError(f"MPC inflation must be one of {INFLATIONS}, got {self.inflation!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"MPC solver must be one of {SOLVERS}, got {self.solver!r}")
        margin = self.wall_margin
        if not (is_number(margin) and margin >= 0):
            raise ValueError(f"MPC wall_margin must be a number >= 0, got {margin!r}")
        if not isinstance(self.weights, CostWeights):
            raise ValueError(f"MPC weights must be a CostWeights, got {self.weights!r}")
        object.__setattr__(self, "belief", belief_config(self.belief, "MPC"))
        if isinstance(self.safety, Mapping):  # e.g. --option 'safety={enabled=false}'
            object.__setattr__(self, "safety", from_fields(self.safety, SafetyConfig, "MPC safety"))
        if not isinstance(self.safety, SafetyConfig):
            raise ValueError(f"MPC safety must be a SafetyConfig, got {self.safety!r}")
        if not isinstance(self.view_bound, bool):
            raise ValueError(f"MPC view_bound must be True or False, got {self.view_bound!r}")


@functools.cache
def _warm_up() -> None:
    """Load (or compile) the numba cost kernel and the compiled solver once per process,
    before any solve is timed, so that the first solve's wall time is the solve's."""
    n = MPCConfig().horizon
    problem = PlanningProblem(
        position=np.zeros(2), goal=np.ones(2), last_command=np.zeros(2), dt=0.1,
        obstacle_means=np.zeros((n, 1, 2)), r_safe=np.ones((n, 1)), others=np.zeros((1, n, 2)),
        r_rr=0.5, lower=np.full(2, -1.0), upper=np.full(2, 1.0),
    )  # fmt: skip
    cost_and_gradient(np.zeros(2 * n), problem)
    solve(problem, CostWeights(), np.zeros((n, 2)), v_max=1.0, solver="newton")


def _inflation(kind: str, alpha: float, radii: dict[str, float]) -> Any:
    """covs (N, M, 2, 2) → (R_safe (N, M), metric (N, M, 2, 2) or ``None``) of ``kind``."""
    if kind == "risk":  # R_safe = R_robot + R_obs + b_obs + κ(α)·σ_max (paper §3.4)
        return lambda covs: (r_safe(covs, alpha, **radii), None)
    if kind == "ellipse":
        return functools.partial(ellipse_inflation, alpha=alpha, **radii)
    base = radii["robot_radius"] + radii["obstacle_radius"] + B_OBS  # "mean": no κ(α)·σ term
    return lambda covs: (np.full(covs.shape[:-2], base), None)


class RiskBoundedMPC:
    """The paper's controller as a riskenv policy; ``RiskBoundedMPC(alpha=0.99)`` etc.

    Per solve it records the wall time, the iterations and the outcome. A solver error
    or a non-finite result is a *failure*: the robot then applies its previous plan
    shifted one step (or stops, if that is not finite either) and the failure is
    counted in :meth:`statistics`. Reaching the iteration cap is not a failure: it is
    the paper's real-time budget.
    """

    OPTIONS: tuple[str, ...] = ("config", *(f.name for f in dataclasses.fields(MPCConfig)))
    """The keyword options the constructor takes (read by :mod:`riskenv.envs.registry`)."""

    def __init__(self, config: MPCConfig | None = None, **options: Any) -> None:
        self.config = configure(self, config, MPCConfig, options)
        self._scenario = None

    # ---------------------------------------------------------------------- episode

    def reset(self, env: Any, seed: int | None = None) -> None:
        """Read the scenario of ``env`` and forget every belief and plan (seed unused)."""
        _warm_up()
        env = env.unwrapped
        sc = self._scenario = env.scenario
        cfg = self.config
        self._layout = env.observation_layout
        self._dt = sc.dt  # one source of truth: plans step at the control interval Δt
        radii = {"robot_radius": sc.robot_radius, "obstacle_radius": sc.obstacle_radius}
        self._inflate = _inflation(cfg.inflation, cfg.alpha, radii)
        self._r_rr = r_rr(sc.robot_radius)
        self._base = sc.robot_radius + sc.obstacle_radius + B_OBS  # R_safe at σ = 0
        inset = sc.robot_radius + cfg.wall_margin
        self._lower = np.full(2, inset)
        self._upper = np.asarray(sc.workspace, dtype=float) - inset
        n = sc.n_robots
        self._beliefs = [ObstacleBelief.from_scenario(sc, cfg.belief) for _ in range(n)]
        self._plans = np.zeros((n, cfg.horizon, 2))  # commands u_0 … u_{N-1}
        self._paths: list[np.ndarray | None] = [None] * n  # positions p_1 … p_N
        self._last = np.zeros((n, 2))
        self._solve_times: list[float] = []
        self._iterations: list[int] = []
        self._evaluations: list[int] = []
        self._outcomes: list[str] = []
        self._failures = 0
        self._drawn: tuple = ()
        self._predictions: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._guard = SafetyGuard(cfg.safety, sc) if cfg.safety.enabled else None

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One control cycle: sequential planning in index order; first commands out."""
        if self._scenario is None:
            raise RuntimeError("call reset(env) before act()")
        with _BLAS.limit(limits=1, user_api="blas"):
            return self._plan(observations)

    def _plan(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        order = sorted(observations, key=lambda a: int(a.rsplit("_", 1)[1]))
        live = {int(a.rsplit("_", 1)[1]) for a in order}
        for k in range(len(self._paths)):
            if k not in live:
                self._paths[k] = None  # finished (parked): predicted from its observed state
        seen = {a: self._layout.decode(np.asarray(observations[a], dtype=float)) for a in order}
        if self._guard is not None:
            self._begin_check(int(order[0].rsplit("_", 1)[1]), seen[order[0]], live)
        planned: set[int] = set()
        actions = {}
        self._predictions = {}
        for agent in order:
            i = int(agent.rsplit("_", 1)[1])
            problem = self._problem(i, seen[agent], planned)
            if not planned:  # the first robot's R_safe discs are the ones drawn (Fig. 2)
                self._drawn = tuple(
                    Circle((float(c[0]), float(c[1])), float(r))
                    for c, r in zip(problem.obstacle_means[0], problem.r_safe[0], strict=True)
                )
            shifted = np.vstack([self._plans[i][1:], self._plans[i][-1:]])
            if not np.all(np.isfinite(shifted)):
                shifted = np.zeros_like(shifted)
            weights = self._weights(problem)
            commands = self._solve(i, problem, shifted, weights)
            if self._guard is not None:  # the hard check of the first step (issue 12)
                commands = self._guard.filter(
                    i, problem, commands, shifted, weights,
                    lambda start, w, p=problem: resolve(
                        p, start, w, v_max=self._scenario.v_max, solver=self.config.solver,
                        max_iterations=self.config.max_iterations,
                    ),
                )  # fmt: skip
            self._plans[i], self._last[i] = commands, commands[0]
            self._paths[i] = rollout(commands, problem)
            planned.add(i)
            actions[agent] = commands[0].astype(np.float32)
        return actions

    def _begin_check(self, first: int, seen: Any, live: set[int]) -> None:
        """Start the cycle's safety check from one robot's view of the whole team: every
        robot's position and mean velocity, from the same observation."""
        positions = np.insert(seen.other_positions, first, seen.position, axis=0)
        velocities = np.insert(seen.other_velocities, first, seen.velocity, axis=0)
        mask = np.isin(np.arange(len(positions)), sorted(live))
        self._guard.begin(positions, velocities, mask)

    # --------------------------------------------------------------------- planning

    def _problem(self, i: int, seen: Any, planned: set[int]) -> PlanningProblem:
        belief = self._beliefs[i]
        belief.observe(seen)
        n_steps = self.config.horizon
        tracked = belief.tracked  # an obstacle never measured yet has no track: left out
        if tracked.any():
            means, covs = belief.predict(n_steps)
            self._predictions[f"robot_{i}"] = (means, covs)
            if not tracked.all():
                means, covs = means[:, tracked], covs[:, tracked]
            r_safe, metric = self._inflate(covs)
            if self.config.view_bound and self.config.inflation == "risk":
                r_safe = view_bounded(
                    belief, r_safe, means, tracked, alpha=self.config.alpha, base=self._base,
                    centre=seen.position,
                )  # fmt: skip
        else:
            means, r_safe, metric = np.empty((n_steps, 0, 2)), np.empty((n_steps, 0)), None
        return PlanningProblem(
            position=np.array(seen.position),
            goal=np.array(seen.goal),
            last_command=self._last[i].copy(),
            dt=self._dt,
            obstacle_means=means,
            r_safe=r_safe,
            others=self._others(i, seen, planned),
            r_rr=self._r_rr,
            lower=self._lower,
            upper=self._upper,
            obstacle_metric=metric,
        )

    def _others(self, i: int, seen: Any, planned: set[int]) -> np.ndarray:
        """(R, N, 2) predicted positions of the other robots at steps 1 … N."""
        n_steps = self.config.horizon
        steps = np.arange(1, n_steps + 1)[:, None] * self._dt
        out = np.empty((len(seen.other_positions), n_steps, 2))
        others = [k for k in range(len(self._paths)) if k != i]
        for j, k in enumerate(others):
            path = self._paths[k]
            if k in planned and path is not None:
                out[j] = path  # planned earlier this cycle
            elif path is not None:
                out[j, :-1], out[j, -1] = path[1:], path[-1]  # last cycle's, shifted
            else:
                out[j] = seen.other_positions[j] + steps * seen.other_velocities[j]
        return out

    def _weights(self, problem: PlanningProblem) -> CostWeights:
        """The cost weights with the goal terms scaled by 1 / max(1, D)², D the distance
        to the goal: far from it, the squared-distance pull would otherwise grow with D²
        and outweigh the collision penalties."""
        w = self.config.weights
        scale = 1.0 / max(1.0, float(np.hypot(*(problem.goal - problem.position)))) ** 2
        return dataclasses.replace(w, goal=w.goal * scale, terminal=w.terminal * scale)

    def _solve(
        self, i: int, problem: PlanningProblem, shifted: np.ndarray, weights: CostWeights
    ) -> np.ndarray:
        """Minimise ``weights``' cost from each warm start with
        :func:`controllers.solver.solve` and keep the lowest; if every start fails, fall
        back to the shifted plan and count a failure. Iterations and evaluations add up
        over the starts; the outcome is the winner's. ``shifted``: robot i's last plan
        shifted one step (stop where it is not finite)."""
        cfg, start = self.config, time.perf_counter()
        v_max = self._scenario.v_max
        best, clear, iterations, evaluations, sides = None, None, 0, 0, None
        for name in cfg.warm_starts:
            if best is not None and clear is None:  # once per best, when a start needs it
                clear = best.outcome == "converged" and not penalised(best, problem, weights)
            if clear:
                break  # converged clear of every penalty: the global minimum
            if name in SIDES and cfg.side_trigger == "retreat":
                if sides is None:  # decided once, on the best of the starts before them
                    sides = best is None or retreats(best.commands, problem)
                if not sides:
                    continue
            result = solve(
                problem, weights, warm_start(name, shifted, problem, v_max), v_max=v_max,
                solver=cfg.solver, max_iterations=cfg.max_iterations,
            )  # fmt: skip
            iterations += result.iterations
            evaluations += result.evaluations
            if result.outcome != "failed" and (best is None or result.cost < best.cost):
                best, clear = result, None
        self._solve_times.append(time.perf_counter() - start)
        self._iterations.append(iterations)
        self._evaluations.append(evaluations)
        self._outcomes.append(best.outcome if best is not None else "failed")
        if best is not None:
            return best.commands
        self._failures += 1
        return shifted

    # ------------------------------------------------------------------- reporting

    def statistics(self) -> dict[str, Any]:
        """Per solve: wall time (s), iterations, evaluations and outcome (see
        :class:`controllers.solver.SolveResult`); the number of solver failures; and the
        safety check's counts and times (:meth:`controllers.safety.SafetyGuard.statistics`;
        0 interventions when it is off)."""
        guard = self._guard.statistics() if self._guard is not None else {}
        return {
            "solve_times_s": list(self._solve_times),
            "iterations": list(self._iterations),
            "evaluations": list(self._evaluations),
            "solve_outcomes": list(self._outcomes),
            "solver_failures": self._failures,
            "safety_interventions": 0,
            **guard,
        }

    def obstacle_predictions(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """What each robot of the last :meth:`act` predicted of the obstacles: means
        (N, M, 2) and covariances (N, M, 2, 2) for t + kΔt, k = 1 … N (the protocol of
        :func:`riskenv.policy.obstacle_predictions`); empty without obstacles."""
        return dict(self._predictions)

    def overlays(self) -> tuple:
        """The inflated R_safe discs of the first planning robot (paper Fig. 2) and every
        robot's planned path in its colour."""
        paths = tuple(
            Polyline(tuple(map(tuple, p)), PALETTE[k % len(PALETTE)], 2)
            for k, p in enumerate(self._paths)
            if p is not None
        )
        return self._drawn + paths
