"""A shield for any policy: the MPC's hard first-step check applied to its commands.

:class:`Shield` wraps a policy instance; every control cycle it asks the policy for
its commands, then passes them robot by robot (in index order, as the MPC plans)
through :class:`controllers.safety.TeamCheck`, the check the ``mpc`` policy's safety
filter uses (:mod:`controllers.safety` has the induction that makes it hard): a
command that passes is returned unchanged; without the obstacle look-ahead, one that
fails is replaced by the largest of its scaled copies (``SafetyConfig.scales``) that
passes, else by stopping, which the induction makes always admissible. Without a cost
to rank candidates (the MPC's escalation re-solves and compares costs), the shield
keeps as much of the policy's command as it can.

The hard check covers robot–robot contact and walls. Obstacles, known only through a
belief, are kept off by a look-ahead (:mod:`controllers.obstacle_check`, on by
default): each robot keeps the ``mpc`` policy's belief of the obstacles, and a command
whose held path comes within R_robot + R_obs + ``margin`` of a predicted mean fails
too. With the look-ahead on, a command that fails either check is replaced by the
candidate nearest to it (scaled copies, stopping, escape headings) that passes both;
with no such candidate, by the one that passes the hard check and keeps clearest of
the obstacles. (So with the look-ahead on, a command that fails only the hard check may
become an escape heading rather than a scaled copy, also where there are no obstacles.)

``ShieldedPolicy`` (by path ``controllers.shield:ShieldedPolicy``, option
``policy=NAME``) builds any registered policy and shields it, so ``--policy
controllers.shield:ShieldedPolicy --option policy=rvo`` runs a shielded ORCA through
the harness; ``ppo`` takes ``shield=true`` itself.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np

from controllers.belief import ObstacleBelief
from controllers.obstacle_check import (
    ObstacleCheckConfig,
    escape_commands,
    held_path,
    path_clearance,
)
from controllers.safety import TOLERANCE, SafetyConfig, SafetyGuard
from riskenv.checks import from_fields
from riskenv.envs import registry
from riskenv.policy import statistics as policy_statistics

SHIELD_RESOLUTIONS = ("scaled", "stop", "escape", "unresolved")
"""How a shield intervention ended: a scaled copy of the command, stopping, an escape
heading (with the obstacle look-ahead), or ``unresolved`` (nothing passed the hard check,
the least unsafe applied; the induction rules it out)."""


def _from_mapping(value: Any, kind: type, label: str) -> Any:
    """``value`` built as a ``kind`` when it is a mapping of its fields (an ``--option``),
    else as it is (a ``kind``, ``None``, or a wrong value ``CommandShield`` refuses)."""
    return from_fields(value, kind, label) if isinstance(value, Mapping) else value


def _index(agent: str) -> int:
    return int(agent.rsplit("_", 1)[1])


class CommandShield:
    """The check of one episode's commands (module doc), for any policy's output.

    Args:
        config: the check's margins and the scales tried (``SafetyConfig``; its
            ``continuation`` is unused: there is no re-solve); ``enabled=False`` passes
            every command through unchecked.
        obstacles: the obstacle look-ahead's settings (``ObstacleCheckConfig``; default
            on); ``enabled=False`` checks robots and walls only.

    :meth:`reset` at the start of an episode, :meth:`filter` once per control cycle.
    """

    def __init__(
        self, config: SafetyConfig | None = None, obstacles: ObstacleCheckConfig | None = None
    ) -> None:
        config = SafetyConfig() if config is None else config
        if not isinstance(config, SafetyConfig):
            raise ValueError(f"shield config must be a SafetyConfig, got {config!r}")
        obstacles = ObstacleCheckConfig() if obstacles is None else obstacles
        if not isinstance(obstacles, ObstacleCheckConfig):
            raise ValueError(f"shield obstacles must be an ObstacleCheckConfig, got {obstacles!r}")
        self.config, self.obstacles = config, obstacles
        self._guard: SafetyGuard | None = None
        self._beliefs: dict[int, ObstacleBelief] = {}
        self.events: list[tuple[int, int, str]] = []  # (cycle, robot, resolution)
        self._cycle = -1

    def reset(self, env: Any) -> None:
        """Prepare the check for a new episode of ``env``."""
        unwrapped = env.unwrapped
        scenario = unwrapped.scenario
        self._guard = SafetyGuard(self.config, scenario)
        self._layout = unwrapped.observation_layout
        self._scenario = scenario
        self._v_max = float(scenario.v_max)
        self._dt = float(scenario.dt)
        self._distance = (
            float(scenario.robot_radius) + float(scenario.obstacle_radius) + self.obstacles.margin
        )
        self._escapes = escape_commands(self._v_max, self.obstacles.headings)
        self._beliefs = {}
        self.events, self._cycle = [], -1

    def filter(
        self, observations: Mapping[str, np.ndarray], commands: Mapping[str, Any]
    ) -> dict[str, Any]:
        """``commands`` for the agents of ``observations``, each unchanged (the same
        object) if it passes the check, else replaced by a float32 command that does."""
        if self._guard is None:
            raise RuntimeError("call reset(env) before filter()")
        out = dict(commands)
        if not observations or not self.config.enabled:
            return out
        order = sorted(observations, key=_index)
        self._begin(order, observations)
        team = self._guard.team
        for agent in order:
            i = _index(agent)
            applied = self._as_applied(out[agent])
            rate = self._rating(i, observations[agent])
            if not (team.safe(i, applied) and rate(applied) >= 0):
                replaced, name = self._replacement(i, applied, rate)
                if name != "command":
                    self.events.append((self._cycle, i, name))
                    out[agent] = replaced.astype(np.float32)
                    applied = replaced
            team.commit(i, applied)
        return out

    def _rating(self, i: int, observation: np.ndarray):
        """The obstacle clearance (m) of a command of robot i from its belief, updated
        with this observation's measurements (always 0 without the look-ahead)."""
        if not self.obstacles.enabled or self._scenario.n_obstacles == 0:
            return lambda command: 0.0
        seen = self._layout.decode(np.asarray(observation, dtype=float))
        belief = self._beliefs.get(i)
        if belief is None:
            belief = ObstacleBelief.from_scenario(self._scenario, self.obstacles.belief)
            self._beliefs[i] = belief
        belief.observe(seen)
        if not belief.tracked.any():
            return lambda command: 0.0
        means, _ = belief.predict(self.obstacles.horizon)
        k, lower, upper = self.obstacles.horizon, *self._guard.box

        def rate(command: np.ndarray) -> float:
            path = held_path(seen.position, command, self._dt, k, lower, upper)
            return float(path_clearance(path, means, self._distance))

        return rate

    def _as_applied(self, command: Any) -> np.ndarray:
        """The command as the environment applies it: float32, clipped into the box."""
        value = np.asarray(command, dtype=np.float32).astype(float)
        return np.clip(value, -self._v_max, self._v_max)

    def _begin(self, order: list[str], observations: Mapping[str, np.ndarray]) -> None:
        """Start the cycle from the first robot's view of the team (as the MPC does)."""
        first = _index(order[0])
        seen = self._layout.decode(np.asarray(observations[order[0]], dtype=float))
        positions = np.insert(seen.other_positions, first, seen.position, axis=0)
        velocities = np.insert(seen.other_velocities, first, seen.velocity, axis=0)
        live = np.isin(np.arange(len(positions)), [_index(a) for a in order])
        self._guard.begin(positions, velocities, live)
        self._cycle += 1

    def _replacement(self, i: int, command: np.ndarray, rate) -> tuple[np.ndarray, str]:
        """Without the look-ahead: the largest scaled copy of ``command`` that passes,
        else stopping. With it: of the candidates that pass the hard check, the nearest
        to ``command`` that keeps clear of the obstacles (of equally near ones the
        clearest), else the clearest (``command`` itself when it is that one)."""
        team = self._guard.team
        candidates = [("scaled", s * command) for s in sorted(self.config.scales, reverse=True)]
        candidates.append(("stop", np.zeros(2)))
        if self.obstacles.enabled:
            candidates.insert(0, ("command", command))
            candidates += [("escape", e) for e in self._escapes]
        rounded = [c.astype(np.float32).astype(float) for _, c in candidates]
        slack = [min(team.slack(i, c)) for c in rounded]
        safe = [k for k, worst in enumerate(slack) if worst >= -TOLERANCE]
        if not safe:
            return rounded[int(np.argmax(slack))], "unresolved"
        if not self.obstacles.enabled:
            return rounded[safe[0]], candidates[safe[0]][0]
        clearance = {k: rate(rounded[k]) for k in safe}
        clear = [k for k in safe if clearance[k] >= 0]
        if clear:
            near = lambda k: (float(np.sum((rounded[k] - command) ** 2)), -clearance[k])  # noqa: E731
            best = min(clear, key=near)  # the nearest; of equally near ones, the clearest
        else:
            best = max(safe, key=lambda k: clearance[k])
        return rounded[best], candidates[best][0]

    def statistics(self) -> dict[str, Any]:
        """``shield_interventions`` (robots and cycles whose command failed the check),
        how each ended (``shield_resolutions``), the (cycle, robot, resolution) events,
        and ``safety_interventions``, the same count, the harness's column."""
        ends = Counter(name for *_, name in self.events)
        return {
            "safety_interventions": len(self.events),
            "shield_interventions": len(self.events),
            "shield_resolutions": {name: ends[name] for name in SHIELD_RESOLUTIONS},
            "shield_events": list(self.events),
        }


