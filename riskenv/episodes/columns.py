"""The metric spec: every number the harness measures on an episode, declared once.

A :class:`Column` is one per-episode number: its ``key`` (the column of episodes.csv,
summary.csv and results.json), its printed ``header``, its ``decimals``, its ``kind``
(a ``"count"`` of events, printed as an integer for one episode, or a ``"measure"``),
the lower bound of its domain (the figures clip intervals there) and how it is
``read`` from an episode: the environment's ground truth
(:class:`~riskenv.sim.metrics.EpisodeMetrics`) and the policy's ``statistics()``.

Everything else derives from :data:`COLUMNS`: the fields of
:class:`~riskenv.episodes.records.EpisodeRecord` (and so episodes.csv), the keys of a row and
its ``*_ci95`` companions (summary.csv, results.json), the printed table and the
panels of the figures (``figure=True``). Adding a metric is one entry here; a policy
statistic becomes a column with ``read=statistic("name")``.

``since`` is the version of the episodes.csv layout that added the column, so that a
file written before it still reads (the column is then empty: unknown, not zero).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from riskenv.sim.metrics import EpisodeMetrics

COUNT = "count"
MEASURE = "measure"
KINDS = (COUNT, MEASURE)

Reader = Callable[[EpisodeMetrics, Mapping[str, Any]], float]
"""How a column is read: (ground-truth metrics, the policy's statistics) -> number."""


@dataclass(frozen=True)
class Column:
    """One per-episode number of the harness.

    key: the column name in every file and the key of a row (``<key>_ci95`` beside it).
    header: the printed table's header, with the unit.
    decimals: places of a mean (and of its 95% interval).
    kind: ``"count"`` (events; an integer for one episode) or ``"measure"``.
    read: the number of one episode, from its metrics and the policy's statistics.
    doc: one line saying what it is, for the documentation of the records.
    low: the lower bound of its domain (figures clip intervals to it).
    since: the episodes.csv layout version that added it (1: the first).
    figure: whether the trade-off and comparison figures draw a panel of it.
    empty: why such a panel can have nothing to draw, written in it when it has not.
    short: the header in a table of chosen columns (``""``: ``header``), so that the
        default table fits a terminal.
    """

    key: str
    header: str
    decimals: int
    kind: str
    read: Reader
    doc: str
    low: float = 0.0
    since: int = 1
    figure: bool = False
    empty: str = "no episode has a value"
    short: str = ""

    def __post_init__(self) -> None:
        if not self.key.isidentifier():
            raise ValueError(f"a column key must be an identifier, got {self.key!r}")
        if self.kind not in KINDS:
            raise ValueError(f"column kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not (isinstance(self.decimals, int) and 0 <= self.decimals <= 6):
            raise ValueError(f"column decimals must be an integer in 0 … 6, got {self.decimals!r}")
        if not callable(self.read):
            raise ValueError(f"column {self.key!r} needs a reader, got {self.read!r}")


def statistic(name: str, default: float = 0.0) -> Reader:
    """A reader of the policy's ``statistics()[name]`` (``default`` if it reports none)."""

    def read(_: EpisodeMetrics, stats: Mapping[str, Any]) -> float:
        return float(stats.get(name, default))

    return read


def _solve_ms(reduce: Callable[[np.ndarray], float]) -> Reader:
    def read(_: EpisodeMetrics, stats: Mapping[str, Any]) -> float:
        ms = np.asarray(stats.get("solve_times_s", ()), dtype=float) * 1e3
        return float(reduce(ms)) if ms.size else math.nan

    return read


def _metric(name: str) -> Reader:
    def read(m: EpisodeMetrics, _: Mapping[str, Any]) -> float:
        return float(getattr(m, name))

    return read


COLUMNS: tuple[Column, ...] = (
    Column("time_to_finish_s", "Time to finish (s)", 2, MEASURE, _metric("time_to_finish_s"),
           "simulated time at which the last robot arrived (s); empty unless all did",
           figure=True, empty="no episode had every robot arrive", short="Time (s)"),
    Column("min_d_rr_m", "Min d(R,R) (m)", 3, MEASURE, _metric("min_d_rr_m"),
           "smallest robot–robot centre distance (m)", figure=True,
           empty="fewer than two robots", short="Min d(R,R)"),
    Column("min_d_ro_m", "Min d(R,O) (m)", 3, MEASURE, _metric("min_d_ro_m"),
           "smallest robot–obstacle centre distance (m)", figure=True,
           empty="no obstacles in the scenario", short="Min d(R,O)"),
    Column("mean_solve_ms", "Mean solve (ms)", 2, MEASURE, _solve_ms(np.mean),
           "mean of the policy's solve_times_s statistic (ms); empty if it reports none"),
    Column("p95_solve_ms", "P95 solve (ms)", 2, MEASURE,
           _solve_ms(lambda ms: np.percentile(ms, 95)),
           "95th percentile of the policy's solve_times_s (ms); empty if it reports none"),
    Column("mpc_solves", "MPC solves", 1, COUNT, _metric("control_cycles"),
           "control cycles taken (the paper's MPC solves)"),
    Column("collisions", "Collisions", 2, COUNT, _metric("collisions"),
           "contact events of a robot with anything"),
    Column("collisions_robot", "Robot collisions", 2, COUNT, _metric("collisions_robot"),
           "contact events between two robots", since=2),
    Column("collisions_obstacle", "Obstacle collisions", 2, COUNT,
           _metric("collisions_obstacle"), "contact events of a robot with an obstacle",
           since=2),
    Column("collisions_wall", "Wall collisions", 2, COUNT, _metric("collisions_wall"),
           "contact events of a robot with a wall", since=2),
    Column("solver_failures", "Solver failures", 2, COUNT, statistic("solver_failures"),
           "the policy's solver_failures statistic (0 if it reports none)"),
    Column("safety_interventions", "Safety interventions", 2, COUNT,
           statistic("safety_interventions"),
           "the policy's safety_interventions statistic (0 if it reports none)", since=2),
    Column("path_length_m", "Path length (m)", 2, MEASURE,
           lambda m, _: float(np.mean(m.path_length_m)),
           "distance travelled, mean over robots (m)"),
)  # fmt: skip
"""Every per-episode number, in the order of the files and the table."""

KEYS: tuple[str, ...] = tuple(c.key for c in COLUMNS)
"""The keys of :data:`COLUMNS`, in order."""

DEFAULT_KEYS: tuple[str, ...] = (
    "time_to_finish_s", "min_d_rr_m", "min_d_ro_m", "mean_solve_ms", "collisions",
)  # fmt: skip
"""The columns the CLI prints by default: the paper's, plus collisions (the files keep all)."""


def chosen(spec: str | Sequence[str]) -> tuple[str, ...]:
    """The column keys of a table: ``"default"`` (:data:`DEFAULT_KEYS`), ``"all"``
    (:data:`KEYS`) or a list of keys; ``ValueError`` naming an unknown key."""
    if isinstance(spec, str):
        spec = [spec]
    if list(spec) == ["default"]:
        return DEFAULT_KEYS
    if list(spec) == ["all"]:
        return KEYS
    unknown = [k for k in spec if k not in KEYS]
    if unknown or not spec:
        raise ValueError(
            f"unknown column(s) {', '.join(map(repr, unknown))}; give 'default', 'all' or "
            f"some of: {', '.join(KEYS)}"
            if unknown
            else "give at least one column"
        )
    return tuple(dict.fromkeys(spec))


LAYOUT_VERSION = max(c.since for c in COLUMNS)
"""The version of the episodes.csv layout written now."""


def column(key: str) -> Column:
    """The column called ``key``; ``KeyError`` naming the known ones otherwise."""
    for c in COLUMNS:
        if c.key == key:
            return c
    raise KeyError(f"no column {key!r}; the columns are {', '.join(KEYS)}")


def keys_of_layout(version: int) -> tuple[str, ...]:
    """The column keys of episodes.csv layout ``version`` (those added by then)."""
    return tuple(c.key for c in COLUMNS if c.since <= version)


def read_episode(metrics: EpisodeMetrics, stats: Mapping[str, Any]) -> dict[str, float]:
    """Every column of one episode, by key; a count as an ``int`` (``30``, not ``30.0``,
    in episodes.csv)."""
    values = {}
    for c in COLUMNS:
        value = float(c.read(metrics, stats))
        integral = c.kind == COUNT and math.isfinite(value) and value.is_integer()
        values[c.key] = int(value) if integral else value
    return values


def figure_columns() -> tuple[Column, ...]:
    """The columns the trade-off and comparison figures draw, one panel each."""
    return tuple(c for c in COLUMNS if c.figure)
