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
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from riskenv import registry, scenarios
from riskenv.episodes import EpisodeTask, check_alpha, check_count
from riskenv.scenario import Scenario, unknown_fields

TOP_KEYS = ("alphas", "seeds", "policy", "scenario")
POLICY_KEYS = ("name", "options", "label")
SCENARIO_KEYS = ("name", "overrides", "label")
SEED_KEYS = ("start", "count")
DEFAULT_ALPHAS = (0.95,)

KeyPath = tuple[str | int, ...]


class SweepError(ValueError):
    """A malformed sweep file; the message names the file, the line and the key."""


def _format_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    return json.dumps(value) if isinstance(value, bool | list | dict) else repr(value)


@dataclass(frozen=True)
class PolicyEntry:
    """One policy of a grid: ``name`` (registered or ``module:Class``), keyword
    ``options`` for :func:`riskenv.registry.make` (a mapping or (key, value) pairs), and
    ``label``, its row name (default ``name``, or ``name[key=value,…]`` with options)."""

    name: str
    options: tuple[tuple[str, Any], ...] = ()
    label: str = ""

    def __post_init__(self) -> None:
        options = self.options
        pairs = tuple(options.items()) if isinstance(options, Mapping) else tuple(options)
        object.__setattr__(self, "options", pairs)
        if not self.label:
            shown = ",".join(f"{k}={_format_value(v)}" for k, v in pairs)
            object.__setattr__(self, "label", f"{self.name}[{shown}]" if pairs else self.name)


