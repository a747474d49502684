"""The argparse types that ``evaluate`` and ``calibrate`` share, and the checks of the
harness's arguments that :class:`riskenv.evaluate.Evaluation` does not
make itself: the types of :func:`riskenv.evaluate.run`'s arguments, the episode
timeout, and the resolved options of a policy row (what ``--resume`` compares)."""

from __future__ import annotations

import argparse
import math
import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from riskenv.checks import check_alpha, check_count, is_real
from riskenv.results.files import to_json
from riskenv.scenarios.scenario import Scenario, unknown_fields

GRID_ARGUMENTS = {
    "policies": ("mpc",),
    "alphas": (0.95,),
    "scenario": "paper-3r2o",
    "seed": None,
    "episodes": 1,
    "options": None,
}
"""The arguments of ``run()`` that a sweep replaces, with their defaults."""


MAX_TIMEOUT_S = 1e7
"""The longest episode timeout (s, about 115 days): the timers of every backend take it."""


def check_timeout(value: Any) -> float | None:
    """The episode timeout in seconds, ``None`` for no limit (``None``, 0 or inf);
    ``ValueError`` unless a number >= 0 and at most :data:`MAX_TIMEOUT_S`."""
    if value is None:
        return None
    if not is_real(value) or math.isnan(value) or value < 0:
        raise ValueError(
            f"episode_timeout must be a number of seconds > 0 (0 or None: no limit), got {value!r}"
        )
    if math.isfinite(value) and value > MAX_TIMEOUT_S:
        raise ValueError(
            f"episode_timeout must be at most {MAX_TIMEOUT_S:g} s (0 or None: no limit), "
            f"got {value!r}"
        )
    return None if value == 0 or math.isinf(value) else float(value)


def _path_like(value: Any) -> bool:
    return isinstance(value, str | os.PathLike) and os.fspath(value) != ""


def check_run_arguments(args: Mapping[str, Any]) -> None:
    """``ValueError`` naming the first argument of ``run()`` (``args``: its locals) of
    the wrong type, or one that a given ``sweep`` contradicts."""
    sweep = args["sweep"]
    if sweep is not None:
        from riskenv.sweep.grid import Sweep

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
    for name in ("plot", "progress", "resume", "overwrite", "force_resume"):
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


def plain_options(resolved: Mapping[str, Any]) -> dict[str, Any]:
    """A policy row's resolved options (:func:`riskenv.sweep.grid.resolve_options`) as JSON
    data, what ``--resume`` compares: numbers, strings, lists and dicts as they are, other
    values as their ``repr``."""
    return {k: _plain(v) for k, v in sorted(resolved.items())}


def _plain(value: Any) -> Any:
    """``value`` as JSON data: numbers, strings, lists and dicts as they are, else repr."""
    value = to_json(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value if value is None or isinstance(value, bool | int | float | str) else repr(value)


# ------------------------------------------------------------- argparse types


def timeout_arg(text: str) -> float | None:
    """``--episode-timeout``: seconds >= 0, 0 for no limit (``None``)."""
    message = f"episode-timeout must be a number of seconds >= 0 (0: no limit), got {text!r}"
    try:
        value = float(text)
        if value > MAX_TIMEOUT_S and math.isfinite(value):
            message = (
                f"episode-timeout must be at most {MAX_TIMEOUT_S:g} s (0: no limit), got {text!r}"
            )
        return check_timeout(value)
    except ValueError:
        raise argparse.ArgumentTypeError(message) from None


def alpha_arg(text: str) -> float:
    """An ``--alpha`` value: a number in (0, 1)."""
    try:
        return check_alpha(float(text))
    except ValueError as err:
        message = str(err) if "alpha must" in str(err) else f"alpha must be a number, got {text!r}"
        raise argparse.ArgumentTypeError(message) from None


def count_arg(name: str, low: int = 1, high: int | None = None) -> Callable[[str], int]:
    """A parser of an integer option ``name`` in [``low``, ``high``]."""

    def parse(text: str) -> int:
        try:
            value = check_count(name, int(text), low)
        except ValueError:
            message = f"{name} must be an integer >= {low}, got {text!r}"
            raise argparse.ArgumentTypeError(message) from None
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"{name} must be at most {high}, got {text!r}")
        return value

    return parse


def setting_arg(flag: str) -> Callable[[str], tuple[str, Any]]:
    """A ``KEY=VALUE`` parser for ``flag``: VALUE read as TOML (``0.5``, ``8``, ``true``,
    ``[12, 12]``, ``"text"``), else taken as a string (``runs/ppo``)."""

    def parse(text: str) -> tuple[str, Any]:
        key, eq, raw = text.partition("=")
        key = key.strip()
        if not eq or not key.isidentifier():
            raise argparse.ArgumentTypeError(f"{flag} takes KEY=VALUE, got {text!r}")
        return key, parse_value(raw.strip())

    return parse


def parse_value(text: str) -> Any:
    """``text`` as a TOML value (a list as a tuple), else the string itself."""
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    return tuple(value) if isinstance(value, list) else value


def settings(
    parser: argparse.ArgumentParser, flag: str, pairs: Sequence[tuple[str, Any]] | None
) -> dict[str, Any]:
    """The ``KEY=VALUE`` pairs of a repeatable flag as a dict; a key given twice exits 2."""
    out: dict[str, Any] = {}
    for key, value in pairs or ():
        if key in out:
            parser.error(f"{flag} {key} is given twice ({out[key]!r} and {value!r})")
        out[key] = value
    return out


def scenario_settings(
    parser: argparse.ArgumentParser, pairs: Sequence[tuple[str, Any]] | None
) -> dict[str, Any]:
    """The Scenario fields of ``--set`` (evaluate's and calibrate's); exit 2 naming an
    unknown field or ``name`` (a scenario's name follows from its settings)."""
    overrides = settings(parser, "--set", pairs)
    unknown = unknown_fields(overrides, "--set field")
    if unknown:
        parser.error(unknown)
    if "name" in overrides:
        parser.error("--set name: a scenario's name follows from its settings")
    return overrides
