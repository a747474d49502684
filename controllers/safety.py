"""A hard check of every robot's first step before it is applied (the MPC's safety filter).

The MPC's collision terms are soft, so a solve may return a first step that brings two
robots into contact or a robot past a wall. The robots are single integrators and can
always stop within one step, which makes a hard check enough, by induction over the
planning order of one control cycle:

* robot i's step is checked against the steps *committed* this cycle by the robots
  that planned before it (segment against segment, both moving, time-synchronised), and
  against the *stop path* of every robot that plans after it or is parked;
* so when a later robot j has to stop, its stop path is exactly what every earlier
  robot checked against: stopping is always an admissible candidate, and the applied
  steps of the whole team keep every pair at the pair's limit.

The path of a step is what the physics does with a command, not only the segment
p_0 → p_1: a short coast at the velocity w the disc had, then the command
(:mod:`controllers.step_paths`). w is estimated from the observed mean velocity v̄ of the
last step: w_k = (n·v̄ − w_{k−1})/(n − 1).

Limits: two robots must keep ℓ = min(2·R_robot + contact_margin, their distance when
both stop) — the contact distance plus a margin smaller than the planning radius R_rr,
so that dense swaps do not freeze; a pair already closer than that may not get closer.
A robot's centre must stay in the wall box inset by R_robot + wall_margin, grown to
contain its stop path. Every robot's path therefore stays outside contact.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from controllers.cost import CostWeights, PlanningProblem, cost
from controllers.solver import solve
from controllers.step_paths import (
    coast_velocity,
    one_step_path,
    path_slack,
    stop_paths,
)
from riskenv.checks import is_number

TOLERANCE = 1e-9
"""Slack (m) below zero still counted safe: round-off of equal sums computed twice."""


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of the hard first-step check (see the module docstring).

    Attributes:
        enabled: check and escalate (``False``: the MPC applies its solution unchecked,
            as before issue 12; kept to measure what the check changes).
        contact_margin: robots keep 2·R_robot + this (m) apart; 0.03 m, under the
            planning radius R_rr = 2·R_robot + 0.10 m, so that swaps still pass.
        wall_margin: a robot's centre keeps R_robot + this (m) from every wall.
        continuation: factor on the robot and wall weights of the re-solve that is the
            first escalation stage.
        scales: fractions of the solution's first command tried as candidates.
    """

    enabled: bool = True
    contact_margin: float = 0.03
    wall_margin: float = 0.02
    continuation: float = 10.0
    scales: tuple[float, ...] = (0.75, 0.5, 0.25)

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"safety enabled must be True or False, got {self.enabled!r}")
        for key in ("contact_margin", "wall_margin"):
            value = getattr(self, key)
            if not (is_number(value) and value >= 0):
                raise ValueError(f"safety {key} must be a number >= 0, got {value!r}")
        factor = self.continuation
        if not (is_number(factor) and factor >= 1):
            raise ValueError(f"safety continuation must be a number >= 1, got {factor!r}")
        scales = tuple(self.scales)
        if not all(is_number(s) and 0 < s < 1 for s in scales):
            raise ValueError(f"safety scales must lie in (0, 1), got {self.scales!r}")
        object.__setattr__(self, "scales", scales)


# --------------------------------------------------------------------------- one cycle


