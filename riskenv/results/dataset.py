"""``DIR/episodes.csv`` as a dataset: each finished episode appended as one whole line
(:class:`EpisodeLog`), and read back with every cell checked (:func:`read_episodes`),
naming ``file:line`` and the cell at fault (:class:`DatasetError`)."""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

from riskenv.episodes.records import (
    NUMERIC_COLUMNS,
    EpisodeOutcome,
    EpisodeRecord,
    record_problem,
    value_problem,
)
from riskenv.results.files import (
    EPISODE_COLUMNS,
    EPISODE_LAYOUTS,
    atomic_write,
    csv_line,
    record_line,
    write_trajectory,
)

EpisodeKey = tuple[str, float | None, str, int]
"""(policy, α, scenario, seed): one episode of a grid, as ``EpisodeRecord.key``."""


NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
"""Open flag: fail on a symbolic link rather than follow it (0 where there is none)."""


class DatasetError(ValueError):
    """An episodes.csv that cannot be read back (other columns, a malformed row)."""


def read_episode_rows(path: Path) -> list[dict[str, str]]:
    """The rows of episodes.csv as text cells, the header checked; a torn last line (a
    write cut off by a crash) is left out. A file of an older layout (before some
    columns of :mod:`riskenv.episodes.columns` existed) reads too, its missing cells empty.
    :class:`DatasetError` names a file of other columns or a malformed row, with its
    line."""
    with open(path, "rb") as f:
        data = f.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise DatasetError(
            f"{path}:{line}: not UTF-8 text (byte {data[err.start]:#04x} at offset "
            f"{err.start}); the harness writes UTF-8: the file was changed by something else"
        ) from None
    reader = csv.DictReader(io.StringIO(text[: text.rfind("\n") + 1]))
    try:
        return _checked_rows(path, reader)
    except csv.Error as err:
        raise DatasetError(f"{path}:{reader.line_num}: malformed CSV: {err}") from None


def _checked_rows(path: Path, reader: csv.DictReader) -> list[dict[str, str]]:
    """The rows of ``reader`` (of ``path``), each checked (:func:`parse_record`)."""
    if reader.fieldnames is None:
        return []
    if tuple(reader.fieldnames) not in EPISODE_LAYOUTS:
        raise DatasetError(
            f"{path} has the columns {', '.join(reader.fieldnames)}; "
            f"expected {', '.join(EPISODE_COLUMNS)}"
        )
    missing = dict.fromkeys(c for c in EPISODE_COLUMNS if c not in reader.fieldnames)
    rows = []
    for row in reader:
        try:
            parse_record(row)
        except (ValueError, TypeError) as err:
            raise DatasetError(f"{path}:{reader.line_num}: malformed row: {err}") from None
        except KeyError as err:
            raise DatasetError(f"{path}:{reader.line_num}: malformed row: no {err}") from None
        rows.append({c: row.get(c, "") for c in EPISODE_COLUMNS} if missing else row)
    return rows


def layout_is_current(path: Path) -> bool:
    """Whether the header of episodes.csv at ``path`` is :data:`EPISODE_COLUMNS`."""
    with open(path, encoding="utf-8", newline="") as f:
        return tuple(next(csv.reader(f), ())) == EPISODE_COLUMNS


def row_key(row: dict[str, str]) -> EpisodeKey:
    """The :data:`EpisodeKey` of a row of episodes.csv."""
    alpha = None if row["alpha"] == "" else float(row["alpha"])
    return (row["policy"], alpha, row["scenario"], int(row["seed"]))


def parse_record(row: dict[str, str]) -> EpisodeRecord:
    """The :class:`EpisodeRecord` of a row of episodes.csv (empty numbers as NaN);
    ``ValueError`` naming a cell that is not what the harness writes: a name that is
    empty, a seed that is not an integer >= 0, an α outside (0, 1), a success other
    than True/False, a number that is not finite (NaN is an empty cell) or negative,
    a count that is not an integer, or a missing count of an episode without error."""
    if None in row or None in row.values():
        raise ValueError(f"{len([k for k in row if k is not None])} cells expected")
    for name in ("policy", "scenario"):
        if not row[name]:
            raise ValueError(f"{name} is empty")
    policy, alpha, scenario, seed = row_key(row)
    if seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {row['seed']!r}")
    if alpha is not None and not 0 < alpha < 1:
        raise ValueError(f"alpha must lie in (0, 1) or be empty, got {row['alpha']!r}")
    if row["success"] not in ("True", "False"):
        raise ValueError(f"success must be True or False, got {row['success']!r}")
    numbers = {c: _cell(row, c) for c in NUMERIC_COLUMNS}
    success = row["success"] == "True"
    record = EpisodeRecord(policy, alpha, scenario, seed, success, **numbers, error=row["error"])
    if (problem := record_problem(record)) is not None:
        raise ValueError(problem)
    return record


