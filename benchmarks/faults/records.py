# ruff: noqa: E501 (a table of cases, one per line)
"""Issue 20, class 3: what a misbehaving policy gives must be written so that the
directory reads back (the run, --resume and report), and the error must name the
policy, not the file."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from riskenv import report
from riskenv.results.dataset import read_episodes

from .common import Case, Outcome
from .helpers import FAST, evaluate, quietly


def _readable(policy: str, options: list[str], mentions: str) -> Callable[[Path], Outcome]:
    """The run fails its episode (exit 1) naming ``mentions``; the directory then reads,
    resumes and reports."""

    def action(tmp: Path) -> Outcome:
        out = str(tmp / "o")
        argv = ["--policy", policy, *options, "--out", out, *FAST]
        code, err = evaluate(*argv)
        try:
            records = read_episodes(Path(out) / "episodes.csv")
        except ValueError as exc:
            return Outcome(False, f"unreadable after the run: {exc}"[:200])
        error = records[0].error if records else ""
        again, err2 = evaluate(*argv, "--resume")
        shown, err3 = quietly(lambda: report.main([out]))
        ok = (code == 1 and again == 1 and shown == 0 and mentions in error
              and "Traceback" not in err + err2 + err3 and len(error) <= 2000)  # fmt: skip
        return Outcome(ok, f"exit {code}/{again}/{shown}: {error[:160]}")

    return action


def _side_file(tmp: Path) -> Outcome:
    """A long error is cut in the CSV and kept whole in errors/."""
    out = tmp / "o"
    code, _ = evaluate("--policy", "fault_policies:LongError", "--out", str(out), *FAST)
    files = list((out / "errors").glob("*.txt"))
    whole = files[0].read_text() if files else ""
    ok = code == 1 and len(files) == 1 and len(whole) > 200_000
    return Outcome(ok, f"exit {code}, {len(files)} side files of {len(whole)} characters")


def records_cases() -> list[Case]:
    named = "policy 'fault_policies:BadStatistics': "
    recorded = named + "its statistics() cannot be recorded: "
    stats = [
        ("fractional", recorded + "solver_failures must be a whole count"),
        ("negative", recorded + "solver_failures must be a finite number >= 0"),
        ("missing", recorded + "solver_failures is empty"),
        ("negative-time", named + "statistics() gave a solve time of -0.5 s"),
        ("nan-time", named + "statistics() gave a solve time of nan s"),
        ("infinite", recorded + "safety_interventions must be a finite number"),
    ]
    cases = [
        Case("records", "error past the CSV field limit",
             _readable("fault_policies:LongError", [], "[cut: "), "ok"),
        Case("records", "error of 3000 characters",
             _readable("fault_policies:LongError", ["--option", "length=3000"], "[cut: "), "ok"),
        Case("records", "long error kept whole beside", _side_file, "ok"),
    ]  # fmt: skip
    for kind, mentions in stats:
        cases.append(Case("records", f"statistics() {kind}", _readable(
            "fault_policies:BadStatistics", ["--option", f"kind={kind}"], mentions), "ok"))  # fmt: skip
    return cases
