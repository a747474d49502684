"""ORCA as a riskenv policy (policy name ``rvo``): the reciprocal baseline of the MPC.

Every control cycle each live robot

1. updates its own Kalman belief of the obstacles with its own measurements (the
   obstacles are never read from ground truth, SPEC.md);
2. takes its preferred velocity toward the goal at v_max, slowing linearly inside the
   last ``slowdown_distance`` metres, plus a small random perturbation (below);
3. builds its half-planes (:mod:`baselines.half_planes`): a hard one per nearby wall, a
   velocity obstacle with full responsibility per obstacle of its belief (mean
   position and mean velocity; with ``alpha``, the radius grows by κ(α)·σ_max of the
   belief's position covariance), and a reciprocal ORCA half-plane per neighbouring
   robot (responsibility ½; a parked robot is a still disc and gets full
   responsibility, since it does not reciprocate);
4. solves the 2D linear program closest to the preferred velocity, with the 3D
   fallback when the half-planes are infeasible (:mod:`baselines.linear_programs`).

Robots observe each other exactly (SPEC.md), so every robot's view of the team is the
same numbers: the policy reads the team's positions and velocities from one
observation and runs all robots' half-planes and linear programs vectorised.

**Input box.** The linear program works in the disc ||v|| <= max_speed with max_speed
= v_max, and that disc lies inside the per-axis box [−v_max, v_max]², so every
command satisfies the box (a final clip only guards rounding). The price: diagonal
speed is v_max, not √2·v_max.

**Two implementations.** ``implementation="compiled"`` (the default) runs steps 2–4
for all robots in one numba call (:func:`baselines.orca_compiled.rvo_step`);
``"reference"`` runs them with the numpy half-planes of :mod:`baselines.half_planes`
and the k-d tree of :mod:`baselines.orca`. Both do the same arithmetic in the same
order and give the same commands (``tests/test_orca_compiled.py``).

**Symmetry breaking.** Perfectly symmetric swaps deadlock ORCA (RVO2 too). As RVO2's
examples do, each robot's preferred velocity gets, every cycle, a perturbation of
uniformly random direction and uniformly random length in [0, ``perturbation``) m/s,
drawn from a generator seeded by ``reset(env, seed)``: the same seed replays the same
actions; ``perturbation=0`` makes ORCA deterministic.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from baselines.half_planes import (
    obstacle_half_planes,
    obstacle_radii,
    orca_half_plane,
    wall_half_planes,
)
from baselines.linear_programs import linear_program
from baselines.orca import neighbors
from baselines.orca_compiled import rvo_step
from controllers.belief import BeliefConfig, ObstacleBelief, belief_config
from controllers.risk import kappa
from riskenv import Circle
from riskenv.checks import is_integer, is_number
from riskenv.envs.policy import configure

IMPLEMENTATIONS = ("compiled", "reference")
"""The ORCA policy's implementations of one step (the same commands)."""


