"""The summary and figures of a results directory, from its files alone.

``DIR/episodes.csv`` (columns in :mod:`riskenv.results.table`) is a dataset: the harness
appends each episode as it finishes (:class:`~riskenv.results.dataset.EpisodeLog`), ``--resume``
reads it back to skip what is done (the rows' definitions: :mod:`riskenv.evaluate.definitions`;
the directory's lock: :mod:`riskenv.results.lock`; all re-exported here), and ::

    python -m riskenv.report DIR

prints its table (success rates, means ± 95% CI per policy, α and scenario), writes
``DIR/summary.csv`` and re-draws the figures per scenario, ``tradeoff_<scenario>.png``
(more than one α) and ``comparison_<scenario>.png`` (more than one policy), without
running an episode; on the file of an interrupted run too. The collision thresholds of
a scenario come from ``DIR/results.json`` when the run got as far as writing it, else
from the scenario of that name, else the :class:`~riskenv.scenarios.scenario.Scenario` defaults.
The trajectory figures need the trajectories in memory: ``--plot`` of the run draws them.

Exit codes: 0; 1 when the summary or figures cannot be written (a read-only DIR: the
table is printed); 2 when DIR holds no readable episodes.csv.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from riskenv.episodes.records import EpisodeRecord, aggregate, group_records
from riskenv.results.dataset import read_episodes
from riskenv.results.files import write_summary
from riskenv.results.lock import check_entries
from riskenv.results.table import COLUMNS_OPTION, check_columns, format_table
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.scenario import Scenario

GEOMETRY = ("workspace", "robot_radius", "obstacle_radius")
"""The Scenario fields the figures read."""


def summarise(records: Sequence[EpisodeRecord]) -> list[dict[str, Any]]:
    """One row per (policy, α, scenario) of ``records``, in first-seen order."""
    return [aggregate(group) for group in group_records(records)]


def scenario_geometry(out: str | os.PathLike[str], names: Sequence[str]) -> dict[str, Scenario]:
    """A scenario per name with the run's geometry (see the module docstring)."""
    meta: dict[str, Any] = {}
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError):  # no results.json
        meta = json.loads((Path(out) / "results.json").read_text(encoding="utf-8"))["meta"]
    described = meta.get("scenarios") or {meta.get("scenario"): meta.get("scenario_fields")}
    found = {}
    for name in names:
        try:
            base = scenarios.get(name)
        except ValueError:
            base = Scenario(name=name)
        values = described.get(name) or {}
        geometry = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        try:
            found[name] = base.replace(**{k: v for k, v in geometry.items() if k in GEOMETRY})
        except (ValueError, TypeError):
            found[name] = base
    return found


def draw(out: str | os.PathLike[str]) -> list[Path]:
    """The trade-off and comparison figures of ``out/episodes.csv``; the paths written."""
    records = read_episodes(Path(out) / "episodes.csv")
    rows = summarise(records)
    geometry = scenario_geometry(out, list(dict.fromkeys(r.scenario for r in records)))
    from riskenv.results import plots  # matplotlib, only when drawing

    return plots.save_summary_figures(rows, records, geometry, out)


def print_failures(records: Sequence[EpisodeRecord], most: int = 10) -> None:
    """The errors of the first ``most`` failed ``records`` on stderr, then how many more."""
    failed = [r for r in records if r.error]
    for record in failed[:most]:
        alpha = "" if record.alpha is None else f" α {record.alpha:g}"
        print(
            f"episode {record.policy}{alpha} {record.scenario} seed {record.seed} failed: "
            f"{record.error}",
            file=sys.stderr,
        )
    if len(failed) > most:
        print(f"… and {len(failed) - most} more failed episodes", file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m riskenv.report``."""
    parser = argparse.ArgumentParser(
        prog="python -m riskenv.report",
        description="Summarise and re-draw an evaluation directory from its episodes.csv.",
    )
    parser.add_argument("dir", metavar="DIR", help="the --out DIR of python -m riskenv.evaluate")
    parser.add_argument("--columns", **COLUMNS_OPTION)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Print the summary of DIR, write DIR/summary.csv and the figures; the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    check_columns(parser, args)
    path = Path(args.dir) / "episodes.csv"
    try:
        records = read_episodes(path)
    except (OSError, ValueError) as err:
        parser.error(f"cannot read {path}: {err}")
    if not records:
        parser.error(f"{path} holds no episodes yet")
    rows = summarise(records)
    print(format_table(rows, args.columns), flush=True)
    try:
        check_entries(args.dir)
        files = [write_summary(Path(args.dir) / "summary.csv", rows), *draw(args.dir)]
    except ValueError as err:
        parser.error(str(err))
    except OSError as err:  # a read-only directory: the table is printed, the files not
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        print(f"error: cannot write the summary or figures: {err.strerror or err}{where}",
              file=sys.stderr)  # fmt: skip
        return 1
    print_failures(records)
    print(f"wrote {len(files)} files to {args.dir}", file=sys.stderr)
    return 0
