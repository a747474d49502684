"""Is α calibrated? Coverage of every policy's obstacle predictions, against ground truth.

    python -m riskenv.calibrate --policy mpc dmpc --alpha 0.90 0.95 0.99 \\
        --scenario paper-5r4o --episodes 100 --seed 2000 --workers 2 --out DIR

runs the closed loop of each policy (with each α, for policies that take one; once,
scored at every α, for the others) on the seeds S … S+K−1 and, at every control cycle,
robot, obstacle and horizon step k, checks whether the true position at t + kΔt lies
inside κ(α)·σ_max,k of the predicted mean (the paper's disc, §3.4) and inside the
α-ellipse of the full covariance (Mahalanobis). The maths and the categories are in
:mod:`riskenv.calibrate.coverage`; predictions come through the protocol of
:func:`riskenv.policy.obstacle_predictions`; ground truth, manoeuvres included, from
the episode record. As each episode ends, its samples go to ``DIR/samples/`` and its
row to ``DIR/episodes.csv`` (:mod:`riskenv.calibrate.store`; the harness's files, with
``scenarios.json`` and ``policies.json``), so that an interrupted run resumes
(``--resume``) to the calibration an uninterrupted one gives; then it writes
``DIR/calibration.json``, ``DIR/calibration.csv`` and ``DIR/calibration.png``
(reliability diagram and coverage against k). ``--set FIELD=VALUE`` (repeatable) sets
a Scenario field as in ``riskenv.evaluate``, e.g. ``--set 'sensor={model="range_bearing"}'``;
the scenario is then named by it.

``calibration.json``: ``{"schema": 1, "rows": [...], "meta": {...}}``. Each row:
``policy``, ``scenario``, ``alpha``, ``episodes``, ``samples``, ``unscored_samples``
(predictions that could not be measured: non-finite, or an invalid covariance; left
out), ``coverage`` and ``coverage_ci95`` ([low, high]; ``null`` with fewer than two
episodes), the same for ``coverage_first_cycles``,
``coverage_after_warmup``, ``coverage_after_manoeuvre`` and
``coverage_undisturbed`` (each with ``samples_<category>``), ``by_step`` (coverage per
k = 1 … N), all of these again prefixed ``mahalanobis_`` for the ellipse,
``manoeuvres`` (events per kind over the episodes), ``episodes_with_collision`` and
``failed_episodes`` (their errors are in ``meta.failed_episodes``). ``calibration.csv``
holds the scalar columns.
"""

from __future__ import annotations

import os
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from riskenv.backends.run import DEFAULT_EPISODE_TIMEOUT_S, make_backend, run_tasks
from riskenv.calibrate import coverage, store
from riskenv.calibrate.store import EpisodeData
from riskenv.envs import registry
from riskenv.episodes.records import EpisodeOutcome, EpisodeRecord
from riskenv.evaluate.definitions import record_policies, record_scenarios
from riskenv.evaluate.evaluation import Evaluation
from riskenv.results.dataset import EpisodeLog
from riskenv.results.files import FAILURE_KEYS, atomic_write, csv_line, machine_meta, write_json
from riskenv.results.lock import check_directory, check_fresh, locked
from riskenv.results.table import format_alpha
from riskenv.scenarios.scenario import Scenario
from riskenv.sim.obstacles import MANOEUVRES

RESAMPLES = 1000
"""Bootstrap resamples of the episodes for each 95% interval."""

SUMMARY = coverage.CATEGORIES
NAMES = {"all": "coverage", **{c: f"coverage_{c}" for c in SUMMARY[1:]}}


@dataclass(frozen=True)
class Calibration:
    """The rows of a calibration run (see the module docstring) and where they went."""

    rows: list[dict[str, Any]]
    files: tuple[Path, ...] = ()
    episodes: tuple[EpisodeRecord, ...] = ()
    """Every episode's record, failed ones with their ``error``."""

    def table(self) -> str:
        """A Markdown table of the disc coverage (and the ellipse's, after warm-up)."""
        head = (
            "Policy", "Scenario", "α", "Samples", "Coverage", "First 5 cycles",
            "After warm-up", "After manoeuvre", "Undisturbed", "Ellipse after warm-up",
        )  # fmt: skip
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in self.rows:
            cells = [r["policy"], r["scenario"], format_alpha(r["alpha"]), str(r["samples"])]
            for key in (
                "coverage",
                *(NAMES[c] for c in SUMMARY[1:]),
                "mahalanobis_coverage_after_warmup",
            ):
                lo, hi = r[f"{key}_ci95"]
                interval = f" [{lo:.3f}, {hi:.3f}]" if lo == lo and hi == hi else ""
                cells.append(f"{r[key]:.3f}{interval}" if r[key] == r[key] else "—")
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