@dataclass(frozen=True)
class ORCAConfig:
    """Settings of the ORCA policy (the paper has no ORCA; defaults are ours).

    Attributes:
        neighbor_dist: robots and obstacle means closer than this (m) give half-planes.
            5 m covers every robot that can reach the robot within ``time_horizon``
            at the largest closing speed 2·v_max (2 s · 2 m/s + a radius).
        max_neighbors: at most this many closest robots give half-planes (RVO2's cap).
        time_horizon: τ (s) of the robot–robot velocity obstacles: a robot starts to
            give way 2 s before a contact.
        time_horizon_obstacles: τ (s) of the obstacle and wall constraints.
        alpha: ``None`` (ORCA is blind to uncertainty) or α ∈ (0, 1): each obstacle's
            combined radius R_robot + R_obs grows by κ(α)·σ_max of the belief's current
            position covariance (paper §3.4; a risk-aware ORCA the paper does not have).
        perturbation: bound (m/s) of the random perturbation of the preferred velocity
            that breaks symmetric deadlocks (RVO2's examples perturb theirs too).
        buffer: extra radius (m) of each robot, against robots, obstacles and walls.
            The physics does not move a disc straight at its command within a step (the
            first sub-step coasts, see :mod:`riskenv.sim.world`), so ORCA's exactly grazing
            solutions would touch; 0.05 m per robot is half of b_rr (paper §3.4), so
            two robots keep R_rr = 2·R_robot + b_rr apart, like the MPC.
        slowdown_distance: inside this distance (m) of the goal the preferred speed
            falls linearly to zero.
        belief: the Kalman filters' noise choices (shared with the MPC).
        implementation: one of ``IMPLEMENTATIONS``: ``"compiled"``, the whole step in
            one numba call, or ``"reference"``, the numpy half-planes and k-d tree.
    """

    neighbor_dist: float = 5.0
    max_neighbors: int = 10
    time_horizon: float = 2.0
    time_horizon_obstacles: float = 2.0
    alpha: float | None = None
    perturbation: float = 0.05
    buffer: float = 0.05
    slowdown_distance: float = 1.0
    belief: BeliefConfig = field(default_factory=BeliefConfig)
    implementation: str = "compiled"

    def __post_init__(self) -> None:
        if self.implementation not in IMPLEMENTATIONS:
            raise ValueError(
                f"ORCA implementation must be one of {IMPLEMENTATIONS}, got {self.implementation!r}"
            )
        if self.alpha is not None:
            kappa(self.alpha)  # raises "alpha must lie in (0, 1), got …"
        value = self.max_neighbors
        if not (is_integer(value) and value >= 1):
            raise ValueError(f"ORCA max_neighbors must be an integer >= 1, got {value!r}")
        for key in ("neighbor_dist", "time_horizon", "time_horizon_obstacles", "slowdown_distance"):
            if not _number_at_least(getattr(self, key), 0.0, strict=True):
                raise ValueError(f"ORCA {key} must be a number > 0, got {getattr(self, key)!r}")
        for key in ("perturbation", "buffer"):
            if not _number_at_least(getattr(self, key), 0.0, strict=False):
                raise ValueError(f"ORCA {key} must be a number >= 0, got {getattr(self, key)!r}")
        object.__setattr__(self, "belief", belief_config(self.belief, "ORCA"))


def _number_at_least(value: object, low: float, *, strict: bool) -> bool:
    return is_number(value) and (value > low if strict else value >= low)


def preferred_velocities(
    positions: np.ndarray, goals: np.ndarray, v_max: float, slowdown_distance: float
) -> np.ndarray:
    """Toward the goal at v_max, scaled by distance / ``slowdown_distance`` inside it, (n, 2)."""
    to_goal = goals - positions
    distance = np.hypot(to_goal[:, 0], to_goal[:, 1])[:, None]
    speed = v_max * np.minimum(1.0, distance / slowdown_distance)
    return np.where(distance > 0.0, to_goal / np.where(distance > 0.0, distance, 1.0), 0.0) * speed


_FLOAT32 = np.dtype(np.float32)
_NO_OBSTACLES = (np.empty((1, 0, 4)), np.empty((1, 0)))
"""The belief states and radii :func:`rvo_step` reads when there are no obstacles."""


def _stacked(vectors: list) -> np.ndarray | None:
    """The observation vectors as one (L, size) array (``np.array``, faster than
    ``np.stack`` for few rows), or None if they do not stack."""
    try:
        obs = np.array(vectors)
    except ValueError:
        return None
    return obs if obs.ndim == 2 else None


