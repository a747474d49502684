"""The evaluation harness every controller is judged by, as a Python API and a CLI.

    python -m riskenv.evaluate --policy mpc --alpha 0.90 0.95 0.99 --scenario paper-3r2o
    python -m riskenv.evaluate --sweep examples/sweep.toml --out DIR [--resume] [--plot]

runs each (policy, α) on the scenario for the seeds S … S+K−1 (S defaults to the
scenario's seed, 7 for the paper presets), or the grid of a sweep file
(:mod:`riskenv.sweep`), under one progress bar, and prints the paper's table (paper
§3.6, ``../shared/SPEC.md``) as Markdown. ``--out DIR`` appends each episode to
DIR/episodes.csv (its trajectory .npz beside it) as it finishes, then writes
summary.csv and results.json (:mod:`riskenv.results`); ``--resume`` skips the episodes
done there (and refuses a scenario defined otherwise than in DIR/scenarios.json,
:func:`riskenv.report.record_scenarios`); ``--plot`` adds the figures
(:mod:`riskenv.plots`, :mod:`riskenv.report`).
``--workers N`` and ``--backend ray`` (:mod:`riskenv.backends`) give the same results,
episode by episode, as one process (bar the solve times). The same from Python::

    from riskenv.evaluate import run
    results = run(policies=["mpc"], alphas=[0.9, 0.99], episodes=20, workers=2)
    print(results.table()); results.rows[0]["success_rate"]
    run(sweep="examples/sweep.toml", out="runs/sweep", backend="ray", resume=True)

Exit codes: 0; 1 when an episode failed (it is reported in its row and in
episodes.csv, and the run goes on); 2 on bad arguments or a malformed sweep file; 130
when interrupted (DIR/episodes.csv keeps the episodes that finished).
"""

from __future__ import annotations

import numbers
import os
import shlex
import sys
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from riskenv import registry, scenarios
from riskenv import sweep as sweeps
from riskenv.backends import make_backend, run_tasks
from riskenv.episodes import EpisodeTask, aggregate, check_count, group_records
from riskenv.episodes import check_alpha as check_alpha  # the harness's check, re-exported
from riskenv.report import EpisodeLog, record_scenarios, recorded_names
from riskenv.results import Results, run_meta
from riskenv.scenario import Scenario
from riskenv.sweep import PolicyEntry, Sweep

# what a sweep gives
GRID_FIELDS = ("policies", "alphas", "scenario", "seed", "episodes", "options")


