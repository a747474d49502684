"""The settings of an evaluation (:class:`Evaluation`), checked when built; the run
itself is :mod:`riskenv.evaluate.execution`."""

from __future__ import annotations

import numbers
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

from riskenv.backends.alarm import time_limit
from riskenv.backends.run import DEFAULT_EPISODE_TIMEOUT_S, make_backend
from riskenv.checks import check_alpha as check_alpha
from riskenv.checks import check_count, plain_numbers
from riskenv.envs import registry
from riskenv.episodes.records import EpisodeTask
from riskenv.evaluate.arguments import check_timeout, plain_options
from riskenv.evaluate.fingerprint import fingerprint
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.scenario import Scenario
from riskenv.sweep.file import PolicyEntry, Sweep
from riskenv.sweep.grid import resolve_options

# what a sweep gives
GRID_FIELDS = ("policies", "alphas", "scenario", "seed", "episodes", "options")


@dataclass(frozen=True)
class Evaluation:
    """The settings of a run, checked when built (``ValueError`` naming the bad value).

    policies: registered names or ``"package.module:ClassName"``, one row block each.
    alphas: risk coefficients α ∈ (0, 1); one row per α for policies that take
        ``alpha=`` (:func:`riskenv.envs.registry.accepts`); a policy that does not runs
        once, in a row with α ``None``.
    scenario: a name from :mod:`riskenv.scenarios` or a :class:`Scenario`.
    seed: first seed S (``None``: the scenario's ``seed``); episodes use S … S+K−1.
    episodes: K, episodes per row.
    options: keyword options given to each policy that takes them
        (:func:`riskenv.envs.registry.accepts`), e.g. ``{"checkpoint": DIR}`` for ``ppo``;
        an option that none of the policies takes raises, and each policy given
        options is built once here, so that a bad value (a missing checkpoint) fails
        before any episode runs.
    overrides: Scenario fields to replace, e.g. ``{"max_steps": 30}`` for a short run;
        the scenario is then named by them, ``paper-3r2o[max_steps=30]``
        (:func:`riskenv.scenarios.overridden`).
    workers: processes running episodes in parallel (fresh interpreters running
        :mod:`riskenv.backends.worker`, so results do not depend on the parent's state, and any
        script, ``python -c``, stdin or notebook works without a ``__main__`` guard);
        ``None`` or 1 runs them in this process; with ``backend="ray"``, the CPUs of a
        Ray started for the run (``None``: all). A ``__main__:Class`` policy needs 1.
    render: ``"human"`` to watch the run in a window (local, one worker).
    video: a file to record every episode into, in run order (imageio; local, one worker).
    backend: ``"local"`` or ``"ray"`` (:mod:`riskenv.backends.run`; Ray needs its extra).
    address: with ``"ray"``, the address of an existing Ray cluster.
    sweep: a grid (:class:`riskenv.sweep.Sweep`, e.g. of a sweep file) in place of
        policies, alphas, scenario, seed, episodes and options, which keep their
        defaults (a sweep gives each policy its own options);
        ``overrides`` apply to each of its scenarios.
    episode_timeout: seconds an episode may run (default 600, :data:`~riskenv.backends.run.
        DEFAULT_EPISODE_TIMEOUT_S`; ``None`` or 0: no limit); one that runs longer is
        recorded with the error ``EpisodeTimeout`` and the run goes on (see
        :mod:`riskenv.backends.run` for how each backend stops it).
    """

    policies: tuple[str, ...] = ("mpc",)
    alphas: tuple[float, ...] = (0.95,)
    scenario: str | Scenario = "paper-3r2o"
    seed: int | None = None
    episodes: int = 1
    options: Mapping[str, Any] = field(default_factory=dict)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    workers: int | None = None
    render: str | None = None
    video: str | os.PathLike[str] | None = None
    backend: str = "local"
    address: str | None = None
    sweep: Sweep | None = None
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT_S

    def __post_init__(self) -> None:
        object.__setattr__(self, "episode_timeout", check_timeout(self.episode_timeout))
        if not isinstance(self.options, Mapping):
            raise ValueError(f"options must be a dict of policy options, got {self.options!r}")
        paths = {k: os.fspath(v) if isinstance(v, os.PathLike) else plain_numbers(v)
                 for k, v in self.options.items()}  # fmt: skip
        object.__setattr__(self, "options", paths)  # JSON-ready: a Path becomes its str
        if self.sweep is None:
            self._normalise_grid()
        else:
            defaults = {f.name: f.default if f.default is not MISSING else f.default_factory()
                        for f in fields(self)}  # fmt: skip
            given = [name for name in GRID_FIELDS if getattr(self, name) != defaults[name]]
            if given:
                raise ValueError(f"a sweep gives the grid; leave out {', '.join(given)}")
        if not isinstance(self.overrides, Mapping):
            raise ValueError(f"overrides must be a dict of Scenario fields, got {self.overrides!r}")
        object.__setattr__(self, "overrides", plain_numbers(dict(self.overrides)))
        if self.workers is not None:
            check_count("workers", self.workers)
        if self.render not in (None, "human"):
            raise ValueError(f"render must be 'human' or None, got {self.render!r}")
        if self.render is not None and self.video is not None:
            raise ValueError("choose render='human' or a video file, not both")
        if self.render is not None or self.video is not None:
            if self.workers not in (None, 1):
                raise ValueError(f"render and video need workers=1, got workers={self.workers}")
            if self.backend != "local":
                raise ValueError(f"render and video need the local backend, got {self.backend!r}")
        make_backend(self.backend, self.workers, self.address)  # "…needs Ray: pip install …"
        if self.sweep is not None and not isinstance(self.sweep, Sweep):
            raise ValueError(f"sweep must be a Sweep or a sweep file, got {self.sweep!r}")
        self.grid()  # "unknown scenario 'x'; known scenarios: …", bad overrides

    def _normalise_grid(self) -> None:
        policies = (self.policies,) if isinstance(self.policies, str) else self.policies
        if not isinstance(policies, Sequence) or not all(isinstance(p, str) for p in policies):
            raise ValueError(
                f"policies must be a policy name or a list of names, got {self.policies!r}"
            )
        policies = tuple(dict.fromkeys(policies))
        if not policies:
            raise ValueError("give at least one policy")
        for spec in policies:
            registry.load(spec)  # "unknown policy 'x'; known policies: …"
            if spec.startswith("__main__:") and ((self.workers or 1) > 1 or self.backend == "ray"):
                raise ValueError(
                    f"policy {spec!r} lives in __main__, which worker processes do not "
                    "share: move it to a module (and name it module:Class), or use workers=1"
                )
        alphas = (self.alphas,) if isinstance(self.alphas, numbers.Real) else self.alphas
        if isinstance(alphas, str | bytes) or not isinstance(alphas, Sequence):
            raise ValueError(f"alphas must be a number or a list of numbers, got {self.alphas!r}")
        alphas = tuple(dict.fromkeys(check_alpha(a) for a in alphas))
        if not alphas:
            raise ValueError("give at least one alpha")
        object.__setattr__(self, "policies", policies)
        object.__setattr__(self, "alphas", alphas)
        if self.seed is not None:
            check_count("seed", self.seed, low=0)
        check_count("episodes", self.episodes)
        for key in self.options:
            if key == "alpha":
                raise ValueError("alpha is set by alphas, not by options")
            if not any(registry.accepts(spec, key) for spec in policies):
                raise ValueError(f"none of the policies {', '.join(policies)} takes option {key!r}")
        resolved = {}  # each built once, here: "PPO checkpoint '…' does not exist"
        for spec in policies:
            with time_limit(self.episode_timeout, f"building policy {spec!r}"):
                options = resolve_options(spec, self.policy_options(spec), alphas[0])
            resolved[spec] = tuple(options.items())
        object.__setattr__(self, "_resolved", resolved)

    def policy_options(self, spec: str) -> dict[str, Any]:
        """The :attr:`options` the policy ``spec`` takes."""
        return {k: v for k, v in self.options.items() if registry.accepts(spec, k)}

    def grid(self) -> Sweep:
        """The episodes of the run: the sweep (overrides applied), or the one scenario's
        grid of policies × alphas × seeds S … S+K−1."""
        if self.sweep is not None:
            return self.sweep.with_overrides(self.overrides)
        sc = scenarios.get(self.scenario) if isinstance(self.scenario, str) else self.scenario
        if not isinstance(sc, Scenario):
            raise ValueError(f"scenario must be a name or a Scenario, got {self.scenario!r}")
        sc = scenarios.overridden(sc, self.overrides)
        first = sc.seed if self.seed is None else self.seed
        seeds = range(first, first + self.episodes)  # lazy: a huge grid is never listed
        entries = tuple(
            PolicyEntry(p, self.policy_options(p), resolved=self.__dict__["_resolved"].get(p))
            for p in self.policies
        )
        return Sweep(entries, (sc,), seeds, self.alphas)

    def resolved_scenario(self) -> Scenario:
        """The (first) scenario with the overrides applied."""
        return self.grid().scenarios[0]

    @property
    def seeds(self) -> list[int]:
        """The episodes' seeds, S … S+K−1 (a sweep's seeds)."""
        return list(self.grid().seeds)

    def rows(self) -> list[tuple[str, float | None]]:
        """The (policy row name, α) of each row, in order; α ``None`` without α."""
        return [(entry.label, alpha) for entry, alpha in self.grid().rows()]

    @property
    def render_mode(self) -> str | None:
        """The episodes' render mode: ``"human"``, ``"rgb_array"`` (a video) or ``None``."""
        return "human" if self.render else ("rgb_array" if self.video else None)

    def tasks(self) -> list[EpisodeTask]:
        """One task per (scenario, row, seed), row by row."""
        return list(self.iter_tasks())

    def iter_tasks(self) -> Iterator[EpisodeTask]:
        """The tasks of :meth:`tasks`, one at a time."""
        return self.grid().iter_tasks(self.render_mode)

    def policy_definitions(self, out: Path | None = None) -> dict[str, dict[str, Any]]:
        """{row name: {"policy": name, "options": resolved options, "fingerprint": …}} of
        every policy row, what ``--resume`` checks
        (:func:`riskenv.evaluate.arguments.plain_options`); ``out``, the run's directory,
        is left out of the fingerprints."""
        grid = self.grid()
        first = grid.alphas[0]
        definitions = {}
        for entry in grid.policies:  # built only if not built to check it
            resolved = entry.resolved
            if resolved is None:
                with time_limit(self.episode_timeout, f"building policy {entry.name!r}"):
                    options = resolve_options(entry.name, dict(entry.options), first)
                resolved = tuple(options.items())
            definitions[entry.label] = {
                "policy": entry.name,
                "options": plain_options(dict(resolved)),
                "fingerprint": fingerprint(entry.name, dict(resolved), out),
            }
        return definitions