def _cell(row: dict[str, str], column: str) -> float:
    """The number in ``row[column]``: empty is NaN, else finite and >= 0 (an integer in
    :data:`COUNT_COLUMNS`)."""
    text = row.get(column, "")  # an older layout lacks some columns
    if text == "":
        return math.nan
    value = float(text)  # "ValueError: could not convert string to float: 'yes'"
    if math.isnan(value):  # the harness writes an undefined number as an empty cell
        raise ValueError(f"{column} must be a finite number >= 0 or empty, got {text!r}")
    if (problem := value_problem(column, value)) is not None:
        raise ValueError(problem.replace(repr(value), repr(text)))
    return value


def read_episodes(path: Path) -> list[EpisodeRecord]:
    """The records of episodes.csv, one per episode key (the last row of each)."""
    latest = {row_key(row): row for row in read_episode_rows(path)}
    return [parse_record(row) for row in latest.values()]


class EpisodeLog:
    """``episodes.csv``, open for appending one finished episode at a time.

    Each row is one ``os.write`` of a whole line, then ``fsync``, so a run that is
    interrupted (Ctrl-C) or killed leaves the header and whole rows. ``resume=False``
    starts the file anew; ``resume=True`` keeps its rows (:attr:`done` are the keys of
    those without an error: a failed episode is run again) and appends after them.
    """

    def __init__(self, path: Path, resume: bool = False) -> None:
        self.path = path
        if path.is_symlink():
            raise DatasetError(
                f"{path} is a symbolic link; the harness does not write through links in a "
                "results directory: remove it, or use another --out"
            )
        kept = resume and path.exists() and path.stat().st_size > 0
        self.earlier = read_episode_rows(path) if kept else []
        if kept and not layout_is_current(path):  # an older layout: rewritten in this one
            lines = [csv_line(EPISODE_COLUMNS), *(csv_line(r.values()) for r in self.earlier)]
            atomic_write(path, lambda f: f.write("".join(lines)))
        elif kept:
            with open(os.open(path, os.O_RDWR | NOFOLLOW), "rb+") as f:  # drop a torn last line
                data = f.read()
                f.truncate(data.rfind(b"\n") + 1)
        else:
            atomic_write(path, lambda f: f.write(csv_line(EPISODE_COLUMNS)))
        self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | NOFOLLOW)  # never through a link

    @property
    def done(self) -> set[EpisodeKey]:
        """Keys of the episodes already in the file that finished without an error."""
        return {row_key(row) for row in self.earlier if not row["error"]}

    def add(self, outcome: EpisodeOutcome) -> None:
        """Write the trajectory of ``outcome`` (if any) beside the file, then its row,
        so that every row of the file has its .npz."""
        if outcome.trajectory is not None:
            write_trajectory(self.path.parent, outcome)
        self.append(outcome.record)

    def append(self, record: EpisodeRecord) -> None:
        """Add ``record`` as one whole line, on disk before this returns."""
        data = record_line(record, self.path.parent).encode("utf-8")
        written = os.write(self._fd, data)
        while written < len(data):  # a regular file takes it whole; just in case
            written += os.write(self._fd, data[written:])
        os.fsync(self._fd)

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def finish(
        self, order: Sequence[EpisodeKey] | Callable[[EpisodeKey], int | None]
    ) -> list[EpisodeRecord]:
        """Close, then rewrite the file atomically with one row per key (the last),
        keys of ``order`` first and in that order, others after in file order; returns
        the records of the rows, in the new order. ``order`` may be a function giving
        a key's place (``None``: not in the grid), so a huge grid is never listed."""
        self.close()
        latest: dict[EpisodeKey, dict[str, str]] = {}
        for row in read_episode_rows(self.path):
            latest.pop(key := row_key(row), None)
            latest[key] = row
        if callable(order):
            place = order
        else:
            ranks = {key: i for i, key in enumerate(order)}
            place = ranks.get
        last = float("inf")
        rows = sorted(latest.values(), key=lambda r: (p if (p := place(row_key(r))) is not None
                                                      else last))  # fmt: skip
        lines = [csv_line(EPISODE_COLUMNS), *(csv_line(r.values()) for r in rows)]
        atomic_write(self.path, lambda f: f.write("".join(lines)))
        return [parse_record(row) for row in rows]
