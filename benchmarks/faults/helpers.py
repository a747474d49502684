"""What the classes of issue 20 share: the harness and calibration in a subprocess, in
this process with its output captured, and the rows of a results directory."""

from __future__ import annotations

import contextlib
import csv
import io
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from riskenv import calibrate
from riskenv.evaluate import cli

from .common import ROOT, Outcome

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), str(ROOT)])}
FAST = ["--max-steps", "3", "--quiet"]


def quietly(call: Callable[[], Any]) -> tuple[Any, str]:
    """``call()``'s value (an exit code from ``SystemExit`` too) and its stderr; an
    exception other than ``SystemExit`` propagates."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            value = call()
        except SystemExit as stop:
            value = stop.code
    return value, err.getvalue()


def evaluate(*argv: str) -> tuple[Any, str]:
    """The harness's CLI in this process: (exit code, stderr)."""
    return quietly(lambda: cli.main(list(argv)))


def calibrate_cli(*argv: str) -> tuple[Any, str]:
    """The calibration CLI in this process: (exit code, stderr)."""
    return quietly(lambda: calibrate.main(list(argv)))


def start(module: str, *argv: str, cwd: Path = ROOT, **env: str) -> subprocess.Popen[str]:
    """``python -m module argv`` in the background, tests/ importable, ``env`` added."""
    return subprocess.Popen([sys.executable, "-m", module, *argv], cwd=cwd, env={**ENV, **env},
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip


def finish(p: subprocess.Popen[str], timeout: float = 120) -> tuple[int | None, str, float]:
    """(exit code, stderr, seconds) of ``p``; killed (code ``None``) past ``timeout``."""
    began = time.monotonic()
    try:
        _, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        _, err = p.communicate()
        return None, err, time.monotonic() - began
    return p.returncode, err, time.monotonic() - began


def rows(out: Path) -> list[dict[str, str]]:
    """The rows of ``out/episodes.csv`` (none if it is missing)."""
    path = out / "episodes.csv"
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        return list(csv.DictReader(f))


def wait_for(predicate: Callable[[], bool], timeout: float = 90.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return False


def clean(code: Any, err: str, want: int) -> Outcome:
    """Passed when the exit code is ``want`` and stderr holds no traceback."""
    ok = code == want and "Traceback" not in err
    last = err.strip().splitlines()[-1] if err.strip() else ""
    return Outcome(ok, f"exit {code}: {last[:200]}")
