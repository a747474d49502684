"""Evaluation results: the paper's table, and the files of ``--out DIR``, written atomically.

Files (every one but the growing episodes.csv written to a temporary file in the same
directory, then renamed into place with ``os.replace``, so a reader never sees half a
file):

``results.json``
    ``{"rows": [...], "meta": {...}}``. ``rows`` holds one record per (policy, α,
    scenario) with exactly the keys :data:`~riskenv.episodes.records.ROW_KEYS`: ``policy``
    (the name given), ``alpha`` (``null`` for a policy that takes no α), ``scenario``
    (its name, with its overrides: ``paper-3r2o[sigma_meas=0.5]``), ``episodes`` (how
    many the row holds), ``success_rate`` (0–1), then the mean over episodes of each
    column of the metric spec, :data:`riskenv.episodes.columns.COLUMNS` (``time_to_finish_s``,
    ``min_d_rr_m``, ``min_d_ro_m``, ``mean_solve_ms``, ``p95_solve_ms``, ``mpc_solves``,
    ``collisions`` and by kind ``collisions_robot``, ``collisions_obstacle``,
    ``collisions_wall``, ``solver_failures``, ``safety_interventions``,
    ``path_length_m``); with more than one episode each of these has a ``<key>_ci95``
    companion (Student-t 95% half-width). Means ignore NaN (see
    :func:`riskenv.episodes.records.mean_ci95`); a value that is undefined is written as
    ``null``. ``meta`` (:func:`run_meta`) holds the command line, the versions, the
    grid (``policies`` and their ``options``, ``alphas``, ``scenarios`` with their
    fields, ``seeds``; see :meth:`riskenv.sweep.Sweep.describe`), the run's settings
    (``overrides``, ``workers``, ``backend``, ``address``), the number of
    ``resumed_episodes`` skipped and the ``failed_episodes``.
``summary.csv``
    The rows of results.json as a table: the columns :data:`SUMMARY_COLUMNS`
    (:data:`~riskenv.episodes.records.ROW_KEYS`, then every ``<number>_ci95``); empty cells
    where a value is undefined (a CI of one episode, a mean of none).
``episodes.csv``
    One row per episode, the fields of :class:`~riskenv.episodes.records.EpisodeRecord`
    (:data:`EPISODE_COLUMNS`): ``policy`` (the row name, see :mod:`riskenv.sweep`),
    ``alpha`` (empty for a policy without α), ``scenario``, ``seed``, ``success``
    (``True``/``False``), the columns of :data:`riskenv.episodes.columns.COLUMNS` and ``error``
    (empty unless the episode raised or its worker died). Undefined numbers are empty
    cells. A file written before a column existed (its layout, ``since``) still reads
    and resumes: the column is empty in its old rows. The harness appends
    each episode as it finishes (:class:`riskenv.results.dataset.EpisodeLog`, one whole line
    each), so the file
    of an interrupted run holds the episodes that finished; when the run ends, the file
    is rewritten in grid order, one row per (policy, α, scenario, seed), the last.
``trajectories/<policy>_a<alpha>_<scenario>_s<seed>-<hash>.npz``
    The ground truth of each episode: ``time (T+1,)``, ``robots (T+1, n, 2)``,
    ``obstacles (T+1, m, 2)``, ``goals (n, 2)``, ``arrival_time (n,)``, ``collisions
    (k, 4)`` (time, robot, kind 0 robot / 1 obstacle / 2 wall, other; see
    :meth:`riskenv.sim.metrics.EpisodeRecorder.trajectory`) and ``discs
    (k, 3)``, the centre and radius of each disc the policy offered at the start (m).
    ``<alpha>`` is ``none`` for a policy without α; names are slugs
    (:func:`slug`: a name with characters other than letters, digits, ``.``, ``_`` and
    ``-``, or longer than 48, is cut and gets ``~`` and a hash of itself), and
    ``<hash>`` is a hash of the whole episode key, so no two episodes share a file.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import platform
import re
import tempfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import fields, replace
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import IO, Any

import numpy as np

from riskenv.episodes.columns import LAYOUT_VERSION, keys_of_layout
from riskenv.episodes.records import (
    ERROR_LIMIT,
    NUMERIC_COLUMNS,
    ROW_KEYS,
    EpisodeOutcome,
    EpisodeRecord,
    record_problem,
)
from riskenv.sim.overlays import Circle

VERSIONED = ("riskenv", "numpy", "scipy", "pettingzoo", "gymnasium", "pymunk", "filterpy")
"""The packages whose versions results.json records."""
FAILURE_KEYS = ("policy", "alpha", "scenario", "seed", "error")

EPISODE_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(EpisodeRecord))
"""The columns of episodes.csv."""
EPISODE_LAYOUTS: tuple[tuple[str, ...], ...] = tuple(
    (*EPISODE_COLUMNS[:5], *keys_of_layout(version), "error")
    for version in range(1, LAYOUT_VERSION + 1)
)
"""The headers of episodes.csv that read back: this one, and those written before a
column was added (:attr:`riskenv.episodes.columns.Column.since`)."""
SUMMARY_COLUMNS: tuple[str, ...] = (*ROW_KEYS, *(f"{c}_ci95" for c in NUMERIC_COLUMNS))
"""The columns of summary.csv."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write: Callable[[IO[Any]], None], mode: str = "w") -> Path:
    """Call ``write`` on a temporary file next to ``path``, then rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    newline = {"newline": ""} if "b" not in mode else {}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with open(fd, mode, **newline) as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def to_json(value: Any) -> Any:
    """``value`` with NaN/inf as ``None``, tuples as lists, numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` as strict JSON (NaN as ``null``), atomically."""
    text = json.dumps(to_json(payload), indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda f: f.write(text))


def csv_line(cells: Iterable[Any]) -> str:
    """One CSV line (quoted as needed, ending in a newline); NaN and ``None`` empty."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow("" if to_json(c) is None else c for c in cells)
    return buffer.getvalue()


def write_csv(path: Path, records: Sequence[EpisodeRecord]) -> Path:
    """episodes.csv: one row per episode record (:func:`record_line`); atomically."""
    lines = [csv_line(EPISODE_COLUMNS), *(record_line(r, path.parent) for r in records)]
    return atomic_write(path, lambda f: f.write("".join(lines)))


ERRORS_DIR = "errors"
"""In a results directory: the whole text of each error too long for episodes.csv."""


def record_line(record: EpisodeRecord, directory: Path) -> str:
    """The episodes.csv line of ``record``, checked first so that the file always reads
    back: a record that is not sound (:func:`~riskenv.episodes.records.record_problem`)
    is written as a failed episode naming the problem and its policy; an error longer
    than :data:`~riskenv.episodes.records.ERROR_LIMIT` is cut, and written whole to
    ``directory/errors/<episode_stem>.txt``, which the cut text names."""
    error = " ".join(record.error.encode("utf-8", "backslashreplace").decode().split())
    record = replace(record, error=error) if error != record.error else record
    problem = record_problem(record)
    if problem is not None:
        blank = {c: math.nan for c in NUMERIC_COLUMNS}
        error = f"InvalidRecord: policy {record.policy!r} gave a record that cannot be kept: "
        error += problem
        record = replace(record, success=False, error=error, **blank)
    if len(record.error) > ERROR_LIMIT:
        side = directory / ERRORS_DIR / f"{episode_stem(record)}.txt"
        atomic_write(side, lambda f: f.write(record.error + "\n"))
        note = f" … [cut: {len(record.error)} characters in all, see {ERRORS_DIR}/{side.name}]"
        record = replace(record, error=record.error[: ERROR_LIMIT - len(note)] + note)
    return csv_line(record.as_dict().values())


def write_summary(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """summary.csv: one line per row, the columns :data:`SUMMARY_COLUMNS`; atomically."""
    lines = [
        csv_line(SUMMARY_COLUMNS),
        *(csv_line(r.get(c) for c in SUMMARY_COLUMNS) for r in rows),
    ]
    return atomic_write(path, lambda f: f.write("".join(lines)))


def write_trajectory(out: Path, outcome: EpisodeOutcome) -> Path:
    """``out/trajectories/<episode_stem>.npz`` of ``outcome`` (:func:`trajectory_arrays`)."""
    path = out / "trajectories" / f"{episode_stem(outcome.record)}.npz"
    return write_npz(path, trajectory_arrays(outcome))


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """``np.savez`` to a temporary file, renamed into place."""
    return atomic_write(path, lambda f: np.savez(f, **arrays), mode="wb")


def episode_stem(record: EpisodeRecord) -> str:
    """``<policy>_a<alpha>_<scenario>_s<seed>-<hash>``, safe as a file name and unique
    per episode: each name is :func:`slug`-ged, and ``<hash>`` is 8 hex digits of the
    SHA-256 of the whole key (policy, α, scenario, seed), so rows whose names differ
    only in characters a slug drops (``run-α``, ``run-β``) never share a file. At most
    about 150 characters."""
    alpha = "none" if record.alpha is None else repr(float(record.alpha))
    key = repr((record.policy, record.alpha, record.scenario, record.seed))
    digest = hashlib.sha256(key.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{slug(record.policy)}_a{alpha[:24]}_{slug(record.scenario)}_s{record.seed}-{digest}"


SLUG_LENGTH = 48
"""The longest :func:`slug`."""


def slug(text: str) -> str:
    """``text`` as part of a file name: unchanged if it is at most :data:`SLUG_LENGTH`
    letters, digits, ``.``, ``_`` and ``-`` (and does not start with ``.``); else those
    characters with each other one as ``-``, cut to 39, then ``~`` and 8 hex digits of
    the SHA-256 of ``text``, so two texts never share a slug (bar a hash collision)."""
    safe = re.sub(r"[^A-Za-z0-9._-]", "-", text)
    if safe == text and len(text) <= SLUG_LENGTH and not text.startswith("."):
        return text
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{safe[: SLUG_LENGTH - 9]}~{digest}"


def trajectory_arrays(outcome: EpisodeOutcome) -> dict[str, np.ndarray]:
    """The episode's trajectory plus ``discs (k, 3)``: x, y, radius of its start circles."""
    discs = [(*s.centre, s.radius) for s in outcome.start_overlays if isinstance(s, Circle)]
    return {
        **(outcome.trajectory or {}),
        "discs": np.asarray(discs, dtype=float).reshape(-1, 3),
    }


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def machine_meta(**extra: Any) -> dict[str, Any]:
    """The machine and library versions a benchmark ran on, then ``extra``."""
    return {
        "python": platform.python_version(),
        **{n: _version(n) for n in ("numpy", "scipy", "numba", "pymunk")},
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        **extra,
    }


def run_meta(
    command: str, settings: dict[str, Any], records: Sequence[EpisodeRecord]
) -> dict[str, Any]:
    """results.json's ``meta``: the ``command``, time and versions, then ``settings``
    (the grid and the run's options), then the failed episodes of ``records``."""
    return {
        "schema": 1,
        "command": command,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": {"python": platform.python_version(), **{n: _version(n) for n in VERSIONED}},
        "platform": platform.platform(),
        **settings,
        "failed_episodes": [
            {k: v for k, v in r.as_dict().items() if k in FAILURE_KEYS} for r in records if r.error
        ],
    }
