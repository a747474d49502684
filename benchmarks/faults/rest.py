"""Issue 20, class 8: the rest: os._exit in a policy, a BaseException of a policy's own,
an episodes.csv that is not UTF-8, report on a directory it cannot write."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from riskenv import report

from .common import Case, Outcome
from .helpers import FAST, clean, evaluate, quietly, rows


def _episode_fails(policy: str, workers: str, mentions: str) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        out = tmp / "o"
        code, err = evaluate(
            "--policy", policy, "random", "--workers", workers, "--out", str(out), *FAST
        )
        errors = [r["error"] for r in rows(out)]
        result = clean(code, err, 1)
        ok = result.passed and len(errors) == 2 and mentions in errors[0] and errors[1] == ""
        return Outcome(ok, f"{result.detail}; {[e[:80] for e in errors]}")

    return action


def _not_utf8(tmp: Path) -> Outcome:
    out = tmp / "o"
    evaluate("--policy", "random", "--out", str(out), *FAST)
    path = out / "episodes.csv"
    path.write_bytes(path.read_bytes().replace(b"random", b"rand\xffm", 1))
    code, err = evaluate("--policy", "random", "--out", str(out), "--resume", *FAST)
    shown, err2 = quietly(lambda: report.main([str(out)]))
    ok = code == 2 and shown == 2 and "not UTF-8" in err and "not UTF-8" in err2
    return Outcome(ok and "Traceback" not in err + err2, f"exit {code}/{shown}")


def _report_cannot_write(tmp: Path) -> Outcome:
    """summary.csv cannot be written (a directory in its place: what root meets on a
    read-only directory too): the table is printed, exit 1 naming the error."""
    out = tmp / "o"
    evaluate("--policy", "random", "--out", str(out), *FAST)
    (out / "summary.csv").unlink()
    (out / "summary.csv").mkdir()
    shown, err = quietly(lambda: report.main([str(out)]))
    return clean(shown, err, 1) if "cannot write" in err else Outcome(False, err[-200:])


def rest_cases() -> list[Case]:
    return [
        Case(
            "rest",
            "os._exit(0), 1 worker",
            _episode_fails(
                "fault_policies:Exits", "1", "ProcessExit: the policy called os._exit(0)"
            ),
            "ok",
        ),
        Case(
            "rest",
            "os._exit(0), 2 workers",
            _episode_fails("fault_policies:Exits", "2", "WorkerDied"),
            "ok",
        ),
        Case(
            "rest",
            "BaseException subclass, 1 worker",
            _episode_fails("fault_policies:RaisesBase", "1", "Fatal: the policy gave up"),
            "ok",
        ),
        Case(
            "rest",
            "BaseException subclass, 2 workers",
            _episode_fails("fault_policies:RaisesBase", "2", "Fatal: the policy gave up"),
            "ok",
        ),
        Case("rest", "episodes.csv not UTF-8", _not_utf8, "error"),
        Case("rest", "report cannot write summary.csv", _report_cannot_write, "ok"),
    ]
