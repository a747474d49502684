"""Corrupt rows and files in a run's ``episodes.csv``, read by ``riskenv-report``."""

from __future__ import annotations

import contextlib
import csv
import io
from pathlib import Path

from riskenv import report

from .common import Case, Outcome, episodes_dir

CSV_BAD: list[tuple[str, str, str]] = [
    ("success", "yes", "success"),
    ("success", "", "success"),
    ("collisions", "-1", "collisions"),
    ("collisions", "1.5", "collisions"),
    ("mpc_solves", "nan", "mpc_solves"),
    ("mpc_solves", "", "mpc_solves"),
    ("mpc_solves", "inf", "mpc_solves"),
    ("path_length_m", "-3", "path_length_m"),
    ("time_to_finish_s", "x", "float"),
    ("seed", "x", "int"),
    ("seed", "-3", "seed"),
    ("seed", "1.5", "int"),
    ("alpha", "2", "alpha"),
    ("alpha", "x", "float"),
    ("policy", "", "policy"),
    ("scenario", "", "scenario"),
    ("min_d_rr_m", "-inf", "min_d_rr_m"),
    ("solver_failures", "1e400", "solver"),
]


def csv_cases() -> list[Case]:
    cases = []
    for column, value, mentions in CSV_BAD:

        def action(
            tmp: Path, column: str = column, value: str = value, mentions: str = mentions
        ) -> Outcome:
            out = episodes_dir(tmp)
            with open(out / "episodes.csv", newline="") as f:
                rows = list(csv.DictReader(f))
            rows[1][column] = value
            with open(out / "episodes.csv", "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)
            return _report(out, "episodes.csv:3: malformed row", mentions)

        cases.append(Case("csv", f"{column}={value!r}", action))
    raw = [("wrong header", "a,b\n1,2\n", "columns"), ("binary", "\x00\xff\x00\n", ""),
           ("empty", "", "no episodes"), ("header only", None, "no episodes")]  # fmt: skip
    for name, text, mentions in raw:

        def action2(tmp: Path, text: str | None = text, mentions: str = mentions) -> Outcome:
            out = episodes_dir(tmp)
            if text is None:
                text = (out / "episodes.csv").read_text().splitlines(keepends=True)[0]
            (out / "episodes.csv").write_text(text, encoding="latin-1")
            return _report(out, "", mentions)

        cases.append(Case("csv", name, action2))
    return cases


def _report(out: Path, where: str, mentions: str) -> Outcome:
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = report.main([str(out)])
    except SystemExit as exit_:
        code = exit_.code
    except BaseException as exc:
        return Outcome(False, f"traceback: {type(exc).__name__}: {exc}")
    text = err.getvalue()
    ok = code == 2 and where in text and mentions.lower() in text.lower()
    return Outcome(ok, f"exit {code}: {text.strip().splitlines()[-1] if text.strip() else ''}")