class Shield:
    """``policy`` with every command passed through a :class:`CommandShield`.

    Other attributes (``statistics`` aside, which adds the shield's counts, summing
    ``safety_interventions`` with the policy's own) are the policy's, so overlays and
    obstacle predictions reach the harness as before.
    """

    def __init__(
        self,
        policy: Any,
        config: SafetyConfig | None = None,
        obstacles: ObstacleCheckConfig | None = None,
    ) -> None:
        missing = [m for m in ("reset", "act") if not callable(getattr(policy, m, None))]
        if missing:
            raise ValueError(
                f"Shield wraps a policy, got {policy!r} without {' or '.join(missing)}"
            )
        self.policy, self.shield = policy, CommandShield(config, obstacles)

    def __getattr__(self, name: str) -> Any:
        if name in ("policy", "shield"):  # not set yet (e.g. while unpickling)
            raise AttributeError(name)
        return getattr(self.policy, name)

    def reset(self, env: Any, seed: int | None = None) -> None:
        """Reset the policy, then the shield, for a new episode of ``env``."""
        self.policy.reset(env, seed)
        self.shield.reset(env)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The policy's commands, each unchanged if it passes the check, else replaced."""
        return self.shield.filter(observations, self.policy.act(observations))

    def statistics(self) -> dict[str, Any]:
        """The policy's statistics and the shield's (:meth:`CommandShield.statistics`)."""
        stats = policy_statistics(self.policy)
        own = self.shield.statistics()
        own["safety_interventions"] += stats.get("safety_interventions", 0)
        return {**stats, **own}


