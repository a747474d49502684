"""Sweep files: the grid of policies × α × scenarios × seeds, as TOML (``--sweep FILE``).

The schema (``examples/sweep.toml`` is the worked example)::

    alphas = [0.90, 0.95, 0.99]       # optional, default [0.95]; each in (0, 1)
    seeds = {start = 7, count = 20}   # required: seeds 7 … 26; or a list, [7, 8, 9]

    [[policy]]                        # one table per policy, at least one
    name = "mpc"                      # a registered name or "package.module:ClassName"
    options = {horizon = 8}           # optional keyword options of the policy (not α)
    label = "mpc-h8"                  # optional: its name in the rows; see below

    [[scenario]]                      # one table per scenario, at least one
    name = "paper-5r4o"               # a preset or family name (riskenv.scenarios)
    overrides = {max_steps = 200}     # optional Scenario fields to replace
    label = "paper-5r4o-short"        # optional: its name in the rows (default: the name
                                      # with its overrides, paper-5r4o[max_steps=200])

Every policy runs on every scenario for every seed: once per α if it takes ``alpha=``,
else once, with α empty. A policy's row name (the ``policy`` column of episodes.csv
and summary.csv) is its ``label``; by default ``name`` without options and
``name[key=value,…]`` with them (``mpc[horizon=8]``), so that the same policy with
other options is another row. Row names of policies, and of scenarios, must differ.

A malformed file raises :class:`SweepError` naming the file, the line and the key at
fault: ``sweep.toml:4: key 'policy[0].options.horizn': policy 'mpc' does not take …``.
The grid itself is :mod:`riskenv.sweep.grid`, the key finder :mod:`riskenv.sweep.toml_keys`; both
are re-exported here.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from riskenv.checks import check_alpha, check_count
from riskenv.envs import registry
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.scenario import Scenario, unknown_fields
from riskenv.sweep.grid import (
    DEFAULT_ALPHAS,
    PolicyEntry,
    Sweep,
    resolve_options,
)
from riskenv.sweep.toml_keys import KeyPath, dotted, key_line, syntax_message

TOP_KEYS = ("alphas", "seeds", "policy", "scenario")
POLICY_KEYS = ("name", "options", "label")
SCENARIO_KEYS = ("name", "overrides", "label")
SEED_KEYS = ("start", "count")


class SweepError(ValueError):
    """A malformed sweep file; the message names the file, the line and the key."""


def load(path: str | Path) -> Sweep:
    """The grid of the sweep file at ``path``; :class:`SweepError` if it is malformed."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SweepError(f"cannot read sweep file {str(path)!r}: {err}") from None
    return parse(text, str(path))