@dataclass(frozen=True)
class Sweep:
    """A grid of episodes: every policy × α (for a policy that takes α) × scenario × seed.

    scenarios: the scenarios, overrides applied, each named by its row name.
    source: the sweep file it was read from, if any.
    """

    policies: tuple[PolicyEntry, ...]
    scenarios: tuple[Scenario, ...]
    seeds: Sequence[int]
    alphas: tuple[float, ...] = DEFAULT_ALPHAS
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for name in ("policies", "alphas", "scenarios", "seeds"):
            value = getattr(self, name)
            value = value if isinstance(value, range) else tuple(value)  # a range stays lazy
            if not value:
                raise ValueError(f"a sweep needs at least one of its {name}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "alphas", tuple(dict.fromkeys(map(check_alpha, self.alphas))))
        for what, names in (
            ("policy", [p.label for p in self.policies]),
            ("scenario", [s.name for s in self.scenarios]),
        ):
            twice = sorted({n for n in names if names.count(n) > 1})
            if twice:
                raise ValueError(f"{what} row names must differ; {twice} given more than once")

    def rows(self) -> list[tuple[PolicyEntry, float | None]]:
        """(policy, α) of each row of one scenario; α ``None`` for a policy without α."""
        out: list[tuple[PolicyEntry, float | None]] = []
        for entry in self.policies:
            takes_alpha = registry.accepts(entry.name, "alpha")
            out.extend((entry, a) for a in (self.alphas if takes_alpha else (None,)))
        return out

    def tasks(self, render_mode: str | None = None) -> list[EpisodeTask]:
        """One task per (scenario, row, seed), in that order."""
        return list(self.iter_tasks(render_mode))

    def iter_tasks(self, render_mode: str | None = None) -> Iterator[EpisodeTask]:
        """The tasks of :meth:`tasks`, one at a time: a huge grid is never listed."""
        rows = self.rows()
        for sc in self.scenarios:
            for entry, alpha in rows:
                for seed in self.seeds:
                    yield EpisodeTask(
                        entry.name, alpha, sc, seed, render_mode, entry.options, entry.label
                    )

    def size(self) -> int:
        """The number of episodes of the grid."""
        return len(self.scenarios) * len(self.rows()) * len(self.seeds)

    def placer(self) -> Callable[[tuple[str, float | None, str, int]], int | None]:
        """A function giving an episode key's place in :meth:`tasks` (``None``: not in the
        grid), without listing the grid."""
        scenario_at = {sc.name: i for i, sc in enumerate(self.scenarios)}
        row_at = {(entry.label, alpha): i for i, (entry, alpha) in enumerate(self.rows())}
        seeds = self.seeds
        seed_at = None if isinstance(seeds, range) else {s: i for i, s in enumerate(seeds)}
        per_scenario = len(row_at) * len(seeds)

        def place(key: tuple[str, float | None, str, int]) -> int | None:
            policy, alpha, scenario, seed = key
            s, r = scenario_at.get(scenario), row_at.get((policy, alpha))
            k = (
                (seeds.index(seed) if seed in seeds else None)
                if seed_at is None
                else seed_at.get(seed)
            )
            if s is None or r is None or k is None:
                return None
            return s * per_scenario + r * len(seeds) + k

        return place

    def with_overrides(self, overrides: Mapping[str, Any]) -> Sweep:
        """The same grid with ``overrides`` replaced in every scenario."""
        if not overrides:
            return self
        named = tuple(scenarios.overridden(s, overrides) for s in self.scenarios)
        return replace(self, scenarios=named)

    def describe(self) -> dict[str, Any]:
        """The grid as plain data, for results.json's ``meta``."""
        known = registry.known()
        return {
            "policies": {p.label: known.get(p.name, p.name) for p in self.policies},
            "options": {p.label: dict(p.options) for p in self.policies if p.options},
            "alphas": list(self.alphas),
            "scenario": self.scenarios[0].name,
            "scenario_fields": scenario_fields(self.scenarios[0]),
            "scenarios": {s.name: scenario_fields(s) for s in self.scenarios},
            "seeds": seed_list(self.seeds),
            "episodes": len(self.seeds),
            "sweep_file": self.source,
        }


SEEDS_LISTED = 10_000
"""Up to this many seeds, results.json lists them; more are ``{"start", "count"}``."""


def seed_list(seeds: Sequence[int]) -> list[int] | dict[str, int]:
    """``seeds`` as a list, or ``{"start": S, "count": K}`` for a long range."""
    if isinstance(seeds, range) and len(seeds) > SEEDS_LISTED and seeds.step == 1:
        return {"start": seeds.start, "count": len(seeds)}
    return list(seeds)


def scenario_fields(sc: Scenario) -> dict[str, Any]:
    """The fields of ``sc``: numbers, strings and tuples as they are, others as repr."""
    plain = (int, float, str, tuple)
    values = {f.name: getattr(sc, f.name) for f in fields(sc)}
    return {k: v if isinstance(v, plain) else repr(v) for k, v in values.items()}


# --------------------------------------------------------------------------- reading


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


def syntax_message(text: str, source: str, err: tomllib.TOMLDecodeError) -> str:
    """``FILE:LINE:COL: key 'k': invalid TOML: <what> in '<the line>'``."""
    message = str(err)
    lines = text.splitlines()
    at = re.search(r"\s*\(at line (\d+), column (\d+)\)$", message)
    if at:
        line, where = int(at.group(1)), f"{at.group(1)}:{at.group(2)}"
    else:  # "(at end of document)": the last line that says anything
        line = max((i + 1 for i, s in enumerate(lines) if s.strip()), default=1)
        where = str(line)
    what = re.sub(r"\s*\(at [^)]*\)$", "", message)
    content = lines[line - 1].strip() if 0 < line <= len(lines) else ""
    key = re.match(r"\s*([A-Za-z0-9_.\-]+)\s*=", content)
    named = f"key '{key.group(1)}': " if key else ""
    return f"{source}:{where}: {named}invalid TOML: {what} in {content!r}"


def dotted(path: KeyPath) -> str:
    """``("policy", 0, "options", "h")`` as ``policy[0].options.h``."""
    out = ""
    for seg in path:
        out += f"[{seg}]" if isinstance(seg, int) else (f".{seg}" if out else seg)
    return out


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")


def key_line(text: str, path: KeyPath) -> int | None:
    """The 1-based line where the key at ``path`` is written (found by scanning the
    text), else that of the nearest enclosing key or table header, else ``None``."""
    if not path:
        return None
    lines = text.splitlines()
    headers = [(i, m.group(2).replace('"', "").replace(" ", ""), m.group(1) == "[[")
               for i, s in enumerate(lines) if (m := _HEADER.match(s))]  # fmt: skip
    lo, hi, found, keys = 0, (headers[0][0] if headers else len(lines)), None, list(path)
    arrays = [i for i, name, many in headers if many and name == keys[0]]
    if arrays and len(keys) > 1 and isinstance(keys[1], int):  # a table of [[key]]
        if keys[1] >= len(arrays):
            return None
        lo = arrays[keys[1]] + 1
        found, hi, keys = lo, next((i for i in arrays if i >= lo), len(lines)), keys[2:]
    for key in (k for k in keys if isinstance(k, str)):
        written = re.compile(
            rf"^\s*[\"']?{re.escape(key)}[\"']?\s*[=.]|[{{,]\s*{re.escape(key)}\s*="
        )
        hit = next((i for i in range(lo, hi) if written.search(lines[i])), None)
        if hit is not None:  # keys inside its inline table follow on this line or the next
            found, lo = hit + 1, hit
            continue
        table = next((i for i, name, _ in headers if i >= lo - 1 and name.split(".")[-1] == key
                      and (found is None or i < hi)), None)  # fmt: skip
        if table is None:
            break
        found, lo = table + 1, table + 1
        hi = next((i for i, *_ in headers if i > table), len(lines))
    return found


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
            takes_alpha = registry.accepts(name, "alpha")
        except ValueError as err:
            raise self.fail((*path, "name"), str(err)) from None
        try:  # built once here, so that a bad option fails now rather than every episode
            registry.make(name, **options, **({"alpha": alphas[0]} if takes_alpha else {}))
        except Exception as err:
            problem = str(err) if isinstance(err, ValueError) else f"{type(err).__name__}: {err}"
            unknown = [k for k in options if not registry.accepts(name, k)]
            named = [k for k in options if re.search(rf"\b{re.escape(k)}\b", str(err))]
            raise self.fail((*path, "options", *(unknown or named)[:1]), problem) from None
        return PolicyEntry(name, tuple(options.items()), label)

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