@functools.cache
def _warm_up() -> None:
    """Load (or compile) the numba linear programs once per process, before any ``act``
    is timed, so that the first cycle's time is ORCA's and not the loader's."""
    linear_program(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.zeros(2), 1.0)
    params = np.array([1.0, 1.0, 0.3, 10.0, 10.0, 2.0, 2.0, 0.2, 5.0, 0.05])
    for m in (0, 1):  # the shapes the policy passes, with and without obstacles
        obs = np.zeros((2, 6 + 2 * m + 4), dtype=np.float32)
        obs[:, :6] = [[1.0, 1.0, 0.0, 0.0, 2.0, 2.0], [3.0, 3.0, 0.0, 0.0, 2.0, 2.0]]
        states, radii = (np.zeros((2, m, 4)), np.ones((2, m))) if m else _NO_OBSTACLES
        rvo_step(obs, np.arange(2), 2, m, np.zeros(4), params, 1, states, radii)


class ORCAPolicy:
    """Optimal reciprocal collision avoidance (van den Berg et al. 2011) per robot.

    ``ORCAPolicy(alpha=0.95)`` etc. take :class:`ORCAConfig` fields; unknown ones raise.
    :meth:`statistics` reports ``solve_times_s`` (the wall time of one ``act`` call
    divided by its robots, once per robot and cycle, so that the harness's mean solve
    is the time per agent-step), ``lp3_fallbacks`` (robot-cycles whose half-planes were
    infeasible) and ``solver_failures`` (always 0: the linear program always answers).
    """

    OPTIONS: tuple[str, ...] = (
        "config",
        *(f.name for f in dataclasses.fields(ORCAConfig) if f.name != "alpha"),
    )
    """The keyword options (read by :mod:`riskenv.envs.registry`): every config field but α;
    the risk-aware variant is :class:`RiskAwareORCA`."""

    def __init__(self, config: ORCAConfig | None = None, **options: Any) -> None:
        blind = "alpha" in options and "alpha" not in self.OPTIONS
        hint = " (for α use RiskAwareORCA, policy rvo-risk)" if blind else ""
        self.config = configure(self, config, ORCAConfig, options, hint)
        self._scenario = None

    def reset(self, env: Any, seed: int | None = None) -> None:
        """Read the scenario of ``env``, forget every belief, seed the perturbation."""
        _warm_up()
        env = env.unwrapped
        sc = self._scenario = env.scenario
        self._layout = env.observation_layout
        self._index = {f"robot_{i}": i for i in range(sc.n_robots)}
        belief = self.config.belief
        self._beliefs = [ObstacleBelief.from_scenario(sc, belief) for _ in range(sc.n_robots)]
        self._rng = np.random.default_rng(seed)
        self._solve_times: list[float] = []
        self._fallbacks = 0
        self._drawn: tuple[Circle, ...] = ()
        self._live: list[str] = []
        self._rows: tuple[list[str], np.ndarray] = ([], np.empty(0, dtype=int))
        cfg = self.config
        self._params = np.array([
            sc.v_max, cfg.slowdown_distance, sc.robot_radius + cfg.buffer, *sc.workspace,
            cfg.time_horizon, cfg.time_horizon_obstacles, sc.dt, cfg.neighbor_dist,
            cfg.perturbation,
        ], dtype=float)  # fmt: skip

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One control cycle for the robots in ``observations``: their ORCA velocities."""
        if self._scenario is None:
            raise RuntimeError("call reset(env) before act()")
        start = time.perf_counter()
        agents = self._live = list(observations)
        if not agents:
            return {}
        if agents != self._rows[0]:  # the same robots as last cycle: the same rows
            self._rows = (agents, np.array([self._index[a] for a in agents]))
        rows = self._rows[1]
        vectors = list(observations.values())
        obs = _stacked(vectors) if self.config.implementation == "compiled" else None
        if obs is not None and obs.shape[1:] == (self._layout.size,):
            commands = self._compiled_step(rows, obs)
        else:  # the reference (whose decode also names a wrong observation length)
            seen = self._layout.decode(np.stack(vectors).astype(float))
            velocities, fallback = self._velocities(rows, seen)
            v_max = self._scenario.v_max
            commands = np.clip(velocities, -v_max, v_max).astype(np.float32)
            self._fallbacks += int(fallback.sum())
        per_robot = (time.perf_counter() - start) / len(agents)
        self._solve_times.extend([per_robot] * len(agents))
        return {a: commands[k] for k, a in enumerate(agents)}

    def _compiled_step(self, rows: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The live robots' float32 commands (L, 2) by :func:`rvo_step`."""
        sc, cfg = self._scenario, self.config
        if obs.dtype is not _FLOAT32:
            obs = obs.astype(float)
        draws = self._rng.random(2 * len(rows))  # the reference's two uniform(…, L) calls
        m = sc.n_obstacles
        if m:
            states, covs = self._beliefs_of(rows, self._layout.decode(obs.astype(float)))
            radii = self._obstacle_radii(covs)
            radii = np.ascontiguousarray(radii)
        else:
            states, radii = _NO_OBSTACLES
        commands, fallbacks = rvo_step(
            obs, rows, sc.n_robots, m, draws, self._params, cfg.max_neighbors, states, radii
        )
        self._fallbacks += fallbacks
        return commands

    def _velocities(self, rows: np.ndarray, seen: Any) -> tuple[np.ndarray, np.ndarray]:
        """New velocities (L, 2) and 3D-fallback flags (L,) of the live robots ``rows``."""
        sc, cfg = self._scenario, self.config
        position, velocity = seen.position, seen.velocity
        # The whole team as robot rows[0] sees it (exact, and the same for every robot).
        team_p = np.insert(seen.other_positions[0], rows[0], position[0], axis=0)
        team_v = np.insert(seen.other_velocities[0], rows[0], velocity[0], axis=0)
        team_p[rows], team_v[rows] = position, velocity
        live = np.zeros(sc.n_robots, dtype=bool)
        live[rows] = True

        preferred = preferred_velocities(position, seen.goal, sc.v_max, cfg.slowdown_distance)
        angle = self._rng.uniform(0.0, 2.0 * np.pi, len(rows))
        length = self._rng.uniform(0.0, cfg.perturbation, len(rows))
        preferred += length[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)

        radius = sc.robot_radius + cfg.buffer
        walls = wall_half_planes(
            position, sc.workspace, clearance=radius, time_horizon=cfg.time_horizon_obstacles,
            dt=sc.dt, max_speed=sc.v_max,
        )  # fmt: skip
        obstacles = self._obstacle_half_planes(rows, seen)
        robots = self._robot_half_planes(rows, team_p, team_v, live, radius)
        points, directions, valid = (
            np.concatenate(parts, axis=1) for parts in zip(walls, obstacles, robots, strict=True)
        )
        return linear_program(points, directions, preferred, sc.v_max, valid=valid, n_hard=4)

    def _robot_half_planes(
        self,
        rows: np.ndarray,
        team_p: np.ndarray,
        team_v: np.ndarray,
        live: np.ndarray,
        radius: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reciprocal half-planes of the live robots against their neighbours, (L, K, ·)."""
        cfg = self.config
        index, valid = neighbors(
            team_p, neighbor_dist=cfg.neighbor_dist, max_neighbors=cfg.max_neighbors,
            tree=cKDTree(team_p), queries=rows,
        )  # fmt: skip
        p, v = team_p[rows][:, None], team_v[rows][:, None]
        points, directions = orca_half_plane(
            team_p[index] - p, v - team_v[index], v, combined_radius=2.0 * radius,
            time_horizon=cfg.time_horizon, dt=self._scenario.dt,
            responsibility=np.where(live[index], 0.5, 1.0),
        )  # fmt: skip
        return points, directions, valid

    def _obstacle_half_planes(
        self, rows: np.ndarray, seen: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each live robot's velocity obstacles of its own belief's obstacles, (L, M, ·)."""
        sc, cfg = self._scenario, self.config
        m = sc.n_obstacles
        if m == 0:
            empty = np.empty((len(rows), 0, 2))
            return empty, empty, np.empty((len(rows), 0), dtype=bool)
        states, covs = self._beliefs_of(rows, seen)
        r_robot = sc.robot_radius + cfg.buffer
        points, directions = obstacle_half_planes(
            seen.position, seen.velocity, states[..., :2], states[..., 2:], covs,
            robot_radius=r_robot, obstacle_radius=sc.obstacle_radius,
            time_horizon=cfg.time_horizon_obstacles, dt=sc.dt, alpha=cfg.alpha,
        )  # fmt: skip
        gap = np.hypot(*(states[..., :2] - seen.position[:, None]).transpose(2, 0, 1))
        return points, directions, gap < cfg.neighbor_dist

    def _beliefs_of(self, rows: np.ndarray, seen: Any) -> tuple[np.ndarray, np.ndarray]:
        """Update each live robot's belief with what it saw (``seen``, the decoded
        observations of the live robots: measurements, measured flags, positions); the
        beliefs' states (L, M, 4) and position covariances (L, M, 2, 2). Records the
        overlays."""
        m = self._scenario.n_obstacles
        states, covs = np.empty((len(rows), m, 4)), np.empty((len(rows), m, 2, 2))
        for k, i in enumerate(rows):
            belief = self._beliefs[i]
            robots = np.vstack([seen.position[k][None], seen.other_positions[k]])
            belief.update(seen.obstacle_measurements[k], seen.measured[k], seen.position[k], robots)
            states[k], covs[k] = belief.state, belief.state_covariance[:, :2, :2]
        radii = self._obstacle_radii(covs[0])
        self._drawn = tuple(
            Circle((float(c[0]), float(c[1])), float(r))
            for c, r in zip(states[0, :, :2], np.broadcast_to(radii, m), strict=True)
        )
        return states, covs

    def _obstacle_radii(self, covs: np.ndarray) -> np.ndarray:
        """The combined radii against the obstacles of the covariances ``covs`` (..., M, 2, 2)."""
        sc, cfg = self._scenario, self.config
        base = sc.robot_radius + cfg.buffer + sc.obstacle_radius
        return np.broadcast_to(obstacle_radii(base, covs, cfg.alpha), covs.shape[:-2])

    def statistics(self) -> dict[str, Any]:
        """Per-agent-step times (s), 3D-fallback count, solver failures (0)."""
        return {
            "solve_times_s": list(self._solve_times),
            "lp3_fallbacks": self._fallbacks,
            "solver_failures": 0,
        }

    def obstacle_predictions(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """What each robot of the last :meth:`act` plans with, over the obstacles' time
        horizon τ in ⌈τ/Δt⌉ steps (:func:`riskenv.policy.obstacle_predictions`): ORCA's
        velocity obstacles move the belief's mean at its mean velocity, μ + kΔt·v, and
        rvo-risk inflates them by the *current* covariance, so that is the covariance
        of every step."""
        if self._scenario is None or not self._scenario.n_obstacles:
            return {}
        dt = self._scenario.dt
        steps = max(1, math.ceil(self.config.time_horizon_obstacles / dt - 1e-9))
        k = np.arange(1, steps + 1)[:, None, None] * dt
        out = {}
        for agent in self._live:
            belief = self._beliefs[self._index[agent]]
            state = belief.state
            means = state[None, :, :2] + k * state[None, :, 2:]
            out[agent] = (
                means,
                np.broadcast_to(belief.covariance, (steps, *belief.covariance.shape)).copy(),
            )
        return out

    def overlays(self) -> tuple[Circle, ...]:
        """The first live robot's obstacle discs (belief mean, combined radius) last cycle."""
        return self._drawn


class RiskAwareORCA(ORCAPolicy):
    """ORCA with each obstacle inflated by κ(α)·σ_max of the robot's belief (policy
    ``rvo-risk``): a risk-aware ORCA the paper does not have. α defaults to 0.95."""

    OPTIONS = (*ORCAPolicy.OPTIONS, "alpha")

    def __init__(self, config: ORCAConfig | None = None, **options: Any) -> None:
        if (config is None or config.alpha is None) and "alpha" not in options:
            options["alpha"] = 0.95
        super().__init__(config, **options)