class TeamCheck:
    """One control cycle's hard check of the team's first steps (module docstring).

    Built from every robot's position, coast velocity and liveness at the cycle's start;
    :meth:`slack` rates a candidate step of robot i, :meth:`commit` records the applied
    one. Robots not yet committed (and parked ones) count with their stop paths.
    """

    def __init__(
        self,
        positions: np.ndarray,
        coasts: np.ndarray,
        *,
        dt: float,
        substeps: int,
        distance: float,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> None:
        positions = np.asarray(positions, dtype=float)
        self._n = len(positions)
        self._dt, self._substeps = float(dt), int(substeps)
        self._p0 = positions
        self._coast = np.asarray(coasts, dtype=float) * (self._dt / self._substeps)
        self.paths, stop = stop_paths(positions, self._coast, self._substeps)
        self.limits = np.minimum(distance, stop)  # ℓ per pair (stop is symmetric)
        self._lower = np.minimum(lower, self.paths.min(axis=1))  # grown to hold the stop path
        self._upper = np.maximum(upper, self.paths.max(axis=1))

    def path(self, i: int, command: np.ndarray) -> np.ndarray:
        """(4, 2) path of robot i under velocity ``command`` (m/s)."""
        d = self._dt * np.asarray(command, dtype=float)
        return one_step_path(self._p0[i], self._coast[i], d, self._substeps)

    def slack(self, i: int, command: np.ndarray) -> tuple[float, float]:
        """(robot slack, wall slack) in m of robot i's step under ``command``; a step is
        safe when both are >= -TOLERANCE."""
        path = self.path(i, command)
        return path_slack(path, self.paths, i, self.limits[i], self._lower[i], self._upper[i])

    def safe(self, i: int, command: np.ndarray) -> bool:
        """Whether robot i's step under ``command`` keeps every limit."""
        return min(self.slack(i, command)) >= -TOLERANCE

    def commit(self, i: int, command: np.ndarray) -> None:
        """Record robot i's applied command: later robots check against its path."""
        self.paths[i] = self.path(i, command)


def with_continuation(weights: CostWeights, factor: float) -> CostWeights:
    """The cost weights with the robot and wall penalties multiplied by ``factor``."""
    return dataclasses.replace(weights, robot=weights.robot * factor, wall=weights.wall * factor)


def resolve(
    problem: PlanningProblem,
    start: np.ndarray,
    weights: CostWeights,
    *,
    v_max: float,
    solver: str,
    max_iterations: int,
) -> np.ndarray | None:
    """Commands (N, 2) minimising ``weights``' cost from ``start`` with the MPC's
    solver (:func:`controllers.solver.solve`); ``None`` if the solve fails."""
    result = solve(
        problem, weights, np.reshape(start, (-1, 2)), v_max=v_max, solver=solver,
        max_iterations=max_iterations,
    )  # fmt: skip
    return None if result.outcome == "failed" else result.commands


def obstacle_clearance(problem: PlanningProblem, command: np.ndarray) -> float:
    """Smallest d − R_safe (m) of the step's end p_1 to the belief's predicted means μ_1
    (the cost's distance, elliptical under the ``"ellipse"`` inflation); inf without
    obstacles."""
    end = problem.position + problem.dt * np.asarray(command, dtype=float)
    return _clearance(end, problem.obstacle_means[0], problem.obstacle_metric[0], problem.r_safe[0])


@njit(cache=True)
def _clearance(p, means, metric, r_safe):
    """min over obstacles j of sqrt(eᵀ G_j e) − R_safe_j, e = p − μ_j; inf for none."""
    best = np.inf
    for j in range(means.shape[0]):
        ex, ey = p[0] - means[j, 0], p[1] - means[j, 1]
        gx = metric[j, 0, 0] * ex + metric[j, 0, 1] * ey
        gy = metric[j, 1, 0] * ex + metric[j, 1, 1] * ey
        best = min(best, np.sqrt(max(ex * gx + ey * gy, 0.0)) - r_safe[j])
    return best


def _applied(commands: np.ndarray) -> np.ndarray:
    """The plan with its first command rounded as the environment receives it (float32)."""
    out = np.array(commands, dtype=float)
    out[0] = out[0].astype(np.float32)
    return out


RESOLUTIONS = ("continuation", "shifted", "scaled", "stop", "solution", "unresolved")
"""How an intervention ended: the re-solve, a candidate (``solution``: the first solve,
safe only if the check failed on its float32 rounding, never in practice), or
``unresolved``: no candidate safe, the least unsafe applied (the induction rules it out)."""


class SafetyGuard:
    """The MPC's safety filter: per cycle a :class:`TeamCheck`, per robot the escalation.

    :meth:`begin` starts a cycle from the robots' positions and observed velocities;
    :meth:`filter` returns the plan to apply for one robot and commits its first step.
    Escalation when the solution's first step is unsafe (one *intervention*): (1) re-solve
    from the solution with the robot and wall weights raised by ``continuation``; (2) the
    cheapest safe candidate (the MPC cost) among the re-solved and the first solution,
    the previous plan shifted, the first command scaled by each of ``scales``, and
    stopping (always safe, by the induction of the module docstring).
    """

    def __init__(self, config: SafetyConfig, scenario: Any) -> None:
        self.config = config
        self._dt, self._substeps = float(scenario.dt), int(scenario.physics_substeps)
        r = float(scenario.robot_radius)
        self._distance = 2 * r + config.contact_margin
        inset = r + config.wall_margin
        self._lower = np.full(2, inset)
        self._upper = np.asarray(scenario.workspace, dtype=float) - inset
        self._coasts = np.zeros((scenario.n_robots, 2))
        self._cycle = -1
        self.events: list[tuple[int, int, str]] = []  # (cycle, robot, resolution)
        self.obstacle_reports = self.unavoidable = 0
        self.begin_times: list[float] = []  # per cycle
        self.check_times: list[float] = []  # per robot and cycle without a violation
        self.escalation_times: list[float] = []  # per intervention

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) corners (m) of the box a robot's centre must stay in: the walls
        inset by R_robot + ``wall_margin``."""
        return self._lower, self._upper

    def begin(self, positions: np.ndarray, velocities: np.ndarray, live: np.ndarray) -> None:
        """Start a cycle: (n, 2) positions (m), observed mean velocities (m/s), live mask."""
        start = time.perf_counter()
        coasts = coast_velocity(velocities, self._coasts, self._substeps)
        self._coasts = np.where(np.asarray(live)[:, None], coasts, 0.0)  # parked: static
        self._cycle += 1
        self.team = TeamCheck(
            positions, self._coasts, dt=self._dt, substeps=self._substeps,
            distance=self._distance, lower=self._lower, upper=self._upper,
        )  # fmt: skip
        self.begin_times.append(time.perf_counter() - start)

    def filter(
        self,
        i: int,
        problem: PlanningProblem,
        commands: np.ndarray,
        shifted: np.ndarray,
        weights: CostWeights,
        resolver: Callable[[np.ndarray, CostWeights], np.ndarray | None],
    ) -> np.ndarray:
        """The plan robot i applies (its first step safe), committed to this cycle."""
        start = time.perf_counter()
        plan = _applied(commands)
        if not self.team.safe(i, plan[0]):
            plan = self._escalate(i, problem, plan, shifted, weights, resolver)
            self.escalation_times.append(time.perf_counter() - start)
        else:
            self.check_times.append(time.perf_counter() - start)
        self.team.commit(i, plan[0])
        self._report(problem, plan[0], commands, shifted)
        return plan

    def _escalate(self, i, problem, plan, shifted, weights, resolver) -> np.ndarray:
        again = resolver(plan, with_continuation(weights, self.config.continuation))
        again = None if again is None else _applied(again)
        if again is not None and self.team.safe(i, again[0]):
            self.events.append((self._cycle, i, "continuation"))
            return again
        candidates = [("solution", plan), ("shifted", _applied(shifted))]
        if again is not None:
            candidates.insert(0, ("continuation", again))
        for s in self.config.scales:
            candidates.append(("scaled", _applied(np.vstack([s * plan[:1], plan[1:]]))))
        candidates.append(("stop", np.vstack([np.zeros((1, 2)), plan[1:]])))
        slack = [min(self.team.slack(i, c[0])) for _, c in candidates]
        safe = [k for k, s in enumerate(slack) if s >= -TOLERANCE]
        if safe:
            best = min(safe, key=lambda k: cost(candidates[k][1], problem, weights))
            name = candidates[best][0]
        else:
            best, name = int(np.argmax(slack)), "unresolved"
        self.events.append((self._cycle, i, name))
        return candidates[best][1]

    def _report(self, problem, applied, commands, shifted) -> None:
        """Count a first step inside R_safe of a predicted mean, and ``unavoidable`` when
        no candidate (solution, shifted plan, scaled commands, stop) keeps R_safe."""
        if obstacle_clearance(problem, applied) >= 0:
            return
        self.obstacle_reports += 1
        options = [commands[0], shifted[0], np.zeros(2)]
        options += [s * commands[0] for s in self.config.scales]
        if all(obstacle_clearance(problem, u) < 0 for u in options):
            self.unavoidable += 1

    def statistics(self) -> dict[str, Any]:
        """Interventions (one per robot and cycle whose solution failed the check), how
        each ended, the obstacle reports and the wall times (s) of each cycle's set-up,
        of each check that passed and of each escalation."""
        ends = Counter(name for *_, name in self.events)
        return {
            "safety_interventions": len(self.events),
            "safety_resolutions": {name: ends[name] for name in RESOLUTIONS},
            "safety_events": list(self.events),
            "obstacle_reports": self.obstacle_reports,
            "unavoidable": self.unavoidable,
            "safety_begin_times_s": list(self.begin_times),
            "safety_check_times_s": list(self.check_times),
            "safety_escalation_times_s": list(self.escalation_times),
        }
