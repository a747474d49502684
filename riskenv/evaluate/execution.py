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

import os
import shlex
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from riskenv.backends.run import DEFAULT_EPISODE_TIMEOUT_S, make_backend, run_tasks
from riskenv.episodes.records import EpisodeOutcome, aggregate, group_records
from riskenv.evaluate.arguments import check_run_arguments
from riskenv.evaluate.definitions import record_policies, record_scenarios, recorded_names
from riskenv.evaluate.evaluation import Evaluation
from riskenv.results.dataset import EpisodeLog
from riskenv.results.figures import draw_figures
from riskenv.results.files import run_meta
from riskenv.results.lock import check_fresh, locked
from riskenv.results.table import Results
from riskenv.scenarios.scenario import Scenario
from riskenv.sweep import file as sweeps
from riskenv.sweep.file import Sweep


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
        record_policies(out, config.policy_definitions(out), resume, force)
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
