"""The evaluation harness every controller is judged by, as a Python API and a CLI.

    python -m riskenv.evaluate --policy mpc --alpha 0.90 0.95 0.99 --scenario paper-3r2o
    python -m riskenv.evaluate --sweep examples/sweep.toml --out DIR [--resume] [--plot]

runs each (policy, α) on the scenario for the seeds S … S+K−1 (S defaults to the
scenario's seed, 7 for the paper presets), or the grid of a sweep file
(:mod:`riskenv.sweep`), under one progress bar, and prints the paper's table (paper
§3.6, ``../shared/SPEC.md``) as Markdown. ``--out DIR`` appends each episode to
DIR/episodes.csv (its trajectory .npz beside it) as it finishes, then writes
summary.csv and results.json (:mod:`riskenv.results.table`); ``--resume`` skips the episodes
done there (and refuses a scenario defined otherwise than in DIR/scenarios.json,
:func:`riskenv.evaluate.definitions.record_scenarios`); ``--plot`` adds the figures
(:mod:`riskenv.results.plots`, :mod:`riskenv.report`).
``--workers N`` and ``--backend ray`` (:mod:`riskenv.backends.run`) give the same results,
episode by episode, as one process (bar the solve times). The same from Python::

    from riskenv.evaluate import run
    results = run(policies=["mpc"], alphas=[0.9, 0.99], episodes=20, workers=2)
    print(results.table()); results.rows[0]["success_rate"]
    run(sweep="examples/sweep.toml", out="runs/sweep", backend="ray", resume=True)

Exit codes: 0; 1 when an episode failed (it is reported in its row and in
episodes.csv, and the run goes on) or the system refused a write (a full disk); 2 on
bad arguments, a malformed sweep file, a results directory another run holds or one
made otherwise, or an unreachable Ray address; 130 when interrupted (Ctrl-C) and 143
when terminated (SIGTERM); DIR/episodes.csv keeps the episodes that finished.
"""

from __future__ import annotations

import numbers
import os
import shlex
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from riskenv.backends.alarm import time_limit
from riskenv.backends.run import DEFAULT_EPISODE_TIMEOUT_S, make_backend, run_tasks
from riskenv.checks import check_alpha as check_alpha
from riskenv.checks import check_count, plain_numbers
from riskenv.envs import registry
from riskenv.episodes.records import EpisodeOutcome, EpisodeTask, aggregate, group_records
from riskenv.evaluate.arguments import check_run_arguments, check_timeout, plain_options
from riskenv.evaluate.definitions import record_policies, record_scenarios, recorded_names
from riskenv.evaluate.fingerprint import fingerprint
from riskenv.results.dataset import EpisodeLog
from riskenv.results.figures import draw_figures
from riskenv.results.files import run_meta
from riskenv.results.lock import check_fresh, locked
from riskenv.results.table import Results
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.scenario import Scenario
from riskenv.sweep import file as sweeps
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

    def policy_definitions(self) -> dict[str, dict[str, Any]]:
        """{row name: {"policy": name, "options": resolved options}} of every policy
        row, what ``--resume`` checks (:func:`riskenv.evaluate.arguments.plain_options`)."""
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
                "fingerprint": fingerprint(entry.name, dict(resolved)),
            }
        return definitions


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
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT_S,
    overwrite: bool = False,
    force_resume: bool = False,
) -> Results:
    """Evaluate ``policies`` × ``alphas`` on ``scenario``, or the grid of ``sweep`` (a
    :class:`Sweep` or a sweep file); see :class:`Evaluation`.

    ``out``: a directory for episodes.csv and trajectories/ (each episode as it
    finishes), then summary.csv and results.json; ``resume`` skips the episodes
    out/episodes.csv holds without an error; an out/episodes.csv that holds episodes
    is refused (``ValueError``) unless ``resume`` or ``overwrite`` (start afresh) is
    given, as on the command line; a resume is refused where out's rows were made by
    other policy code or files (:mod:`riskenv.evaluate.fingerprint`) or settings,
    unless ``force_resume`` (which resumes); ``plot`` adds the PNG figures there and
    needs ``out``. ``progress`` shows a tqdm bar on stderr when there is more than one
    episode. Rows hold the success rate and the NaN-aware means (± Student-t 95%
    half-width, ``*_ci95``, with several episodes) of the paper's columns: NaN values,
    such as the time to finish of a failed episode, are left out of means and
    intervals. An episode that raises becomes a failed record carrying its ``error``;
    the run goes on. Arguments of the wrong type, or that contradict each other (a
    ``sweep`` with ``policies``), raise ``ValueError`` naming them. With ``out``, the
    returned outcomes keep the trajectory of each row's first episode only (the others
    are in out/trajectories), so that memory stays flat over a long run.
    """
    check_run_arguments(locals())
    grid: dict[str, Any] = dict(
        policies=policies,
        alphas=alphas,
        scenario=scenario,
        seed=seed,
        episodes=episodes,
        options=options or {},
    )
    if sweep is not None:
        grid = {"sweep": sweep if isinstance(sweep, Sweep) else sweeps.load(sweep)}
    config = Evaluation(
        **grid, overrides=overrides or {}, workers=workers, render=render, video=video,
        backend=backend, address=address, episode_timeout=episode_timeout,
    )  # fmt: skip
    return evaluate(config, out=out, plot=plot, progress=progress, resume=resume,
                    overwrite=overwrite, force_resume=force_resume)  # fmt: skip


