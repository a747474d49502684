# ruff: noqa: E501 (a table of cases, one per line)
"""Issue 20, class 4: one writer per results directory, also between the threads of one
process; the directory's own entries are never written through a symbolic link; a lost
scenarios.json does not hand old episodes to new settings."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path

from riskenv.evaluate import run
from riskenv.results.lock import locked
from riskenv.scenarios import get

from .common import Case, Outcome, api_case
from .helpers import FAST, evaluate, rows

STEPS = {"max_steps": 3}


def _threads(tmp: Path) -> Outcome:
    """Two threads into one DIR: one is refused (DirectoryLocked), the other's rows whole."""
    errors: list[str] = []

    def go(seed: int) -> None:
        try:
            run(
                policies=["random"],
                episodes=3,
                seed=seed,
                out=tmp / "o",
                overrides=STEPS,
                overwrite=True,
            )
        except Exception as err:
            errors.append(f"{type(err).__name__}: {err}")

    threads = [threading.Thread(target=go, args=(s,)) for s in (0, 10)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seeds = sorted({r["seed"] for r in rows(tmp / "o")})
    ok = (
        len(errors) == 1
        and errors[0].startswith("DirectoryLocked")
        and seeds in (["0", "1", "2"], ["10", "11", "12"])
    )
    return Outcome(ok, f"{errors} seeds {seeds}")


def _reentrant(tmp: Path) -> Outcome:
    with locked(tmp / "o"), locked(tmp / "o"):
        result = run(policies=["random"], out=tmp / "o", overrides=STEPS)
    return Outcome(result.rows[0]["episodes"] == 1, "ran under its own thread's lock")


def _link(entry: str, argv: list[str], directory: bool = False) -> Callable[[Path], Outcome]:
    """``DIR/entry`` a link to a file outside: refused (exit 2), the file untouched."""

    def action(tmp: Path) -> Outcome:
        victim = tmp / "victim"
        if directory:
            victim.mkdir()
            (victim / "keep.txt").write_text("precious")
        else:
            victim.write_text("precious")
        out = tmp / "o"
        out.mkdir()
        os.symlink(victim, out / entry)
        code, err = evaluate("--policy", "random", "--out", str(out), *argv, *FAST)
        kept = (victim / "keep.txt" if directory else victim).read_text() == "precious"
        extra = [] if not directory else [p.name for p in victim.iterdir() if p.name != "keep.txt"]
        ok = code == 2 and "symbolic link" in err and kept and not extra
        return Outcome(
            ok,
            f"exit {code}, target kept {kept}, written into it {extra}: {err.strip().splitlines()[-1][:150] if err.strip() else ''}",
        )

    return action


def _lost_definitions(tmp: Path) -> None:
    mine = get("paper-3r2o").replace(name="mine", max_steps=3)
    run(policies=["random"], scenario=mine, out=tmp / "o")
    (tmp / "o" / "scenarios.json").unlink()
    run(policies=["random"], scenario=mine.replace(max_steps=4), out=tmp / "o", resume=True)


def _lost_after_kill(tmp: Path) -> None:
    run(policies=["random"], out=tmp / "o", overrides=STEPS)
    for name in ("results.json", "summary.csv", "scenarios.json"):  # as a killed run leaves it
        (tmp / "o" / name).unlink()
    run(policies=["random"], episodes=2, out=tmp / "o", overrides={"max_steps": 4}, resume=True)


def lock_cases() -> list[Case]:
    return [
        Case("lock", "two threads, one DIR", _threads, "ok"),
        Case("lock", "re-entrant in its own thread", _reentrant, "ok"),
        Case("lock", ".lock a link", _link(".lock", []), "error"),
        Case(
            "lock",
            "episodes.csv a link (--overwrite)",
            _link("episodes.csv", ["--overwrite"]),
            "error",
        ),
        Case("lock", "results.json a link", _link("results.json", []), "error"),
        Case("lock", "summary.csv a link", _link("summary.csv", []), "error"),
        Case("lock", "scenarios.json a link", _link("scenarios.json", []), "error"),
        Case("lock", "policies.json a link", _link("policies.json", []), "error"),
        Case("lock", "trajectories a link", _link("trajectories", [], directory=True), "error"),
        Case(
            "lock",
            "scenarios.json lost, other settings",
            api_case(_lost_definitions, mentions="results.json records"),
            "error",
        ),
        Case(
            "lock",
            "scenarios.json lost by an interrupted run",
            api_case(_lost_after_kill, mentions="scenarios.json is missing"),
            "error",
        ),
    ]
