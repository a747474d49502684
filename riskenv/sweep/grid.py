"""The grid of a run: policies × α × scenarios × seeds (:class:`Sweep`), its rows
(:class:`PolicyEntry`) and its episode tasks, listed lazily; read from TOML by
:mod:`riskenv.sweep`, which re-exports every name here."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

from riskenv.checks import check_alpha, plain_numbers
from riskenv.envs import registry
from riskenv.episodes.records import EpisodeTask
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.scenario import Scenario

DEFAULT_ALPHAS = (0.95,)


def _format_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    return json.dumps(value) if isinstance(value, bool | list | dict) else repr(value)


def resolve_options(name: str, given: Mapping[str, Any], alpha: float) -> dict[str, Any]:
    """Build the policy ``name`` once with ``given`` (and ``alpha`` if it takes one) and
    return its options with the defaults filled in: the fields of its ``config``
    dataclass (α left out: each row has its own), then the ``given`` ones. ``ValueError``
    if it cannot be built, or builds no policy (:func:`riskenv.envs.registry.make`)."""
    takes_alpha = registry.accepts(name, "alpha", given)
    try:
        policy = registry.make(name, **given, **({"alpha": alpha} if takes_alpha else {}))
    except ValueError:
        raise
    except Exception as err:  # a factory that cannot be called so, a constructor that fails
        raise ValueError(
            f"policy {name!r} could not be built: {type(err).__name__}: {err}"
        ) from None
    config = getattr(policy, "config", None)
    found: dict[str, Any] = {}
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        found = {k: v for k, v in dataclasses.asdict(config).items() if k != "alpha"}
    found.update({k: v for k, v in given.items() if k not in found})
    return dict(sorted(found.items()))


@dataclass(frozen=True)
class PolicyEntry:
    """One policy of a grid: ``name`` (registered or ``module:Class``), keyword
    ``options`` for :func:`riskenv.envs.registry.make` (a mapping or (key, value) pairs), and
    ``label``, its row name (default ``name``, or ``name[key=value,…]`` with options)."""

    name: str
    options: tuple[tuple[str, Any], ...] = ()
    label: str = ""
    resolved: tuple[tuple[str, Any], ...] | None = field(default=None, compare=False, repr=False)
    """The options with the policy's defaults filled in (:func:`resolve_options`), when the
    policy was already built to check it; ``None``: not built yet."""

    def __post_init__(self) -> None:
        options = self.options
        pairs = tuple(options.items()) if isinstance(options, Mapping) else tuple(options)
        pairs = tuple((k, plain_numbers(v)) for k, v in pairs)  # np.float64(0.5) as 0.5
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
            takes_alpha = registry.accepts(entry.name, "alpha", dict(entry.options))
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