def evaluate(
    config: Evaluation,
    out: str | os.PathLike[str] | None = None,
    plot: bool = False,
    progress: bool = False,
    command: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    force_resume: bool = False,
) -> Results:
    """:func:`execute` ``config``, then save the summary, results.json and (``plot``) the
    figures to ``out``."""
    if plot and out is None:
        raise ValueError("plot=True needs out, the directory the figures are written to")
    if out is None:
        return execute(config, out, progress, command, resume, overwrite, force_resume)
    with locked(out):  # one run writes out at a time, from the first episode to the figures
        results = execute(config, out, progress, command, resume, overwrite, force_resume)
        return replace(results, files=tuple(save(results, out, plot)))


def save(results: Results, out: str | os.PathLike[str], plot: bool) -> list[Path]:
    """The summary and results.json of ``results`` in ``out`` (the harness wrote the
    episodes as they finished), then with ``plot`` the figures; the paths written."""
    files = results.save(out, episodes=False, overwrite=True)
    if plot:
        files.extend(draw_figures(results, out))
    return files


def execute(
    config: Evaluation,
    out: str | os.PathLike[str] | None = None,
    progress: bool = False,
    command: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    force_resume: bool = False,
) -> Results:
    """Run the episodes of ``config`` (with ``resume``, those not yet done in
    ``out/episodes.csv``; an episodes.csv holding episodes needs ``resume`` or
    ``overwrite``), each appended to ``out`` as it finishes, and aggregate them
    into rows (with ``out``, every episode of the file). Nothing else is saved yet:
    :meth:`Results.save` with ``episodes=False`` does. ``command`` is recorded in
    ``meta`` (default: this interpreter's command line). ``force_resume``: resume even
    where out's rows were made otherwise."""
    resume = resume or force_resume
    for name, flag in (("resume", resume), ("overwrite", overwrite)):
        if flag and out is None:
            raise ValueError(f"{name} needs out, the directory whose episodes.csv it continues")
    if out is None:
        return _execute(config, None, progress, command, resume)
    with locked(out):  # DirectoryLocked (exit 2 in the CLI) if another run holds it
        check_fresh(out, resume, overwrite)
        return _execute(config, Path(out), progress, command, resume, force_resume)


def _execute(
    config: Evaluation,
    out: Path | None,
    progress: bool,
    command: str | None,
    resume: bool,
    force: bool = False,
) -> Results:
    grid = config.grid()
    if resume and out is not None:  # an older run may have named an overridden scenario otherwise
        grid = recorded_names(out, grid)
    fps = max(1, round(1.0 / grid.scenarios[0].dt))
    backend = make_backend(config.backend, config.workers, config.address, config.video, fps,
                           config.episode_timeout)  # fmt: skip
    described = grid.describe()
    if out is not None:
        record_scenarios(out, described["scenarios"], resume, force)
        record_policies(out, config.policy_definitions(), resume, force)
    log = EpisodeLog(out / "episodes.csv", resume) if out is not None else None
    place = grid.placer()
    try:
        done = {key for key in log.done if place(key) is not None} if log is not None else set()
        todo = (task for task in grid.iter_tasks(config.render_mode) if task.key not in done)
        add = log.add if log is not None else (lambda outcome: None)
        total, keep = grid.size(), (_first_trajectories() if log is not None else None)
        outcomes = run_tasks(backend, todo, add, progress=progress, skipped=len(done),
                             total=total, keep=keep)  # fmt: skip
        records = log.finish(place) if log is not None else [o.record for o in outcomes]
    finally:
        if log is not None:
            log.close()
    rows = [aggregate(group) for group in group_records(records)]
    settings = {**described, "overrides": dict(config.overrides), "workers": config.workers,
                "backend": config.backend, "address": config.address,
                "episode_timeout_s": config.episode_timeout,
                "resumed_episodes": len(done)}  # fmt: skip
    meta = run_meta(command or shlex.join(sys.orig_argv), settings, records)
    named = {sc.name: sc for sc in grid.scenarios}
    return Results(rows, outcomes, meta, grid.scenarios[0], scenarios=named)


def _first_trajectories() -> Callable[[EpisodeOutcome], EpisodeOutcome]:
    """Keeps the trajectory of the first episode of each row that has one (the figures
    draw it) and drops the others, which are on disk: memory stays flat over a long run."""
    seen: set[tuple[Any, ...]] = set()

    def keep(outcome: EpisodeOutcome) -> EpisodeOutcome:
        row = outcome.record.key[:3]
        if outcome.trajectory is None:
            return outcome
        if row in seen:
            return EpisodeOutcome(outcome.record)
        seen.add(row)
        return outcome

    return keep
