"""One episode's data: its task, its record, its outcome, and the aggregation of
records into a table row (paper §3.6).

:func:`aggregate` turns the episodes of one (policy, α, scenario) into a row: the
success rate and the NaN-aware mean of every numeric column, with a Student-t 95%
half-width when there are several episodes.
"""

from __future__ import annotations

import math
import traceback
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, make_dataclass
from typing import Any

import numpy as np
from scipy import stats

from riskenv.envs.policy import Predictions
from riskenv.episodes import columns
from riskenv.scenarios.scenario import Scenario
from riskenv.sim.overlays import Shape

NUMERIC_COLUMNS: tuple[str, ...] = columns.KEYS
"""The per-episode numbers a row averages, from the metric spec (:mod:`riskenv.episodes.columns`):
the paper's columns in its order, then the collisions (in all and by kind), solver
failures, safety interventions and the mean path length of a robot."""

ROW_KEYS: tuple[str, ...] = (
    "policy",
    "alpha",
    "scenario",
    "episodes",
    "success_rate",
    *NUMERIC_COLUMNS,
)
"""Keys of every row; rows over several episodes add ``<column>_ci95`` per numeric column."""


@dataclass(frozen=True)
class EpisodeTask:
    """Everything one episode depends on; plain data, so it can go to another process.

    policy: a registered name or ``"package.module:ClassName"`` (see :mod:`riskenv.envs.registry`).
    alpha: the risk coefficient α passed as ``alpha=`` to the policy, or ``None`` for a
        policy that takes no α.
    scenario: the scenario, overrides already applied.
    seed: the seed of ``env.reset`` and ``policy.reset``.
    render_mode: ``None``, ``"human"`` or ``"rgb_array"`` (frames go to ``on_frame``).
    options: keyword options of ``registry.make(policy, **options)``, as (key, value)
        pairs (e.g. ``(("horizon", 8),)`` from a sweep file).
    label: the row's name for the policy, recorded as the record's ``policy``; ``""``
        means ``policy`` itself (a sweep names ``mpc`` with options ``mpc[horizon=8]``).
    predictions: also collect the policy's obstacle predictions after every ``act``
        (:func:`riskenv.policy.obstacle_predictions`, for :mod:`riskenv.calibrate`).
    """

    policy: str
    alpha: float | None
    scenario: Scenario
    seed: int
    render_mode: str | None = None
    options: tuple[tuple[str, Any], ...] = ()
    label: str = ""
    predictions: bool = False

    @property
    def name(self) -> str:
        """The policy's name in records and rows: ``label``, else ``policy``."""
        return self.label or self.policy

    @property
    def key(self) -> tuple[str, float | None, str, int]:
        """(policy name, α, scenario name, seed): what identifies the episode in a dataset."""
        return (self.name, self.alpha, self.scenario.name, self.seed)


def _record_doc() -> str:
    described = "\n".join(f"    {c.key}: {c.doc}." for c in columns.COLUMNS)
    return (
        "One episode's columns; ``nan`` where undefined (e.g. time to finish of a failure).\n\n"
        "    success: the environment's success (every robot arrived, no collision), no\n"
        "        solver failure, and no exception.\n"
        f"{described}\n"
        '    error: ``"ExceptionType: message"`` if the episode raised, else ``""``; every\n'
        "        number is then ``nan``.\n\n"
        "    The numbers are the columns of :data:`riskenv.episodes.columns.COLUMNS`, in\n"
        "    order, each ``nan`` unless given.\n"
    )


class _RecordMethods:
    def as_dict(self) -> dict[str, Any]:
        """A plain dict in field order."""
        return asdict(self)  # type: ignore[call-overload]

    @property
    def key(self) -> tuple[str, float | None, str, int]:
        """(policy, α, scenario, seed), as :attr:`EpisodeTask.key`."""
        return (self.policy, self.alpha, self.scenario, self.seed)  # type: ignore[attr-defined]


# The fields come from the metric spec, so that a new column is one entry there.
EpisodeRecord = make_dataclass(
    "EpisodeRecord",
    [
        ("policy", str),
        ("alpha", "float | None"),
        ("scenario", str),
        ("seed", int),
        ("success", bool),
        *((c.key, float, field(default=math.nan)) for c in columns.COLUMNS),
        ("error", str, field(default="")),
    ],
    bases=(_RecordMethods,),
    frozen=True,
    namespace={"__doc__": _record_doc()},
)
EpisodeRecord.__module__ = __name__  # pickled by reference, for worker processes


@dataclass(frozen=True)
class EpisodeOutcome:
    """An episode's record, its ground-truth trajectory and the shapes offered at the start.

    trajectory: :meth:`riskenv.sim.metrics.EpisodeRecorder.trajectory` arrays, ``None`` if
        the episode raised before the environment was reset.
    start_overlays: what :func:`riskenv.policy.overlays` returned after the first
        ``act`` (the inflated safety discs of paper Fig. 2).
    predictions: with ``task.predictions``, per ``act`` the control step t it acted at
        and the policy's :data:`~riskenv.policy.Predictions`; else empty.
    """

    record: EpisodeRecord
    trajectory: dict[str, np.ndarray] | None = None
    start_overlays: tuple[Shape, ...] = field(default_factory=tuple)
    predictions: tuple[tuple[int, Predictions], ...] = ()


