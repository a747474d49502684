"""The episode dataset of a results directory, and its summary and figures from the
files alone.

``DIR/episodes.csv`` (columns in :mod:`riskenv.results`) is a dataset: the harness
appends each episode as it finishes (:class:`EpisodeLog`), ``--resume`` reads it back
to skip what is done, and ::

    python -m riskenv.report DIR

prints its table (success rates, means ± 95% CI per policy, α and scenario), writes
``DIR/summary.csv`` and re-draws the figures per scenario, ``tradeoff_<scenario>.png``
(more than one α) and ``comparison_<scenario>.png`` (more than one policy), without
running an episode; on the file of an interrupted run too. The collision thresholds of
a scenario come from ``DIR/results.json`` when the run got as far as writing it, else
from the scenario of that name, else the :class:`~riskenv.scenario.Scenario` defaults.
The trajectory figures need the trajectories in memory: ``--plot`` of the run draws them.

Exit codes: 0; 2 when DIR holds no readable episodes.csv.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock
    fcntl = None  # type: ignore[assignment]

from riskenv import scenarios
from riskenv.episodes import (
    NUMERIC_COLUMNS,
    EpisodeOutcome,
    EpisodeRecord,
    aggregate,
    group_records,
)
from riskenv.results import (
    EPISODE_COLUMNS,
    EPISODE_LAYOUTS,
    atomic_write,
    csv_line,
    format_table,
    to_json,
    write_json,
    write_summary,
    write_trajectory,
)
from riskenv.scenario import Scenario
from riskenv.sweep import Sweep, scenario_fields

EpisodeKey = tuple[str, float | None, str, int]
"""(policy, α, scenario, seed): one episode of a grid, as ``EpisodeRecord.key``."""


class DatasetError(ValueError):
    """An episodes.csv that cannot be read back (other columns, a malformed row)."""


class DirectoryLocked(DatasetError):
    """Another run holds the results directory."""


LOCK_FILE = ".lock"
"""In a results directory: the file a run holds an exclusive ``flock`` on."""
_HELD: dict[str, list[int]] = {}  # realpath -> [fd, depth], for this process's own locks


def check_directory(directory: str | os.PathLike[str], flag: str = "--out") -> Path:
    """``directory``, created if need be and proven writable by writing and removing a
    small file in it (``os.access`` says yes to root on a read-only filesystem);
    ``ValueError`` naming ``flag``, the path and the system's reason otherwise."""
    path = Path(directory)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-probe-")
        try:
            os.write(fd, b"riskenv")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as err:
        raise ValueError(
            f"{flag} {str(directory)!r} cannot be used as a directory: {err.strerror or err}"
        ) from None
    return path


@contextlib.contextmanager
def locked(directory: str | os.PathLike[str]) -> Iterator[None]:
    """Hold ``directory``'s lock (an advisory ``fcntl.flock`` on ``DIR/.lock``, which
    notes the holder's PID) for the block: one run writes a results directory at a
    time. Another holder, in any process, raises :class:`DirectoryLocked` at once,
    naming its PID. Re-entrant in this process; released when the block ends or the
    process dies. Without ``fcntl`` (not POSIX) there is no lock."""
    path = Path(directory)
    key = os.path.realpath(path)
    if key in _HELD or fcntl is None:
        _HELD.setdefault(key, [-1, 0])[1] += 1
        try:
            yield
        finally:
            _HELD[key][1] -= 1
            if _HELD[key][1] == 0 and _HELD[key][0] < 0:
                del _HELD[key]
        return
    fd = _take_lock(path)
    _HELD[key] = [fd, 1]
    try:
        yield
    finally:
        del _HELD[key]
        os.close(fd)  # releases the flock