def parse(text: str, source: str = "<sweep>") -> Sweep:
    """The grid of the sweep file ``text`` (``source`` names it in error messages)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SweepError(syntax_message(text, source, err)) from None
    return _Reader(text, source).sweep(data)


class _Reader:
    """Checks the parsed TOML of one sweep file, failing with the line of the key."""

    def __init__(self, text: str, source: str) -> None:
        self.text, self.source = text, source

    def fail(self, path: KeyPath, problem: str, value: Any = None) -> SweepError:
        """The error at the line of ``path`` (of ``value``, within a multi-line array)."""
        line = key_line(self.text, path)
        if line is not None and isinstance(value, int | float):
            lines, shown = self.text.splitlines(), re.escape(str(value))
            for k in range(line - 1, len(lines)):
                if k >= line and re.match(r"\s*([\w\"'.-]+\s*=|\[)", lines[k]):
                    break  # the next key or table: the value is not written as shown
                if re.search(rf"(?<![\w.]){shown}(?![\w.])", lines[k].split("#")[0]):
                    line = k + 1
                    break
        at = f"{self.source}:{line}" if line is not None else self.source
        return SweepError(f"{at}: key '{dotted(path)}': {problem}")

    def known(self, table: Mapping[str, Any], path: KeyPath, keys: Sequence[str]) -> None:
        for key in table:
            if key not in keys:
                raise self.fail((*path, key), f"unknown key; expected one of {', '.join(keys)}")

    def sweep(self, data: dict[str, Any]) -> Sweep:
        self.known(data, (), TOP_KEYS)
        alphas = self.alphas(data.get("alphas", list(DEFAULT_ALPHAS)))
        seeds = self.seeds(data.get("seeds"))
        policies = [self.policy(i, e, alphas) for i, e in enumerate(self.tables(data, "policy"))]
        found = [self.scenario(i, e) for i, e in enumerate(self.tables(data, "scenario"))]
        self.distinct("policy", [p.label for p in policies])
        self.distinct("scenario", [s.name for s in found])
        return Sweep(tuple(policies), tuple(found), seeds, alphas, self.source)

    def tables(self, data: dict[str, Any], key: str) -> list[dict[str, Any]]:
        value = data.get(key)
        if value is None:
            raise self.fail((key,), f"missing; expected at least one [[{key}]] table")
        ok = isinstance(value, list) and value and all(isinstance(v, dict) for v in value)
        if not ok:
            raise self.fail(
                (key,), f"expected [[{key}]] tables (an array of tables), got {value!r}"
            )
        return value

    def distinct(self, key: str, labels: list[str]) -> None:
        for i, label in enumerate(labels):
            if label in labels[:i]:
                first = labels.index(label)
                problem = f"row name {label!r} is already that of {key}[{first}]; give a label"
                raise self.fail((key, i), problem)

    def alphas(self, value: Any) -> tuple[float, ...]:
        if not isinstance(value, list) or not value:
            raise self.fail(("alphas",), f"expected a list of numbers in (0, 1), got {value!r}")
        for i, alpha in enumerate(value):
            try:
                check_alpha(alpha)
            except ValueError as err:
                raise self.fail(("alphas", i), str(err), alpha) from None
        return tuple(dict.fromkeys(float(a) for a in value))

    def seeds(self, value: Any) -> Sequence[int]:
        expected = "a list of seeds (integers >= 0) or {start = S, count = K}"
        if isinstance(value, dict):
            self.known(value, ("seeds",), SEED_KEYS)
            for key, low in (("start", 0), ("count", 1)):
                if key not in value:
                    raise self.fail(("seeds",), f"missing {key!r}; expected {expected}")
                try:
                    check_count(key, value[key], low)
                except ValueError as err:
                    raise self.fail(("seeds", key), str(err)) from None
            return range(value["start"], value["start"] + value["count"])
        if not isinstance(value, list) or not value:
            got = "missing" if value is None else f"got {value!r}"
            raise self.fail(("seeds",), f"expected {expected}, {got}")
        for i, seed in enumerate(value):
            try:
                check_count("a seed", seed, 0)
            except ValueError as err:
                raise self.fail(("seeds", i), str(err), seed) from None
            if seed in value[:i]:
                raise self.fail(("seeds", i), f"seed {seed} is listed twice", seed)
        return tuple(value)

    def string(self, entry: dict[str, Any], path: KeyPath, key: str, required: bool) -> str:
        value = entry.get(key)
        if value is None and not required:
            return ""
        if not isinstance(value, str) or not value:
            got = "missing" if value is None else f"got {value!r}"
            raise self.fail((*path, key), f"expected a non-empty string, {got}")
        return value

    def policy(self, i: int, entry: dict[str, Any], alphas: tuple[float, ...]) -> PolicyEntry:
        path: KeyPath = ("policy", i)
        self.known(entry, path, POLICY_KEYS)
        name = self.string(entry, path, "name", required=True)
        label = self.string(entry, path, "label", required=False)
        options = entry.get("options", {})
        if not isinstance(options, dict):
            raise self.fail((*path, "options"), f"expected a table of options, got {options!r}")
        if "alpha" in options:
            raise self.fail((*path, "options", "alpha"), "α is set by 'alphas', not an option")
        try:
            registry.accepts(name, "alpha")  # "unknown policy …"
        except ValueError as err:
            raise self.fail((*path, "name"), str(err)) from None
        try:  # built once here, so that a bad option fails now rather than every episode
            resolved = resolve_options(name, options, alphas[0])
        except Exception as err:
            problem = str(err) if isinstance(err, ValueError) else f"{type(err).__name__}: {err}"
            unknown = [k for k in options if not registry.accepts(name, k)]
            named = [k for k in options if re.search(rf"\b{re.escape(k)}\b", str(err))]
            raise self.fail((*path, "options", *(unknown or named)[:1]), problem) from None
        return PolicyEntry(name, tuple(options.items()), label, tuple(resolved.items()))

    def scenario(self, i: int, entry: dict[str, Any]) -> Scenario:
        path: KeyPath = ("scenario", i)
        self.known(entry, path, SCENARIO_KEYS)
        name = self.string(entry, path, "name", required=True)
        label = self.string(entry, path, "label", required=False)
        try:
            sc = scenarios.get(name)
        except ValueError as err:
            raise self.fail((*path, "name"), str(err)) from None
        overrides = entry.get("overrides", {})
        where = (*path, "overrides")
        if not isinstance(overrides, dict):
            raise self.fail(where, f"expected a table of Scenario fields, got {overrides!r}")
        overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
        for key in overrides:
            if key == "name":
                raise self.fail((*where, key), "a scenario's row name is set by 'label'")
            if unknown_fields([key], "scenario field"):
                raise self.fail((*where, key), unknown_fields([key], "scenario field"))
            try:
                sc.replace(**{key: overrides[key]})
            except (ValueError, TypeError) as err:
                raise self.fail((*where, key), str(err)) from None
        try:
            if label:
                return sc.replace(**overrides, name=label)
            return scenarios.overridden(sc, overrides)  # named by them: paper-3r2o[max_steps=8]
        except (ValueError, TypeError) as err:
            raise self.fail(where, str(err)) from None
