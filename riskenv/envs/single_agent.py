"""The single-agent Gymnasium view: one ego robot learns, a registered policy drives the rest.

``gymnasium.make("riskenv/SingleRobotNav-v0", scenario="paper-3r2o")`` (registered when
``riskenv`` is imported) gives a ``gymnasium.Env`` for single-agent RL libraries. The
ego's observation, action, reward and info are exactly those of its agent in the
parallel environment; the other robots act through ``others`` (default ``rvo``), a
name from :mod:`riskenv.envs.registry`, on their own observations. The episode ends when
the ego arrives (``terminated``) or at the scenario's ``max_steps`` (``truncated``),
whatever the others are doing.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np

from riskenv.checks import is_integer
from riskenv.envs import registry
from riskenv.envs.navigation import parallel_env
from riskenv.envs.rewards import RewardWeights
from riskenv.scenarios.scenario import Scenario

ENV_ID = "riskenv/SingleRobotNav-v0"


class SingleRobotNavEnv(gymnasium.Env):
    """Robot ``ego`` of ``scenario`` as a single-agent Gymnasium environment.

    Args:
        scenario: a scenario name or :class:`~riskenv.scenarios.scenario.Scenario`.
        ego: index of the learning robot.
        others: the registered policy (or ``module:Class``) of the other robots.
        others_options: keyword options for that policy (e.g. ``{"alpha": 0.9}``).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        reward_weights: the reward's weights (:class:`~riskenv.envs.rewards.RewardWeights`).
        **overrides: Scenario fields to replace, as in :func:`riskenv.parallel_env`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(
        self,
        scenario: str | Scenario = "paper-3r2o",
        ego: int = 0,
        others: str = "rvo",
        others_options: Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        reward_weights: RewardWeights | None = None,
        **overrides: Any,
    ) -> None:
        self.parallel = parallel_env(
            scenario, render_mode=render_mode, reward_weights=reward_weights, **overrides
        )
        n = self.parallel.scenario.n_robots
        if not (is_integer(ego) and 0 <= ego < n):
            raise ValueError(f"ego must be a robot index in 0 … {n - 1}, got {ego!r}")
        self.ego = f"robot_{int(ego)}"
        self.others = registry.make(others, **dict(others_options or {})) if n > 1 else None
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.parallel.metadata["render_fps"]}
        self.observation_space = self.parallel.observation_space(self.ego)
        self.action_space = self.parallel.action_space(self.ego)
        self._obs: dict[str, np.ndarray] = {}
        self._over = True

    @property
    def scenario(self) -> Scenario:
        """The scenario of the underlying parallel environment."""
        return self.parallel.scenario

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` fixes the world and the other robots' policy."""
        super().reset(seed=seed)
        if seed is None and self.parallel.simulation.world is None:
            seed = int(self.np_random.integers(2**63))  # first reset: from Gymnasium's seed
        self._obs, infos = self.parallel.reset(seed=seed, options=options)
        if self.others is not None:
            self.others.reset(self.parallel, int(self.np_random.integers(2**63)))
        self._over = False
        return self._obs[self.ego], infos[self.ego]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the ego's command, the others' from their policy, for one Δt."""
        if self._over:
            raise RuntimeError("the episode is over (or not started): call reset()")
        actions = {self.ego: action}
        rest = {a: self._obs[a] for a in self.parallel.agents if a != self.ego}
        if rest:
            actions.update(self.others.act(rest))
        self._obs, rewards, terms, truncs, infos = self.parallel.step(actions)
        terminated, truncated = terms[self.ego], truncs[self.ego]
        self._over = terminated or truncated
        return self._obs[self.ego], rewards[self.ego], terminated, truncated, infos[self.ego]

    def render(self) -> np.ndarray | None:
        """As :meth:`riskenv.RiskNavEnv.render`."""
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="riskenv.envs.single_agent:SingleRobotNavEnv")
