"""Checking an actions dict and turning it into velocity commands.

An action is a velocity command (m/s), shape (2,). Values outside the box
``[-v_max, v_max]²`` are clipped to it (documented; the agent's info says
``action_clipped``). Actions for agents that have already finished (terminated or
truncated) are ignored, as PettingZoo's own converters do, so a loop over the last
observations works. NaN or inf, a wrong shape, a value that is not a real number
(a bool, complex, string, datetime or object), an unknown agent, or a live agent
without an action raise ``ValueError`` naming the agent.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def to_commands(
    actions: Mapping[str, Any],
    agents: Sequence[str],
    possible_agents: Sequence[str],
    v_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Commands for every possible agent, (N, 2) m/s (zero for finished ones), and
    an (N,) bool mask of the commands that were clipped into the box."""
    if not isinstance(actions, Mapping):
        raise ValueError(
            f"actions must be a dict from agent name to action, got {type(actions).__name__}"
        )
    values = [actions[a] for a in agents if a in actions]
    if len(actions) != len(agents) or len(values) != len(agents):
        _check_keys(actions, agents, possible_agents)
    n = len(possible_agents)
    if not agents:
        return np.zeros((n, 2)), np.zeros(n, dtype=bool)
    if len(agents) <= FLOAT_AGENTS_MAX:
        fast = _float_commands(values, agents, possible_agents, float(v_max))
        if fast is not None:
            return fast
    for agent, value in zip(agents, values, strict=True):
        _check_real(agent, value)
    try:
        stacked = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        stacked = None
    if stacked is None or stacked.shape != (len(agents), 2):
        for agent, value in zip(agents, values, strict=True):
            _check_one(agent, value)
    finite = np.isfinite(stacked)
    if not finite.all():
        bad = int(np.argmin(finite.all(axis=1)))
        raise ValueError(f"action for {agents[bad]} must be finite, got {stacked[bad].tolist()}")
    inside = np.minimum(np.maximum(stacked, -v_max), v_max)  # np.clip, without its wrapper
    changed = inside != stacked
    if len(agents) == n:  # every agent live: the commands are the clipped actions
        return inside, changed[:, 0] | changed[:, 1]
    commands, clipped = np.zeros((n, 2)), np.zeros(n, dtype=bool)
    index = [possible_agents.index(a) for a in agents]
    commands[index] = inside
    clipped[index] = changed[:, 0] | changed[:, 1]
    return commands, clipped


REAL_KINDS = "iuf"
"""numpy dtype kinds of real numbers (signed, unsigned, float); not bool or complex."""

FLOAT_AGENTS_MAX = 8
"""Up to this many live agents, actions that are all (2,) real arrays (the usual case)
are checked and clipped in plain floats (:func:`_float_commands`): numpy's cost per call
dominates on tiny arrays. The same doubles and errors as the array path."""


def _float_commands(
    values: list[Any], agents: Sequence[str], possible_agents: Sequence[str], v_max: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`to_commands` in plain floats when every value is a (2,) real ndarray (the
    usual case), else None (the array path then checks and raises)."""
    rows, changed, bad = [], [], None
    for agent, value in zip(agents, values, strict=True):
        if type(value) is not np.ndarray or value.shape != (2,):
            return None
        if value.dtype.kind not in REAL_KINDS:
            return None
        x, y = value.tolist()
        x, y = float(x), float(y)
        if bad is None and not (math.isfinite(x) and math.isfinite(y)):
            bad = f"action for {agent} must be finite, got {[x, y]}"  # once all are checked
        cx, cy = min(max(x, -v_max), v_max), min(max(y, -v_max), v_max)
        rows.append((cx, cy))
        changed.append(cx != x or cy != y)
    if bad is not None:
        raise ValueError(bad)
    n = len(possible_agents)
    if len(agents) == n:  # every agent live: the commands are the clipped actions
        return np.array(rows, dtype=np.float64).reshape(n, 2), np.array(changed, dtype=bool)
    commands, clipped = np.zeros((n, 2)), np.zeros(n, dtype=bool)
    index = [possible_agents.index(a) for a in agents]
    commands[index] = rows
    clipped[index] = changed
    return commands, clipped


def _check_real(agent: str, value: Any) -> None:
    """Raise a ``ValueError`` naming ``agent`` unless ``value`` holds real numbers only."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind in REAL_KINDS:
            return
        bad: Any = value
    elif isinstance(value, list | tuple):
        bad = next((v for v in value if not _is_real(v)), None)
        if bad is None:
            return
    else:
        try:
            array = np.asarray(value)
        except Exception:
            array = None
        if array is not None and array.dtype.kind in REAL_KINDS:
            return
        bad = value
    raise ValueError(
        f"action for {agent} must be real numbers (vx, vy) in m/s, got "
        f"{type(bad).__name__} {bad!r}"
        + (f" of dtype {bad.dtype}" if isinstance(bad, np.ndarray) else "")
    )


def _is_real(value: Any) -> bool:
    if isinstance(value, np.ndarray):
        return value.dtype.kind in REAL_KINDS
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _check_one(agent: str, value: Any) -> None:
    """Raise a ``ValueError`` that names ``agent`` if ``value`` is not a (2,) number array."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"action for {agent} must be a velocity (vx, vy) in m/s, got {value!r}"
        ) from None
    if array.shape != (2,):
        raise ValueError(
            f"action for {agent} must have shape (2,) (vx, vy in m/s), got shape "
            f"{array.shape}: {value!r}"
        )


def _check_keys(
    actions: Mapping[str, Any], agents: Sequence[str], possible_agents: Sequence[str]
) -> None:
    """Raise a ``ValueError`` for an unknown key or a live agent without an action."""
    for key in actions:
        if key not in possible_agents:
            raise ValueError(
                f"unknown agent {key!r} in actions; the agents are {', '.join(possible_agents)}"
            )
    missing = [a for a in agents if a not in actions]
    if missing:
        raise ValueError(
            f"no action for {', '.join(missing)}; step() needs one for every agent in env.agents"
        )