def _check(policies: Sequence[str], alphas: Sequence[float], scenario: Scenario) -> None:
    """Fail before running anything: the scenario's obstacles, the protocol (the rest is
    checked by :class:`~riskenv.evaluate.Evaluation`)."""
    if scenario.n_obstacles < 1:
        raise ValueError(
            f"scenario {scenario.name!r} has no obstacles: calibration needs n_obstacles >= 1"
        )
    for spec in policies:
        factory = registry.load(spec)  # "unknown policy 'x'; known policies: …"
        if not callable(getattr(factory, "obstacle_predictions", None)):
            raise ValueError(
                f"policy {spec!r} does not expose obstacle predictions (it needs a method "
                "obstacle_predictions(), see riskenv.policy.obstacle_predictions); "
                "policies that do: " + ", ".join(_predicting())
            )


def _predicting() -> list[str]:
    out = []
    for name in registry.known():
        try:
            if callable(getattr(registry.load(name), "obstacle_predictions", None)):
                out.append(name)
        except Exception:  # a policy whose extra is not installed
            continue
    return out


def run(
    policies: Sequence[str] | str = ("mpc",),
    alphas: Sequence[float] | float = (0.90, 0.95, 0.99),
    scenario: str | Scenario = "paper-3r2o",
    seed: int | None = None,
    episodes: int = 100,
    *,
    options: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool = False,
    resume: bool = False,
    overwrite: bool = False,
    episode_timeout: float | None = DEFAULT_EPISODE_TIMEOUT_S,
    force_resume: bool = False,
) -> Calibration:
    """Measure the coverage of ``policies`` on ``scenario``; see the module docstring.

    ``options`` go to every policy that takes them, e.g. ``{"belief": {"model": "cv"}}``
    for the paper's filter; an option that none of them takes is an error.
    ``overrides``: Scenario fields to replace (the scenario is then named by them, as in
    :func:`riskenv.evaluate.run`). The
    arguments are checked as :func:`riskenv.evaluate.run` checks them (``ValueError``
    naming the bad value), before any episode runs. ``out``: each episode's samples go
    to ``out/samples/`` and its row to ``out/episodes.csv`` as it ends (the files of
    :func:`riskenv.evaluate.run`), then the calibration files; ``resume`` continues a
    run there, ``overwrite`` starts afresh (one of them is needed if it holds
    episodes). ``episode_timeout`` and ``force_resume``: as for :func:`riskenv.evaluate.run`.
    Rows are ordered by policy, then α.
    """
    if not isinstance(options or {}, dict):
        raise ValueError(f"options must be a dict, got {options!r}")
    if "alpha" in (options or {}):
        raise ValueError("alpha is set by alphas (--alpha), not by options")
    flags = {"progress": progress, "resume": resume, "overwrite": overwrite,
             "force_resume": force_resume}  # fmt: skip
    for name, flag in flags.items():
        if not isinstance(flag, bool):
            raise ValueError(f"{name} must be True or False, got {flag!r}")
    config = Evaluation(
        policies, alphas, scenario, seed, episodes, options=options or {},
        overrides=overrides or {}, workers=workers,
        backend=backend, address=address, episode_timeout=episode_timeout,
    )  # fmt: skip
    _check(config.policies, config.alphas, config.resolved_scenario())
    if out is None:
        if resume or overwrite or force_resume:
            raise ValueError("resume and overwrite need out, the directory of the run")
        return _measure(config, None, progress, False)
    path = check_directory(out, "out")
    resume = resume or force_resume
    with locked(path):
        check_fresh(path, resume, overwrite)
        return _measure(config, path, progress, resume, force_resume)


def _measure(
    config: Evaluation, out: Path | None, progress: bool, resume: bool, force: bool = False
) -> Calibration:
    """Run the episodes of ``config`` not yet in ``out`` (streamed there), then score them."""
    grid = config.grid()
    sc = grid.scenarios[0]
    backend = make_backend(config.backend, config.workers, config.address,
                           timeout=config.episode_timeout)  # fmt: skip
    kept: dict[tuple[Any, ...], EpisodeData] = {}
    log = None
    if out is not None:
        described = grid.describe()
        record_scenarios(out, described["scenarios"], resume, force)
        record_policies(out, config.policy_definitions(out), resume, force)
        log = EpisodeLog(out / "episodes.csv", resume)

    def add(outcome: EpisodeOutcome) -> None:
        record = outcome.record
        data = EpisodeData.of(outcome) if not record.error and outcome.trajectory else None
        if log is None:
            if data is not None:
                kept[record.key] = data
            return
        if data is not None:  # the samples first: every row of the log has its file
            store.write(store.samples_path(out, record), data)
        log.append(record)

    place = grid.placer()
    try:
        done = set()
        if log is not None:
            done = {k for k in log.done if place(k) is not None and _held(out, log, k)}
        todo = (replace(t, predictions=True) for t in grid.iter_tasks() if t.key not in done)
        outcomes = run_tasks(backend, todo, add, progress=progress, skipped=len(done),
                             total=grid.size(), keep=_record_only)  # fmt: skip
        records = log.finish(place) if log is not None else [o.record for o in outcomes]
    finally:
        if log is not None:
            log.close()
    rows = []
    for entry, alpha in grid.rows():
        chunk = [r for r in records if r.key[:3] == (entry.label, alpha, sc.name)]
        data = [_data(out, r, kept) for r in chunk if not r.error]
        levels = [alpha] if alpha is not None else list(grid.alphas)
        rows += summarise(entry.label, sc.name, chunk, data, levels)
    files = save(rows, out, records) if out is not None else ()
    return Calibration(rows, tuple(files), tuple(records))


