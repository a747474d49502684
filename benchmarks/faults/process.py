"""Process faults in real subprocesses: signals during a hang (also on Ray), timeouts,
a held lock, workers from stdin, an unreachable Ray."""

# ruff: noqa: E501 (a table of cases, one per line)
from __future__ import annotations

import csv
import importlib.util
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from .common import ROOT, SHORT, Case, Outcome

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), str(ROOT)])}


def _harness(*argv: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "riskenv.evaluate", *argv], cwd=ROOT, env=ENV,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip


def _signal(p: subprocess.Popen, sig: int) -> tuple[str, float, float] | None:
    """Send ``sig`` to the run ``p`` and wait up to 30 s: (its stderr, when the signal
    went, how long it took to exit), or ``None`` (killed) if it did not exit."""
    sent = time.monotonic()
    p.send_signal(sig)
    try:
        _, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        return None
    return err, sent, time.monotonic() - sent


def _signal_case(sig: int, workers: str, code: int) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        out = tmp / "o"
        p = _harness("--policy", "random", "fault_policies:Hangs", "--seed", "0", "--episodes", "2",
                     "--workers", workers, "--out", str(out), "--episode-timeout", "0", *SHORT)  # fmt: skip
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not _rows_at_least(out, 2):
            time.sleep(0.1)
        time.sleep(1.0)
        signalled = _signal(p, sig)
        if signalled is None:
            return Outcome(False, "hung after the signal")
        err, _, took = signalled
        ok = (
            p.returncode == code and took < 10 and "Traceback" not in err and _rows_at_least(out, 2)
        )
        return Outcome(ok, f"exit {p.returncode} after {took:.1f} s")

    return action


def _rows_at_least(out: Path, n: int) -> bool:
    path = out / "episodes.csv"
    return path.exists() and len(path.read_text().splitlines()) > n


def _timeout_case(policy: str, workers: str) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        p = _harness("--policy", f"fault_policies:{policy}", "--seed", "0", "--episodes", "2",
                     "--workers", workers, "--episode-timeout", "2", "--out", str(tmp / "o"), *SHORT)  # fmt: skip
        try:
            _, err = p.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            p.kill()
            return Outcome(False, "hung")
        with open(tmp / "o" / "episodes.csv", newline="") as f:
            errors = [r["error"][:14] for r in csv.DictReader(f)]
        ok = p.returncode == 1 and errors == ["EpisodeTimeout", ""] and "Traceback" not in err
        return Outcome(ok, f"exit {p.returncode} {errors}")

    return action


def _lock_case(tmp: Path) -> Outcome:
    out = tmp / "o"
    first = _harness("--policy", "fault_policies:Hangs", "--seed", "0", "--out", str(out),
                     "--episode-timeout", "0", *SHORT)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (
            (out / ".lock").exists() and (out / ".lock").read_text()
        ):
            time.sleep(0.1)
        second = _harness("--policy", "random", "--out", str(out), "--resume", *SHORT)
        _, err = second.communicate(timeout=60)
        ok = second.returncode == 2 and f"PID {first.pid}" in err
        return Outcome(ok, f"exit {second.returncode}: {err.strip().splitlines()[-1]}")
    finally:
        first.kill()
        first.wait()


def _stdin_case(tmp: Path) -> Outcome:
    code = ("from riskenv.evaluate import run\nr = run(policies=['random'], episodes=3, workers=2, "
            "overrides={'max_steps': 3})\nprint('errors', [e.error for e in r.episodes])\n")  # fmt: skip
    done = subprocess.run([sys.executable, "-"], input=code, text=True, capture_output=True,
                          cwd=tmp, env=ENV, timeout=120, check=False)  # fmt: skip
    ok = done.returncode == 0 and "errors ['', '', '']" in done.stdout
    return Outcome(ok, f"exit {done.returncode} {done.stdout.strip()[-80:]}")


RAY_SWEEP = """seeds = [0]
[[policy]]
name = "fault_policies:Hangs"
options = {{log = "{log}"}}
[[scenario]]
name = "paper-3r2o"
overrides = {{max_steps = 3}}
"""


