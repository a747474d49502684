"""A shield for any policy: the MPC's hard first-step check applied to its commands.

:class:`Shield` wraps a policy instance; every control cycle it asks the policy for
its commands, then passes them robot by robot (in index order, as the MPC plans)
through :class:`controllers.safety.TeamCheck`, the check the ``mpc`` policy's safety
filter uses (:mod:`controllers.safety` has the induction that makes it hard): a
command that passes is returned unchanged; one that fails is replaced by the largest
of its scaled copies (``SafetyConfig.scales``) that passes, else by stopping, which
the induction makes always admissible. Without a cost to rank candidates (the MPC's
escalation re-solves and compares costs), the shield keeps as much of the policy's
command as it can.

The check covers robot–robot contact and walls, not obstacles (as the MPC's: its
obstacle terms are the risk-bounded cost's job). ``ShieldedPolicy`` (by path
``controllers.shield:ShieldedPolicy``, option ``policy=NAME``) builds any registered
policy and shields it, so ``--policy controllers.shield:ShieldedPolicy --option
policy=rvo`` runs a shielded ORCA through the harness; ``ppo`` takes
``shield=true`` itself.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np

from controllers.safety import TOLERANCE, SafetyConfig, SafetyGuard
from riskenv.checks import from_fields
from riskenv.envs import registry
from riskenv.policy import statistics as policy_statistics

SHIELD_RESOLUTIONS = ("scaled", "stop", "unresolved")
"""How a shield intervention ended: a scaled copy of the command, stopping, or
``unresolved`` (nothing passed, the least unsafe applied; the induction rules it out)."""


def _index(agent: str) -> int:
    return int(agent.rsplit("_", 1)[1])


class CommandShield:
    """The check of one episode's commands (module doc), for any policy's output.

    Args:
        config: the check's margins and the scales tried (``SafetyConfig``; its
            ``continuation`` is unused: there is no re-solve); ``enabled=False`` passes
            every command through unchecked.

    :meth:`reset` at the start of an episode, :meth:`filter` once per control cycle.
    """

    def __init__(self, config: SafetyConfig | None = None) -> None:
        config = SafetyConfig() if config is None else config
        if not isinstance(config, SafetyConfig):
            raise ValueError(f"shield config must be a SafetyConfig, got {config!r}")
        self.config = config
        self._guard: SafetyGuard | None = None
        self.events: list[tuple[int, int, str]] = []  # (cycle, robot, resolution)
        self._cycle = -1

    def reset(self, env: Any) -> None:
        """Prepare the check for a new episode of ``env``."""
        unwrapped = env.unwrapped
        self._guard = SafetyGuard(self.config, unwrapped.scenario)
        self._layout = unwrapped.observation_layout
        self._v_max = float(unwrapped.scenario.v_max)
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
            if not team.safe(i, applied):
                applied, name = self._replacement(i, applied)
                self.events.append((self._cycle, i, name))
                out[agent] = applied.astype(np.float32)
            team.commit(i, applied)
        return out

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

    def _replacement(self, i: int, command: np.ndarray) -> tuple[np.ndarray, str]:
        """The largest scaled copy of ``command`` that passes, else stopping."""
        team = self._guard.team
        candidates = [("scaled", s * command) for s in sorted(self.config.scales, reverse=True)]
        candidates.append(("stop", np.zeros(2)))
        rounded = [c.astype(np.float32).astype(float) for _, c in candidates]
        slack = [min(team.slack(i, c)) for c in rounded]
        for (name, _), c, worst in zip(candidates, rounded, slack, strict=True):
            if worst >= -TOLERANCE:
                return c, name
        return rounded[int(np.argmax(slack))], "unresolved"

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

    def __init__(self, policy: Any, config: SafetyConfig | None = None) -> None:
        missing = [m for m in ("reset", "act") if not callable(getattr(policy, m, None))]
        if missing:
            raise ValueError(
                f"Shield wraps a policy, got {policy!r} without {' or '.join(missing)}"
            )
        self.policy, self.shield = policy, CommandShield(config)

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
    shielded; ``safety`` the check's settings (a ``SafetyConfig`` or its fields).
    ``alpha`` from the harness is passed on only to a policy that takes it."""

    def __init__(
        self,
        policy: str,
        safety: SafetyConfig | Mapping[str, Any] | None = None,
        **options: Any,
    ) -> None:
        if not isinstance(policy, str) or policy.endswith("ShieldedPolicy"):
            raise ValueError(f"policy must name the policy to shield, got {policy!r}")
        if "alpha" in options and not registry.accepts(policy, "alpha"):
            options.pop("alpha")
        config = (
            from_fields(safety, SafetyConfig, "shield safety")
            if isinstance(safety, Mapping)
            else safety
        )
        super().__init__(registry.make(policy, **options), config)

    @classmethod
    def accepts_option(cls, option: str, options: Mapping[str, Any]) -> bool | None:
        """``alpha`` only when the shielded policy takes it (so the harness gives a
        shielded ``rvo`` one row, not one per α); ``None`` for anything else."""
        inner = options.get("policy")
        if option == "alpha" and isinstance(inner, str) and not inner.endswith("ShieldedPolicy"):
            return registry.accepts(inner, "alpha")
        return None