def _record_only(outcome: EpisodeOutcome) -> EpisodeOutcome:
    return EpisodeOutcome(outcome.record)  # the samples are kept apart: memory stays flat


def _held(out: Path, log: EpisodeLog, key: tuple[Any, ...]) -> bool:
    """Whether the finished episode ``key`` of the log has its samples file."""
    policy, alpha, scenario, seed = key
    record = EpisodeRecord(policy, alpha, scenario, seed, False)
    return store.samples_path(out, record).is_file()


def _data(out: Path | None, record: EpisodeRecord, kept: dict) -> EpisodeData:
    return kept[record.key] if out is None else store.read(store.samples_path(out, record))


def summarise(
    policy: str,
    scenario: str,
    records: Sequence[EpisodeRecord],
    data: Sequence[EpisodeData],
    alphas: Sequence[float],
) -> list[dict[str, Any]]:
    """One row per α of the episodes of one policy run: ``records`` all of them, ``data``
    those that finished without an error, in seed order."""
    samples = [d.samples for d in data]
    horizon = max((int(s.step.max()) for s in samples if s.size), default=1)
    counts = coverage.CoverageCounts.of(samples, [coverage.radius(a) for a in alphas], horizon)
    weights = coverage.bootstrap_weights(len(data), RESAMPLES) if data else np.zeros((0, 0))
    kinds: Counter[str] = Counter()
    for d in data:
        kinds.update(d.manoeuvres)
    measures = (("disc", ""), ("mahalanobis", "mahalanobis_"))
    n_alphas = len(alphas)
    # per measure and category, the coverage (A,) and its interval (A, 2), once for all α
    summary = {
        (measure, category): (
            counts.coverage(measure, category) if data else np.full(n_alphas, np.nan),
            coverage.interval(counts, measure, category, weights)
            if data
            else np.full((n_alphas, 2), np.nan),
        )
        for measure, _ in measures
        for category in SUMMARY
    }
    by_step = {measure: counts.by_step(measure) for measure, _ in measures}
    rows = []
    for a_index, alpha in enumerate(alphas):
        row: dict[str, Any] = {
            "policy": policy,
            "scenario": scenario,
            "alpha": float(alpha),
            "episodes": len(records),
            "samples": counts.samples("all"),
            "unscored_samples": sum(s.unscored for s in samples),
        }
        for measure, prefix in measures:
            for category in SUMMARY:
                key = prefix + NAMES[category]
                value, ci = summary[measure, category]
                row[key] = float(value[a_index])
                row[f"{key}_ci95"] = [float(ci[a_index, 0]), float(ci[a_index, 1])]
                if not prefix:
                    row[f"samples_{category}"] = counts.samples(category)
            row[f"{prefix}by_step"] = [float(v) for v in by_step[measure][:, a_index]]
        row["manoeuvres"] = {name: kinds[name] for name in MANOEUVRES.values()}
        row["episodes_with_collision"] = sum(r.collisions > 0 for r in records if not r.error)
        row["failed_episodes"] = sum(bool(r.error) for r in records)
        rows.append(row)
    return rows


def csv_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The scalar columns of the rows (intervals as ``_low``/``_high``), in row order."""
    columns: list[str] = []
    for key, value in rows[0].items() if rows else ():
        if isinstance(value, list) and key.endswith("_ci95"):
            columns += [f"{key}_low", f"{key}_high"]
        elif not isinstance(value, list | dict):
            columns.append(key)
    return columns


def save(
    rows: Sequence[dict[str, Any]], out: Path, records: Sequence[EpisodeRecord] = ()
) -> list[Path]:
    """calibration.json, calibration.csv and calibration.png in ``out``, each atomically;
    the json's ``meta`` names the failed ``records`` and their errors."""
    out.mkdir(parents=True, exist_ok=True)
    meta = machine_meta(
        command=" ".join(sys.orig_argv),
        resamples=RESAMPLES,
        warmup_cycles=coverage.WARMUP,
        manoeuvre_window=coverage.MANOEUVRE_WINDOW,
        failed_episodes=[
            {k: v for k, v in r.as_dict().items() if k in FAILURE_KEYS} for r in records if r.error
        ],
    )
    files = [write_json(out / "calibration.json", {"schema": 1, "rows": list(rows), "meta": meta})]
    columns = csv_columns(rows)

    def cells(row: dict[str, Any]) -> list[Any]:
        flat = dict(row)
        for key, value in row.items():
            if isinstance(value, list) and key.endswith("_ci95"):
                flat[f"{key}_low"], flat[f"{key}_high"] = value
        return [flat[c] for c in columns]

    text = csv_line(columns) + "".join(csv_line(cells(r)) for r in rows)
    files.append(atomic_write(out / "calibration.csv", lambda f: f.write(text)))
    from riskenv.calibrate.figure import reliability_figure
    from riskenv.results.plots import save_png

    files.append(save_png(reliability_figure(rows), out / "calibration.png"))
    return files