def _take_lock(path: Path) -> int:
    path.mkdir(parents=True, exist_ok=True)
    fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
        os.close(fd)
        raise DirectoryLocked(
            f"{path} is in use by another run (PID {holder}); wait for it to finish, "
            "or use another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def read_episode_rows(path: Path) -> list[dict[str, str]]:
    """The rows of episodes.csv as text cells, the header checked; a torn last line (a
    write cut off by a crash) is left out. A file of an older layout (before some
    columns of :mod:`riskenv.columns` existed) reads too, its missing cells empty.
    :class:`DatasetError` names a file of other columns or a malformed row, with its
    line."""
    with open(path, encoding="utf-8", newline="") as f:
        text = f.read()
    reader = csv.DictReader(io.StringIO(text[: text.rfind("\n") + 1]))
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
    if not row["error"]:
        missing = [c for c in REQUIRED_COLUMNS if math.isnan(numbers[c])]
        if missing:
            raise ValueError(f"{missing[0]} is empty in an episode without an error")
    if row["success"] == "True" and row["error"]:
        raise ValueError("an episode with an error cannot be a success")
    success = row["success"] == "True"
    return EpisodeRecord(policy, alpha, scenario, seed, success, **numbers, error=row["error"])


COUNT_COLUMNS = ("mpc_solves", "collisions", "solver_failures")
"""Columns of episodes.csv that count, so hold integers."""
REQUIRED_COLUMNS = (*COUNT_COLUMNS, "path_length_m")
"""Columns an episode without an error always fills."""


def _cell(row: dict[str, str], column: str) -> float:
    """The number in ``row[column]``: empty is NaN, else finite and >= 0 (an integer in
    :data:`COUNT_COLUMNS`)."""
    text = row.get(column, "")  # an older layout lacks some columns
    if text == "":
        return math.nan
    value = float(text)  # "ValueError: could not convert string to float: 'yes'"
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{column} must be a finite number >= 0 or empty, got {text!r}")
    if column in COUNT_COLUMNS and value != int(value):
        raise ValueError(f"{column} must be a whole count, got {text!r}")
    return value


def read_episodes(path: Path) -> list[EpisodeRecord]:
    """The records of episodes.csv, one per episode key (the last row of each)."""
    latest = {row_key(row): row for row in read_episode_rows(path)}
    return [parse_record(row) for row in latest.values()]


SCENARIOS_FILE = "scenarios.json"
"""Beside episodes.csv: the definition of every scenario its episodes ran in."""
POLICIES_FILE = "policies.json"
"""Beside episodes.csv: every policy row's policy and resolved options."""


def _earlier(path: Path) -> dict[str, Any]:
    """The JSON object of ``path``; :class:`DatasetError` if it is not one."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise DatasetError(
            f"{path} cannot be read: {err}; remove it to resume without the check, or start "
            "afresh (--overwrite, or another --out)"
        ) from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise DatasetError(f"{path} is not an object of definitions; remove it or start afresh")
    return data


def flat(fields: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``fields`` with nested dicts as dotted keys: ``{"options": {"h": 8}}`` →
    ``{"options.h": 8}``."""
    out: dict[str, Any] = {}
    for key, value in fields.items():
        if isinstance(value, dict) and value:
            out.update(flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def record_definitions(
    path: Path,
    defined: dict[str, Any],
    what: str,
    resume: bool = False,
    ignore: tuple[str, ...] = (),
    shared_keys_only: bool = False,
) -> None:
    """Write ``defined`` ({row name: fields}) to the JSON file ``path``; with ``resume``,
    first refuse (:class:`DatasetError`, naming each differing key, nested ones dotted)
    a ``what`` (``"scenario"``, ``"policy row"``) that the file defines otherwise, since
    its episodes would mix with ones made otherwise. Keys in ``ignore`` may differ; with
    ``shared_keys_only``, so may a key that one side lacks (a field added since). The
    file's other rows are kept. A resumed directory without the file (an older run) is
    taken as it is."""
    now = json.loads(json.dumps(to_json(defined)))  # tuples as lists, as read back
    earlier = _earlier(path) if resume and path.is_file() else {}
    for name in sorted(now.keys() & earlier.keys()):
        old, new = flat(earlier[name]), flat(now[name])
        keys = [k for k in dict.fromkeys([*old, *new]) if k not in ignore]
        if shared_keys_only:
            keys = [k for k in keys if k in old and k in new]
        changed = [k for k in keys if old.get(k) != new.get(k)]
        if changed:
            diff = ", ".join(f"{k}={old.get(k)!r} there, {new.get(k)!r} now" for k in changed)
            raise DatasetError(
                f"{path.parent / 'episodes.csv'} holds episodes of {what} {name!r} with "
                f"other settings ({diff}): resume with the same settings, or start afresh "
                "(--overwrite, or another --out)"
            )
    write_json(path, {**earlier, **now})


def recorded_names(directory: Path, grid: Sweep) -> Sweep:
    """``grid`` with each overridden scenario named as an older run in ``directory``
    named it, so that the directory resumes: before scenarios were named by their
    overrides, ``paper-3r2o`` with ``max_steps=8`` was ``paper-3r2o``. A scenario keeps
    its base name when ``scenarios.json`` records that name with the same settings, or
    (a run older still) when there is no such file and ``episodes.csv`` holds episodes
    of that name."""
    path = directory / SCENARIOS_FILE
    try:
        earlier = json.loads(path.read_text()) if path.is_file() else None
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path} cannot be read: {err}") from None
    if earlier is None:
        log = directory / "episodes.csv"
        rows = read_episode_rows(log) if log.is_file() and log.stat().st_size else []
        held = {row["scenario"] for row in rows}
    named = []
    for sc in grid.scenarios:
        base = sc.name.partition("[")[0]
        if base != sc.name and (earlier is None or sc.name not in earlier):
            now = json.loads(json.dumps(to_json(scenario_fields(sc))))
            if earlier is None:
                same = base in held
            else:
                same = base in earlier and all(
                    earlier[base].get(k) == v for k, v in now.items() if k not in ("name", "seed")
                )
            sc = dataclasses.replace(sc, name=base) if same else sc
        named.append(sc)
    return dataclasses.replace(grid, scenarios=tuple(named))


def record_scenarios(directory: Path, defined: dict[str, Any], resume: bool = False) -> None:
    """``directory/scenarios.json`` of ``defined`` ({name: scenario fields}), checked on
    ``resume`` (:func:`record_definitions`; a scenario's default ``seed`` may differ:
    each episode's seed is in its key)."""
    record_definitions(directory / SCENARIOS_FILE, defined, "scenario", resume, ("seed",), True)


def record_policies(directory: Path, defined: dict[str, Any], resume: bool = False) -> None:
    """``directory/policies.json`` of ``defined`` ({row name: {"policy", "options"}}),
    checked on ``resume`` (:func:`record_definitions`)."""
    record_definitions(directory / POLICIES_FILE, defined, "policy row", resume)


class EpisodeLog:
    """``episodes.csv``, open for appending one finished episode at a time.

    Each row is one ``os.write`` of a whole line, then ``fsync``, so a run that is
    interrupted (Ctrl-C) or killed leaves the header and whole rows. ``resume=False``
    starts the file anew; ``resume=True`` keeps its rows (:attr:`done` are the keys of
    those without an error: a failed episode is run again) and appends after them.
    """

    def __init__(self, path: Path, resume: bool = False) -> None:
        self.path = path
        kept = resume and path.exists() and path.stat().st_size > 0
        self.earlier = read_episode_rows(path) if kept else []
        if kept and not layout_is_current(path):  # an older layout: rewritten in this one
            lines = [csv_line(EPISODE_COLUMNS), *(csv_line(r.values()) for r in self.earlier)]
            atomic_write(path, lambda f: f.write("".join(lines)))
        elif kept:
            with open(path, "rb+") as f:  # drop a torn last line, if any
                data = f.read()
                f.truncate(data.rfind(b"\n") + 1)
        else:
            atomic_write(path, lambda f: f.write(csv_line(EPISODE_COLUMNS)))
        self._fd = os.open(path, os.O_WRONLY | os.O_APPEND)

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
        data = csv_line(record.as_dict().values()).encode("utf-8")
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


# ------------------------------------------------------------------ summary and figures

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
    from riskenv import plots  # matplotlib, only when drawing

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


def main(argv: Sequence[str] | None = None) -> int:
    """Print the summary of DIR, write DIR/summary.csv and the figures; the exit code."""
    parser = argparse.ArgumentParser(
        prog="python -m riskenv.report",
        description="Summarise and re-draw an evaluation directory from its episodes.csv.",
    )
    parser.add_argument("dir", metavar="DIR", help="the --out DIR of python -m riskenv.evaluate")
    args = parser.parse_args(argv)
    path = Path(args.dir) / "episodes.csv"
    try:
        records = read_episodes(path)
    except (OSError, ValueError) as err:
        parser.error(f"cannot read {path}: {err}")
    if not records:
        parser.error(f"{path} holds no episodes yet")
    rows = summarise(records)
    print(format_table(rows), flush=True)
    files = [write_summary(Path(args.dir) / "summary.csv", rows), *draw(args.dir)]
    print_failures(records)
    print(f"wrote {len(files)} files to {args.dir}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
