"""Evaluation results in memory: :class:`Results` (what :func:`riskenv.evaluate.run`
returns) and the paper's table; the files they are saved to are :mod:`riskenv.results.files`."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from riskenv.episodes.columns import COLUMNS, COUNT, KEYS, chosen, column
from riskenv.episodes.records import EpisodeOutcome, EpisodeRecord
from riskenv.results.files import write_csv, write_json, write_summary, write_trajectory
from riskenv.results.lock import check_entries
from riskenv.scenarios.scenario import Scenario

HEADERS: tuple[str, ...] = (
    "Policy", "Scenario", "α", "Success", "Episodes", *(c.header for c in COLUMNS),
)  # fmt: skip
"""The printed table's column headers, in order (the numbers' from
:mod:`riskenv.episodes.columns`)."""

MISSING = "–"


@dataclass(frozen=True)
class Results:
    """What :func:`riskenv.evaluate.run` returns.

    rows: one aggregated record per (policy, α, scenario), see the module docstring.
    outcomes: every episode in run order (record, trajectory, starting overlays).
    meta: command line, versions, seeds and settings of the run.
    scenario: the (first) scenario the episodes ran in (overrides applied).
    files: the files written by :meth:`save` (empty if nothing was written).
    scenarios: every scenario of the run by name (empty: just ``scenario``).

    With ``--out DIR`` the rows summarise every episode in DIR/episodes.csv (a resumed
    run's earlier episodes too); ``outcomes`` are the episodes that ran this time.
    """

    rows: list[dict[str, Any]]
    outcomes: list[EpisodeOutcome]
    meta: dict[str, Any]
    scenario: Scenario
    files: tuple[Path, ...] = field(default_factory=tuple)
    scenarios: dict[str, Scenario] = field(default_factory=dict)

    @property
    def episodes(self) -> list[EpisodeRecord]:
        """The per-episode records, in run order."""
        return [o.record for o in self.outcomes]

    def table(self, columns: str | Sequence[str] = "all") -> str:
        """The rows as the paper's table, GitHub Markdown: policy, scenario, α, success
        ("Yes"/"No" for one episode, else the rate), episodes, then ``columns`` of
        :data:`riskenv.episodes.columns.COLUMNS` (mean ± 95% CI over episodes): ``"all"``,
        ``"default"`` (what the CLI prints) or a list of keys."""
        return format_table(self.rows, columns)

    def __repr__(self) -> str:
        """The counts (rows, episodes, failed, resumed, files), then :meth:`table`; the
        outcomes' trajectories are left out (they run to megabytes)."""
        held = sum(r["episodes"] for r in self.rows)
        failed = len(self.meta.get("failed_episodes", ()))
        resumed = self.meta.get("resumed_episodes", 0)
        counts = [
            f"{len(self.rows)} rows",
            f"{held} episodes",
            f"{failed} failed",
            f"{len(self.outcomes)} run now",
            *([f"{resumed} resumed"] if resumed else []),
            *([f"{len(self.files)} files written"] if self.files else []),
        ]
        return f"<Results: {', '.join(counts)}>\n{self.table()}"

    def save(
        self, out: str | os.PathLike[str], episodes: bool = True, overwrite: bool = False
    ) -> list[Path]:
        """Write results.json and summary.csv; with ``episodes`` also episodes.csv and the
        trajectories (the harness writes those as episodes finish, and passes False). The
        figures are :func:`riskenv.results.figures.draw_figures`. A directory that already
        holds results (episodes.csv, results.json or summary.csv) is refused
        (``ValueError``) unless ``overwrite``; a symbolic link among them always is."""
        out = Path(out)
        check_entries(out)
        held = [n for n in ("episodes.csv", "results.json", "summary.csv") if (out / n).exists()]
        if held and not overwrite:
            raise ValueError(
                f"{out} already holds results ({', '.join(held)}): pass overwrite=True to "
                "replace them, or save to another directory"
            )
        written = []
        if episodes:
            written.append(write_csv(out / "episodes.csv", self.episodes))
            written.extend(write_trajectory(out, o) for o in self.outcomes if o.trajectory)
        written.append(write_json(out / "results.json", {"rows": self.rows, "meta": self.meta}))
        written.append(write_summary(out / "summary.csv", self.rows))
        return written


def format_cell(value: Any, ci: Any, decimals: int, integral: bool) -> str:
    """``value`` with ``decimals`` places (an integer when ``integral``), ``± ci`` if given."""
    if value is None or not math.isfinite(value):
        return MISSING
    text = f"{round(value):d}" if integral else f"{value:.{decimals}f}"
    if ci is not None and math.isfinite(ci):
        text += f" ± {ci:.{decimals}f}"
    return text


def format_alpha(alpha: float | None) -> str:
    """α as the paper prints it (0.90, 0.95, 0.99; more places only when needed)."""
    if alpha is None:
        return MISSING
    return f"{alpha:.2f}" if round(alpha, 2) == alpha else f"{alpha:g}"


def format_success(row: dict[str, Any]) -> str:
    """ "Yes"/"No" for one episode, the success rate in % for several."""
    if row["episodes"] == 1:
        return "Yes" if row["success_rate"] == 1.0 else "No"
    return f"{100 * row['success_rate']:.0f}%"


def format_table(rows: Sequence[dict[str, Any]], columns: str | Sequence[str] = "all") -> str:
    """A Markdown table of ``rows``; mean ± 95% CI over episodes. ``columns``: ``"all"``
    (:data:`HEADERS`), ``"default"`` (the paper's and collisions, short headers, to fit
    a terminal) or a list of column keys (:func:`riskenv.episodes.columns.chosen`)."""
    keys = chosen(columns)
    shown = [column(k) for k in keys]
    full = keys == KEYS
    lines = [[*HEADERS[:5], *(c.header if full else c.short or c.header for c in shown)]]
    for row in rows:
        several = row["episodes"] > 1
        cells = [
            str(row["policy"]),
            str(row["scenario"]),
            format_alpha(row["alpha"]),
            format_success(row),
            str(row["episodes"]),
        ]
        for c in shown:
            ci = row.get(f"{c.key}_ci95") if several else None
            cells.append(
                format_cell(row.get(c.key), ci, c.decimals, c.kind == COUNT and not several)
            )
        lines.append(cells)
    widths = [max(len(line[i]) for line in lines) for i in range(len(lines[0]))]

    def join(cells: Iterable[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([join(lines[0]), rule, *(join(cells) for cells in lines[1:])])


COLUMNS_OPTION: dict[str, Any] = dict(
    nargs="+", default=["default"], metavar="COLUMN",
    help="the printed table's columns: default (the paper's and collisions), all, or "
    f"some of {', '.join(KEYS)}; the files keep every column",
)  # fmt: skip
"""``--columns``, of ``python -m riskenv.evaluate`` and ``python -m riskenv.report``."""


def check_columns(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``parser.error`` (exit 2) naming a ``--columns`` value that is no column."""
    try:
        args.columns = chosen(args.columns)
    except ValueError as err:
        parser.error(f"--columns: {err}")