def _ray_signal_case(sig: int, code: int) -> Callable[[Path], Outcome]:
    """The harness on a local Ray while its episode hangs, then ``sig``: exit ``code``
    within 10 s (SIGKILL: -9), and none of the run's processes left 15 s later."""

    def action(tmp: Path) -> Outcome:
        if importlib.util.find_spec("ray") is None:
            return Outcome(False, "ray is not installed")
        from riskenv.backends.reaper import descendants, start_time

        log, sweep = tmp / "pids", tmp / "hang.toml"
        sweep.write_text(RAY_SWEEP.format(log=log))
        p = _harness("--backend", "ray", "--workers", "1", "--sweep", str(sweep), "--out",
                     str(tmp / "o"), "--episode-timeout", "0", "--quiet")  # fmt: skip
        seen: dict[int, int | None] = {}
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (log.exists() and log.read_text()):
            seen.update({q: start_time(q) for q in descendants(p.pid)})
            time.sleep(0.1)
        seen.update({q: start_time(q) for q in descendants(p.pid)})
        if not log.exists():
            p.kill()
            return Outcome(False, f"the episode never started: {p.communicate()[1][-200:]}")
        signalled = _signal(p, sig)
        if signalled is None:
            return Outcome(False, "hung after the signal")
        err, sent, took = signalled
        left = list(seen)
        while time.monotonic() < sent + 15 and left:
            left = [q for q, s in seen.items() if s is not None and start_time(q) == s]
            time.sleep(0.2)
        ok = p.returncode == code and "Traceback" not in err and not left and len(seen) >= 5
        ok = ok and (sig == signal.SIGKILL or took < 10)
        return Outcome(ok, f"exit {p.returncode} after {took:.1f} s; {len(seen)} processes, "
                           f"{len(left)} left")  # fmt: skip

    return action


def _ray_address_case(tmp: Path) -> Outcome:
    """RAY_ADDRESS naming no cluster: the harness still runs on a Ray of its own."""
    if importlib.util.find_spec("ray") is None:
        return Outcome(False, "ray is not installed")
    p = subprocess.run([sys.executable, "-m", "riskenv.evaluate", "--backend", "ray", "--workers",
                        "1", "--policy", "random", *SHORT], cwd=ROOT, capture_output=True, text=True,
                       env={**ENV, "RAY_ADDRESS": "127.0.0.1:9"}, timeout=120, check=False)  # fmt: skip
    return Outcome(p.returncode == 0 and "Traceback" not in p.stderr, f"exit {p.returncode}")


def process_cases() -> list[Case]:
    return [
        Case("process", "SIGINT hang 1 worker", _signal_case(signal.SIGINT, "1", 130), "ok"),
        Case("process", "SIGINT hang 2 workers", _signal_case(signal.SIGINT, "2", 130), "ok"),
        Case("process", "SIGTERM hang 1 worker", _signal_case(signal.SIGTERM, "1", 143), "ok"),
        Case("process", "SIGTERM hang 2 workers", _signal_case(signal.SIGTERM, "2", 143), "ok"),
        Case("process", "timeout sleep 2 workers", _timeout_case("Hangs", "2"), "ok"),
        Case("process", "timeout spin 1 worker", _timeout_case("Spins", "1"), "ok"),
        Case("process", "timeout sleep 1 worker", _timeout_case("Hangs", "1"), "ok"),
        Case("process", "second writer", _lock_case),
        Case("process", "workers=2 from stdin", _stdin_case, "ok"),
        Case("process", "SIGKILL hang on Ray", _ray_signal_case(signal.SIGKILL, -9), "ok"),
        Case("process", "SIGTERM hang on Ray", _ray_signal_case(signal.SIGTERM, 143), "ok"),
        Case("process", "SIGINT hang on Ray", _ray_signal_case(signal.SIGINT, 130), "ok"),
        Case("process", "RAY_ADDRESS of no cluster", _ray_address_case, "ok"),
    ]
