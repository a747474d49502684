"""The policy protocol every controller implements, and the trivial ``random`` reference.

A policy is anything with ``reset(env, seed)`` and ``act(observations) -> actions``,
duck-typed like stable-baselines3's ``evaluate_policy`` ``predict``. Optional extras
the harness reads if present: ``statistics()`` (per-run numbers such as solve times),
``overlays()`` (shapes for the renderer, e.g. inflated safety discs) and
``obstacle_predictions()`` (what the policy believes the obstacles will do, read by
:mod:`riskenv.calibrate`; see :func:`obstacle_predictions`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from riskenv.envs.navigation import RiskNavEnv
from riskenv.sim.overlays import Shape


@runtime_checkable
class Policy(Protocol):
    """Maps every live robot's observation to its velocity command."""

    def reset(self, env: RiskNavEnv, seed: int | None = None) -> None:
        """Prepare for an episode of ``env`` (read its scenario; seed any randomness)."""

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions for the agents in ``observations`` (the env's live agents)."""


def statistics(policy: object) -> dict[str, Any]:
    """The policy's per-run statistics, ``{}`` if it keeps none.

    Conventional keys: ``solve_times_s`` (list of seconds per solve), ``iterations``
    (list), ``solver_failures`` (int).
    """
    method = getattr(policy, "statistics", None)
    return dict(method()) if callable(method) else {}


def overlays(policy: object) -> Sequence[Shape]:
    """Shapes the policy offers for drawing, ``()`` if it offers none."""
    method = getattr(policy, "overlays", None)
    return tuple(method()) if callable(method) else ()


Predictions = dict[str, tuple[np.ndarray, np.ndarray]]
"""Per agent that acted: predicted obstacle position means (N, M, 2) in m and position
covariances (N, M, 2, 2) in m², for the times t + kΔt, k = 1 … N."""


def obstacle_predictions(policy: object, name: str | None = None) -> Predictions:
    """The obstacle predictions ``policy`` made in its last ``act``.

    The protocol: a method ``obstacle_predictions()`` returning :data:`Predictions`, for
    every agent of that ``act``, made from the observations at time t (after that
    step's measurement update) for the times t + kΔt, k = 1 … N (N is the policy's own
    horizon). ``TypeError`` naming the policy (``name``, else its class) when it has
    no such method; ``ValueError`` for arrays of the wrong shape.
    """
    method = getattr(policy, "obstacle_predictions", None)
    label = name or type(policy).__name__
    if not callable(method):
        raise TypeError(
            f"policy {label!r} does not expose obstacle predictions: it needs a method "
            "obstacle_predictions() -> {agent: (means (N, M, 2), covariances (N, M, 2, 2))} "
            "(riskenv.policy.obstacle_predictions)"
        )
    out: Predictions = {}
    for agent, (means, covs) in dict(method()).items():
        means, covs = np.asarray(means, dtype=float), np.asarray(covs, dtype=float)
        if means.ndim != 3 or means.shape[2] != 2 or covs.shape != (*means.shape, 2):
            raise ValueError(
                f"policy {label!r} predicted means {means.shape} and covariances "
                f"{covs.shape} for {agent}; expected (N, M, 2) and (N, M, 2, 2)"
            )
        out[agent] = (means, covs)
    return out


def configure(
    policy: object, config: Any, default: type, options: Mapping[str, Any], hint: str = ""
) -> Any:
    """The dataclass ``config`` (``default()`` if ``None``) with ``options`` replaced.

    For policies that take a config and forward ``**options``: the accepted names are
    ``type(policy).OPTIONS`` (which :mod:`riskenv.envs.registry` reads too); an unknown one
    raises ``ValueError`` naming it, the accepted ones and ``hint``.
    """
    allowed = set(type(policy).OPTIONS) - {"config"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(
            f"unknown {type(policy).__name__} option(s) {', '.join(map(repr, unknown))}; "
            f"options are: {', '.join(sorted(allowed))}{hint}"
        )
    return dataclasses.replace(config if config is not None else default(), **options)


class RandomPolicy:
    """Uniformly random velocity commands in the action box: the trivial reference."""

    def __init__(self) -> None:
        self._rng = np.random.default_rng()
        self._v_max = 1.0

    def reset(self, env: RiskNavEnv, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)
        self._v_max = env.unwrapped.scenario.v_max

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        v = self._v_max
        return {a: self._rng.uniform(-v, v, 2).astype(np.float32) for a in observations}