class ShieldedPolicy(Shield):
    """The registered (or ``module:Class``) policy ``policy`` built with ``options``,
    shielded; ``safety`` the hard check's settings (a ``SafetyConfig`` or its fields),
    ``obstacles`` the look-ahead's (an ``ObstacleCheckConfig`` or its fields, e.g.
    ``--option 'obstacles={enabled=false}'``). ``alpha`` from the harness is passed on
    only to a policy that takes it."""

    def __init__(
        self,
        policy: str,
        safety: SafetyConfig | Mapping[str, Any] | None = None,
        obstacles: ObstacleCheckConfig | Mapping[str, Any] | None = None,
        **options: Any,
    ) -> None:
        if not isinstance(policy, str) or policy.endswith("ShieldedPolicy"):
            raise ValueError(f"policy must name the policy to shield, got {policy!r}")
        if "alpha" in options and not registry.accepts(policy, "alpha"):
            options.pop("alpha")
        config = _from_mapping(safety, SafetyConfig, "shield safety")
        look = _from_mapping(obstacles, ObstacleCheckConfig, "shield obstacles")
        super().__init__(registry.make(policy, **options), config, look)

    @classmethod
    def accepts_option(cls, option: str, options: Mapping[str, Any]) -> bool | None:
        """``alpha`` only when the shielded policy takes it (so the harness gives a
        shielded ``rvo`` one row, not one per α); ``None`` for anything else."""
        inner = options.get("policy")
        if option == "alpha" and isinstance(inner, str) and not inner.endswith("ShieldedPolicy"):
            return registry.accepts(inner, "alpha")
        return None
