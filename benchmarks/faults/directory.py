"""Corrupt or conflicting results directories on ``--resume``."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

from .common import SHORT, Case, Outcome, cli_case, episodes_dir


def directory_cases() -> list[Case]:
    def corrupt(name: str, text: str, mentions: str) -> Callable[[Path], Outcome]:
        def action(tmp: Path) -> Outcome:
            out = episodes_dir(tmp)
            (out / name).write_text(text)
            return cli_case(["--policy", "random", "--out", str(out), "--resume", "--episodes", "2",
                             *SHORT], mentions=mentions)(tmp)  # fmt: skip

        return action

    cases = [
        Case(
            "directory",
            "scenarios.json not json",
            corrupt("scenarios.json", "{x", "scenarios.json"),
        ),
        Case(
            "directory", "scenarios.json a list", corrupt("scenarios.json", "[1]", "scenarios.json")
        ),
        Case(
            "directory", "policies.json not json", corrupt("policies.json", "nope", "policies.json")
        ),
        Case(
            "directory",
            "policies.json wrong shape",
            corrupt("policies.json", '{"random": 3}', "policies.json"),
        ),
    ]

    def other(argv: list[str], mentions: str) -> Callable[[Path], Outcome]:
        def action(tmp: Path) -> Outcome:
            out = episodes_dir(tmp)
            return cli_case([*argv, "--out", str(out), "--resume", "--quiet"], mentions=mentions)(
                tmp
            )

        return action

    cases += [
        Case("directory", "resume other max-steps: rows of their own", _other_steps, "ok"),
        Case("directory", "no flag over episodes", _plain_again),
        Case("directory", "episodes.csv a directory", _csv_is_dir),
        Case(
            "directory",
            "resume ok",
            other(["--policy", "random", "--max-steps", "3", "--episodes", "3"], ""),
            "ok",
        ),
    ]
    cases[-1].action = _resume_ok
    return cases


def _other_steps(tmp: Path) -> Outcome:
    out = episodes_dir(tmp)
    argv = ["--policy", "random", "--out", str(out), "--resume", "--max-steps", "4", "--quiet"]
    result = cli_case(argv, "ok")(tmp)
    with open(out / "episodes.csv", newline="") as f:
        names = sorted({r["scenario"] for r in csv.DictReader(f)})
    ok = result.passed and names == ["paper-3r2o[max_steps=3]", "paper-3r2o[max_steps=4]"]
    return Outcome(ok, f"{result.detail} scenarios {names}")


def _plain_again(tmp: Path) -> Outcome:
    out = episodes_dir(tmp)
    return cli_case(["--policy", "random", "--out", str(out), *SHORT], mentions="--resume")(tmp)


def _csv_is_dir(tmp: Path) -> Outcome:
    (tmp / "o" / "episodes.csv").mkdir(parents=True)
    return cli_case(["--policy", "random", "--out", str(tmp / "o"), "--resume", *SHORT],
                    mentions="episodes.csv")(tmp)  # fmt: skip


def _resume_ok(tmp: Path) -> Outcome:
    out = episodes_dir(tmp)
    result = cli_case(
        ["--policy", "random", "--out", str(out), "--resume", "--episodes", "3", *SHORT], "ok"
    )(tmp)
    with open(out / "episodes.csv", newline="") as f:
        seeds = [r["seed"] for r in csv.DictReader(f)]
    return Outcome(result.passed and seeds == ["7", "8", "9"], f"{result.detail} seeds {seeds}")
