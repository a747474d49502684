"""The environment for multi-agent RL libraries beyond stable-baselines3: TorchRL.

TorchRL's ``PettingZooWrapper`` reads each agent's info keys from ``reset()`` and then
needs every step's infos to hold the same keys, each a number. riskenv's infos differ
(``reset`` gives ``distance_to_goal``; ``step`` adds ``cost``, ``collisions``,
``action_clipped`` and the ``reward_terms`` dict), so :class:`FlatInfos` gives every
agent the same numbers, :data:`INFO_KEYS`, at reset and at every step::

    from riskenv.marl import torchrl_env
    env = torchrl_env("paper-3r2o", max_steps=200, seed=7)   # pip install 'riskenv[torchrl]'
    rollout = env.rollout(100)      # a TensorDict: ("robot", "observation"), ("next", …)

Robots form one group, ``"robot"``; ``"mask"`` marks the robots still driving (an
arrived robot leaves ``env.agents``), and ``return_state=True`` adds the global
:meth:`~riskenv.RiskNavEnv.state` for a centralised critic.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from pettingzoo.utils.wrappers import BaseParallelWrapper

from riskenv.envs.navigation import RiskNavEnv, parallel_env
from riskenv.envs.rewards import RewardWeights

REWARD_TERMS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RewardWeights))
"""The names of the reward terms (:mod:`riskenv.envs.rewards`)."""
INFO_KEYS: tuple[str, ...] = (
    "distance_to_goal", "cost", "collisions", "action_clipped",
    *(f"reward_{term}" for term in REWARD_TERMS),
)  # fmt: skip
"""The info of every agent under :class:`FlatInfos`: numbers only, the same keys always."""


class FlatInfos(BaseParallelWrapper):
    """``env`` with each agent's info flattened to :data:`INFO_KEYS` (the reward terms as
    ``reward_<term>``), zeros for what a reset has not measured yet."""

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, {a: _flat(info) for a, info in infos.items()}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        return obs, rewards, terminations, truncations, {a: _flat(i) for a, i in infos.items()}


def _flat(info: dict[str, Any]) -> dict[str, float]:
    terms = info.get("reward_terms", {})
    flat = {**info, **{f"reward_{t}": terms.get(t, 0.0) for t in REWARD_TERMS}}
    return {key: float(flat.get(key, 0.0)) for key in INFO_KEYS}


def torchrl_env(
    scenario: Any = "paper-3r2o",
    *,
    seed: int | None = None,
    return_state: bool = False,
    **kwargs: Any,
) -> Any:
    """A TorchRL ``PettingZooWrapper`` of ``parallel_env(scenario, **kwargs)``
    (:class:`FlatInfos`, ``use_mask=True``); ``ImportError`` naming the extra without it."""
    try:
        from torchrl.envs import PettingZooWrapper
    except ImportError as err:
        raise ImportError("torchrl_env needs TorchRL: pip install 'riskenv[torchrl]'") from err
    env: RiskNavEnv = parallel_env(scenario, **kwargs)
    return PettingZooWrapper(FlatInfos(env), use_mask=True, seed=seed, return_state=return_state)