COUNT_COLUMNS: tuple[str, ...] = tuple(c.key for c in columns.COLUMNS if c.kind == columns.COUNT)
"""Columns that count, so hold whole numbers (every ``"count"`` column)."""
REQUIRED_COLUMNS: tuple[str, ...] = (
    *(c.key for c in columns.COLUMNS if c.kind == columns.COUNT and c.since == 1),
    "path_length_m",
)
"""Columns an episode without an error always fills (the first layout's counts: a file of
an older layout lacks the later ones)."""
ERROR_LIMIT = 2000
"""The longest ``error`` a record keeps in episodes.csv (characters); a longer one is cut
there and written whole beside it (:func:`riskenv.results.files.record_line`)."""


def value_problem(column: str, value: float) -> str | None:
    """What is wrong with ``value`` in ``column`` (``None``: nothing): a number must be
    finite and >= 0 (NaN: undefined), a count whole."""
    if math.isnan(value):
        return None
    if not math.isfinite(value) or value < 0:
        return f"{column} must be a finite number >= 0 or empty, got {value!r}"
    if column in COUNT_COLUMNS and value != int(value):
        return f"{column} must be a whole count, got {value!r}"
    return None


def record_problem(record: EpisodeRecord) -> str | None:
    """What would make ``record`` unreadable in episodes.csv (``None``: nothing): a bad
    number (:func:`value_problem`), a required count missing in an episode without an
    error, a success with an error, an empty name."""
    for name in ("policy", "scenario"):
        if not getattr(record, name):
            return f"{name} is empty"
    for column in NUMERIC_COLUMNS:
        value = getattr(record, column)
        if not isinstance(value, int | float) or isinstance(value, bool):
            return f"{column} must be a number, got {value!r}"
        if (problem := value_problem(column, float(value))) is not None:
            return problem
    if not record.error:
        missing = [c for c in REQUIRED_COLUMNS if math.isnan(getattr(record, c))]
        if missing:
            return f"{missing[0]} is empty in an episode without an error"
    elif record.success:
        return "an episode with an error cannot be a success"
    return None


def failed_record(task: EpisodeTask, err: BaseException) -> EpisodeRecord:
    """The record of an episode that raised ``err``: the error on one line, where it was
    raised (``err.raised_at``, a ``file:line``, where the raising code names its caller)."""
    where = traceback.extract_tb(err.__traceback__)[-1:] if err.__traceback__ else []
    at = f"{where[0].filename}:{where[0].lineno}" if where else ""
    at = f" (at {getattr(err, 'raised_at', None) or at})" if at else ""
    error = " ".join(f"{type(err).__name__}: {err}{at}".split())  # one line, for the CSV
    return EpisodeRecord(task.name, task.alpha, task.scenario.name, task.seed, False, error=error)


def failed_outcome(task: EpisodeTask, err: BaseException) -> EpisodeOutcome:
    """The outcome of an episode that could not run at all (e.g. a worker process died)."""
    return EpisodeOutcome(failed_record(task, err))


def group_records(
    episodes: Iterable[EpisodeOutcome | EpisodeRecord],
) -> list[list[EpisodeRecord]]:
    """The records (of outcomes, or records themselves) grouped by (policy, α,
    scenario), groups and records in the order given."""
    groups: dict[tuple[Any, ...], list[EpisodeRecord]] = {}
    for episode in episodes:
        r = episode.record if isinstance(episode, EpisodeOutcome) else episode
        groups.setdefault((r.policy, r.alpha, r.scenario), []).append(r)
    return list(groups.values())


# ------------------------------------------------------------------------ aggregation


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """NaN-aware mean and Student-t 95% half-width of ``values``.

    NaN values (a failed episode's time to finish, a policy without solve times) are
    left out; the half-width is ``nan`` with fewer than two values left, the mean with
    none. Half-width = t₀.₉₇₅(k−1) · s / √k, with s the sample standard deviation.
    """
    x = np.asarray(values, dtype=float)
    x = x[~np.isnan(x)]
    if x.size == 0:
        return math.nan, math.nan
    mean = float(x.mean())
    if x.size < 2:
        return mean, math.nan
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return mean, float(half)


def aggregate(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """One row (keys :data:`ROW_KEYS`, plus ``*_ci95`` when there are several episodes).

    ``success_rate`` counts failed and crashed episodes as failures; every other number
    is the NaN-aware mean over episodes (:func:`mean_ci95`), so e.g. the time to finish
    averages the successful episodes only. Solve times are means of per-episode values.
    """
    if not records:
        raise ValueError("aggregate() needs at least one episode record")
    first = records[0]
    row: dict[str, Any] = {
        "policy": first.policy,
        "alpha": first.alpha,
        "scenario": first.scenario,
        "episodes": len(records),
        "success_rate": sum(r.success for r in records) / len(records),
    }
    for column in NUMERIC_COLUMNS:
        mean, half = mean_ci95([getattr(r, column) for r in records])
        row[column] = mean
        if len(records) > 1:
            row[f"{column}_ci95"] = half
    return row
