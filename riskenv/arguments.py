"""Checks of the harness's arguments that :class:`riskenv.evaluate.Evaluation` does not
make itself: the types of :func:`riskenv.evaluate.run`'s arguments, the episode
timeout, and the resolved options of a policy row (what ``--resume`` compares)."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from typing import Any

from riskenv import registry
from riskenv.checks import is_real
from riskenv.results import to_json
from riskenv.scenario import Scenario

GRID_ARGUMENTS = {
    "policies": ("mpc",),
    "alphas": (0.95,),
    "scenario": "paper-3r2o",
    "seed": None,
    "episodes": 1,
    "options": None,
}
"""The arguments of ``run()`` that a sweep replaces, with their defaults."""


def check_timeout(value: Any) -> float | None:
    """The episode timeout in seconds, ``None`` for no limit (``None``, 0 or inf);
    ``ValueError`` unless a number >= 0."""
    if value is None:
        return None
    if not is_real(value) or math.isnan(value) or value < 0:
        raise ValueError(
            f"episode_timeout must be a number of seconds > 0 (0 or None: no limit), got {value!r}"
        )
    return None if value == 0 or math.isinf(value) else float(value)


def _path_like(value: Any) -> bool:
    return isinstance(value, str | os.PathLike) and os.fspath(value) != ""


def check_run_arguments(args: Mapping[str, Any]) -> None:
    """``ValueError`` naming the first argument of ``run()`` (``args``: its locals) of
    the wrong type, or one that a given ``sweep`` contradicts."""
    sweep = args["sweep"]
    if sweep is not None:
        from riskenv.sweep import Sweep

        if not (isinstance(sweep, Sweep) or _path_like(sweep)):
            raise ValueError(f"sweep must be a Sweep or the path of a sweep file, got {sweep!r}")
        given = [k for k, default in GRID_ARGUMENTS.items() if _given(args[k], default)]
        if given:
            raise ValueError(f"a sweep gives the grid; leave out {', '.join(given)}")
    scenario = args["scenario"]
    if not (isinstance(scenario, Scenario) or (isinstance(scenario, str) and scenario)):
        raise ValueError(f"scenario must be a scenario name or a Scenario, got {scenario!r}")
    for name in ("options", "overrides"):
        if args[name] is not None and not isinstance(args[name], Mapping):
            raise ValueError(f"{name} must be a dict, got {args[name]!r}")
    for name in ("plot", "progress", "resume"):
        if not isinstance(args[name], bool):
            raise ValueError(f"{name} must be True or False, got {args[name]!r}")
    for name in ("out", "video"):
        if args[name] is not None and not _path_like(args[name]):
            raise ValueError(f"{name} must be a non-empty path, got {args[name]!r}")
    if not isinstance(args["backend"], str):
        raise ValueError(f"backend must be a string, got {args['backend']!r}")
    address = args["address"]
    if address is not None and not (isinstance(address, str) and address):
        raise ValueError(f"address must be a non-empty string (host:port), got {address!r}")


def _given(value: Any, default: Any) -> bool:
    try:
        return bool(value != default)
    except Exception:  # an object whose comparison fails was certainly given
        return True


def resolved_options(spec: str, given: Mapping[str, Any], alpha: float) -> dict[str, Any]:
    """Build the policy ``spec`` with ``given`` (and ``alpha`` if it takes one) and
    return its options with the defaults filled in: the fields of its ``config``
    dataclass (α left out: each row has its own) and the ``given`` ones, as JSON data
    (other values as their ``repr``). ``ValueError`` if ``spec`` cannot be built, or
    builds no policy (:func:`riskenv.registry.make`)."""
    takes_alpha = registry.accepts(spec, "alpha")
    try:
        policy = registry.make(spec, **given, **({"alpha": alpha} if takes_alpha else {}))
    except ValueError:
        raise
    except Exception as err:  # a factory that cannot be called so, a constructor that fails
        raise ValueError(
            f"policy {spec!r} could not be built: {type(err).__name__}: {err}"
        ) from None
    config = getattr(policy, "config", None)
    found: dict[str, Any] = {}
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        found = {k: v for k, v in dataclasses.asdict(config).items() if k != "alpha"}
    found.update({k: v for k, v in given.items() if k not in found})
    return {k: _plain(v) for k, v in sorted(found.items())}


def _plain(value: Any) -> Any:
    """``value`` as JSON data: numbers, strings, lists and dicts as they are, else repr."""
    value = to_json(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value if value is None or isinstance(value, bool | int | float | str) else repr(value)