@dataclass(frozen=True)
class Evaluation:
    """The settings of a run, checked when built (``ValueError`` naming the bad value).

    policies: registered names or ``"package.module:ClassName"``, one row block each.
    alphas: risk coefficients α ∈ (0, 1); one row per α for policies that take
        ``alpha=`` (:func:`riskenv.registry.accepts`); a policy that does not runs
        once, in a row with α ``None``.
    scenario: a name from :mod:`riskenv.scenarios` or a :class:`Scenario`.
    seed: first seed S (``None``: the scenario's ``seed``); episodes use S … S+K−1.
    episodes: K, episodes per row.
    options: keyword options given to each policy that takes them
        (:func:`riskenv.registry.accepts`), e.g. ``{"checkpoint": DIR}`` for ``ppo``;
        an option that none of the policies takes raises, and each policy given
        options is built once here, so that a bad value (a missing checkpoint) fails
        before any episode runs.
    overrides: Scenario fields to replace, e.g. ``{"max_steps": 30}`` for a short run;
        the scenario is then named by them, ``paper-3r2o[max_steps=30]``
        (:func:`riskenv.scenarios.overridden`).
    workers: processes running episodes in parallel (spawned, so results do not
        depend on the parent's state); ``None`` or 1 runs them in this process (a
        script with ``workers > 1`` needs the ``if __name__ == "__main__":`` guard);
        with ``backend="ray"``, the CPUs of a Ray started for the run (``None``: all).
    render: ``"human"`` to watch the run in a window (local, one worker).
    video: a file to record every episode into, in run order (imageio; local, one worker).
    backend: ``"local"`` or ``"ray"`` (:mod:`riskenv.backends`; Ray needs its extra).
    address: with ``"ray"``, the address of an existing Ray cluster.
    sweep: a grid (:class:`riskenv.sweep.Sweep`, e.g. of a sweep file) in place of
        policies, alphas, scenario, seed, episodes and options, which keep their
        defaults (a sweep gives each policy its own options);
        ``overrides`` apply to each of its scenarios.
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

    def __post_init__(self) -> None:
        paths = {k: os.fspath(v) if isinstance(v, os.PathLike) else v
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
        object.__setattr__(self, "overrides", dict(self.overrides))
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
        self.grid()  # "unknown scenario 'x'; known scenarios: …", bad overrides

    def _normalise_grid(self) -> None:
        policies = (self.policies,) if isinstance(self.policies, str) else self.policies
        policies = tuple(dict.fromkeys(policies))
        if not policies:
            raise ValueError("give at least one policy")
        for spec in policies:
            registry.load(spec)  # "unknown policy 'x'; known policies: …"
        alphas = (self.alphas,) if isinstance(self.alphas, numbers.Real) else self.alphas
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
        for spec in policies:
            given = self.policy_options(spec)
            if given:  # build it once: "PPO checkpoint '…' does not exist"
                alpha = {"alpha": alphas[0]} if registry.accepts(spec, "alpha") else {}
                registry.make(spec, **given, **alpha)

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
        seeds = tuple(range(first, first + self.episodes))
        entries = tuple(PolicyEntry(p, self.policy_options(p)) for p in self.policies)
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
        return self.grid().tasks(self.render_mode)


def run(
    policies: Sequence[str] | str = ("mpc",),
    alphas: Sequence[float] | float = (0.95,),
    scenario: str | Scenario = "paper-3r2o",
    seed: int | None = None,
    episodes: int = 1,
    *,
    options: Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    workers: int | None = None,
    out: str | os.PathLike[str] | None = None,
    plot: bool = False,
    render: str | None = None,
    video: str | os.PathLike[str] | None = None,
    progress: bool = False,
    backend: str = "local",
    address: str | None = None,
    sweep: str | os.PathLike[str] | Sweep | None = None,
    resume: bool = False,
) -> Results:
    """Evaluate ``policies`` × ``alphas`` on ``scenario``, or the grid of ``sweep`` (a
    :class:`Sweep` or a sweep file); see :class:`Evaluation`.

    ``out``: a directory for episodes.csv and trajectories/ (each episode as it
    finishes), then summary.csv and results.json; ``resume`` skips the episodes
    out/episodes.csv holds without an error; ``plot`` adds the PNG figures there and
    needs ``out``. ``progress`` shows a tqdm bar on stderr when there is more than one
    episode. Rows hold the success rate and the NaN-aware means (± Student-t 95%
    half-width, ``*_ci95``, with several episodes) of the paper's columns: NaN values,
    such as the time to finish of a failed episode, are left out of means and
    intervals. An episode that raises becomes a failed record carrying its ``error``;
    the run goes on.
    """
    grid: dict[str, Any] = dict(
        policies=policies,
        alphas=alphas,
        scenario=scenario,
        seed=seed,
        episodes=episodes,
        options=options or {},
    )
    if sweep:
        grid = {"sweep": sweep if isinstance(sweep, Sweep) else sweeps.load(sweep)}
    config = Evaluation(
        **grid, overrides=overrides or {}, workers=workers, render=render, video=video,
        backend=backend, address=address,
    )  # fmt: skip
    return evaluate(config, out=out, plot=plot, progress=progress, resume=resume)


def evaluate(
    config: Evaluation,
    out: str | os.PathLike[str] | None = None,
    plot: bool = False,
    progress: bool = False,
    command: str | None = None,
    resume: bool = False,
) -> Results:
    """:func:`execute` ``config``, then save the summary, results.json and (``plot``) the
    figures to ``out``."""
    if plot and out is None:
        raise ValueError("plot=True needs out, the directory the figures are written to")
    results = execute(config, out, progress, command, resume)
    if out is not None:
        results = replace(results, files=tuple(results.save(out, plot=plot, episodes=False)))
    return results


def execute(
    config: Evaluation,
    out: str | os.PathLike[str] | None = None,
    progress: bool = False,
    command: str | None = None,
    resume: bool = False,
) -> Results:
    """Run the episodes of ``config`` (with ``resume``, those not yet done in
    ``out/episodes.csv``), each appended to ``out`` as it finishes, and aggregate them
    into rows (with ``out``, every episode of the file). Nothing else is saved yet:
    :meth:`Results.save` with ``episodes=False`` does. ``command`` is recorded in
    ``meta`` (default: this interpreter's command line)."""
    if resume and out is None:
        raise ValueError("resume needs out, the directory whose episodes.csv it continues")
    grid = config.grid()
    if resume:  # an older run in out may have named an overridden scenario otherwise
        grid = recorded_names(Path(out), grid)
    tasks = grid.tasks(config.render_mode)
    fps = max(1, round(1.0 / grid.scenarios[0].dt))
    backend = make_backend(config.backend, config.workers, config.address, config.video, fps)
    described = grid.describe()
    if out is not None:
        record_scenarios(Path(out), described["scenarios"], resume)
    log = EpisodeLog(Path(out) / "episodes.csv", resume) if out is not None else None
    try:
        done = log.done if log is not None else set()
        todo = [task for task in tasks if task.key not in done]
        add = log.add if log is not None else (lambda outcome: None)
        outcomes = run_tasks(backend, todo, add, progress=progress, skipped=len(tasks) - len(todo))
        keys = [task.key for task in tasks]
        records = log.finish(keys) if log is not None else [o.record for o in outcomes]
    finally:
        if log is not None:
            log.close()
    rows = [aggregate(group) for group in group_records(records)]
    settings = {**described, "overrides": dict(config.overrides), "workers": config.workers,
                "backend": config.backend, "address": config.address,
                "resumed_episodes": len(tasks) - len(todo)}  # fmt: skip
    meta = run_meta(command or shlex.join(sys.orig_argv), settings, records)
    named = {sc.name: sc for sc in grid.scenarios}
    return Results(rows, outcomes, meta, grid.scenarios[0], scenarios=named)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (:mod:`riskenv.cli`); returns the exit code."""
    from riskenv.cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
