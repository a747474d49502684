"""Issue 20, class 7: calibration keeps what it ran: each episode's samples streamed to
DIR, a resume to the same calibration.json (also after SIGKILL), exit 130/143 on
signals, a bad --out refused before any episode."""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable
from pathlib import Path

from .common import Case, Outcome
from .helpers import calibrate_cli, clean, finish, rows, start, wait_for

GRID = ["--policy", "fault_policies:Predicts", "--alpha", "0.9", "--scenario", "paper-3r2o",
        "--seed", "3", "--quiet"]  # fmt: skip


def _steps(n: int) -> list[str]:
    return ["--episodes", str(n)]


def _bad_out(tmp: Path) -> Outcome:
    (tmp / "file").write_text("x")
    began = time.monotonic()
    code, err = calibrate_cli(*GRID, *_steps(50), "--out", str(tmp / "file"))
    took = time.monotonic() - began
    ok = code == 2 and "cannot be used as a directory" in err and took < 30
    return Outcome(ok, f"exit {code} after {took:.1f} s")


def _signal(sig: int, code: int) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        out = tmp / "c"
        p = start(
            "riskenv.calibrate",
            *GRID,
            *_steps(4),
            "--out",
            str(out),
            "--episode-timeout",
            "0",
            FAULT_HANG_SEED="5",
        )
        if not wait_for(lambda: len(rows(out)) >= 2, 240):
            p.kill()
            return Outcome(False, "no episode finished")
        p.send_signal(sig)
        returned, err, took = finish(p, 30)
        samples = len(list((out / "samples").glob("*.npz")))
        result = clean(returned, err, code)
        ok = result.passed and took < 15 and samples == len(rows(out)) == 2
        return Outcome(ok, f"{result.detail}; {samples} samples kept, {took:.1f} s")

    return action


def _killed_then_resumed(tmp: Path) -> Outcome:
    """SIGKILL mid-run, --resume: calibration.json's rows as an uninterrupted run's."""
    whole, part = tmp / "whole", tmp / "part"
    code, _ = calibrate_cli(*GRID, *_steps(4), "--out", str(whole))
    p = start("riskenv.calibrate", *GRID, *_steps(4), "--out", str(part), FAULT_HANG_SEED="5")
    if not wait_for(lambda: len(rows(part)) >= 2, 240):
        p.kill()
        return Outcome(False, "no episode finished")
    p.kill()
    p.wait()
    kept = len(rows(part))
    again, _err = calibrate_cli(*GRID, *_steps(4), "--out", str(part), "--resume")
    a = json.loads((whole / "calibration.json").read_text())["rows"]
    b = json.loads((part / "calibration.json").read_text())["rows"]
    ok = code == 0 and again == 0 and a == b and kept == 2
    return Outcome(ok, f"exit {code}/{again}; {kept} kept at the kill; rows equal {a == b}")


def _again_without_resume(tmp: Path) -> Outcome:
    out = tmp / "c"
    calibrate_cli(*GRID, *_steps(1), "--out", str(out))
    code, err = calibrate_cli(*GRID, *_steps(1), "--out", str(out))
    return Outcome(code == 2 and "--resume" in err, f"exit {code}")


def _failures_named(tmp: Path) -> Outcome:
    code, err = calibrate_cli("--policy", "fault_policies:Predicts", "--option", "hang_seed=3",
                              "--episode-timeout", "2", "--seed", "3", "--episodes", "2",
                              "--alpha", "0.9", "--quiet")  # fmt: skip
    ok = code == 1 and "seed 3 failed: EpisodeTimeout" in err and "Traceback" not in err
    return Outcome(ok, f"exit {code}: {err.strip().splitlines()[-2:] if err.strip() else ''}")


def calibrate_run_cases() -> list[Case]:
    return [
        Case("calibrate-run", "a bad --out, before any episode", _bad_out, "error"),
        Case("calibrate-run", "SIGINT mid-run", _signal(signal.SIGINT, 130), "ok"),
        Case("calibrate-run", "SIGTERM mid-run", _signal(signal.SIGTERM, 143), "ok"),
        Case(
            "calibrate-run",
            "SIGKILL, then --resume: the same calibration",
            _killed_then_resumed,
            "ok",
        ),
        Case("calibrate-run", "a second run without --resume", _again_without_resume, "error"),
        Case("calibrate-run", "failed episodes named with their error", _failures_named, "ok"),
    ]
