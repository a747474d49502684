# ruff: noqa: E501 (a table of cases, one per line)
"""Issue 20, class 6: bounded time: calibrate's episode timeout on both backends, a
policy whose constructor blocks, a one-worker policy stuck where Python cannot
interrupt it (SIGINT, SIGTERM), a Ray address that is not Ray, an absurd timeout."""

from __future__ import annotations

import importlib.util
import signal
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

from riskenv import calibrate
from riskenv.evaluate import run

from .common import Case, Outcome, api_case
from .helpers import FAST, calibrate_cli, clean, evaluate, finish, rows, start, wait_for


def _calibrate_timeout(extra: list[str], seconds: str = "3") -> Callable[[Path], Outcome]:
    """The episode of seed 3 hangs: it alone is recorded as EpisodeTimeout (on Ray the
    clock starts at submission, so a worker's start-up counts: a longer limit)."""

    def action(tmp: Path) -> Outcome:
        if "ray" in extra and importlib.util.find_spec("ray") is None:
            return Outcome(False, "ray is not installed")
        p = start("riskenv.calibrate", "--policy", "fault_policies:Predicts", "--alpha", "0.9",
                  "--seed", "3", "--episodes", "2", "--episode-timeout", seconds, "--quiet",
                  "--out", str(tmp / "c"), *extra, FAULT_HANG_SEED="3")  # fmt: skip
        code, err, took = finish(p, 240)
        errors = [r["error"][:14] for r in rows(tmp / "c")]
        result = clean(code, err, 1)
        ok = result.passed and sorted(errors) == ["", "EpisodeTimeout"]
        return Outcome(ok, f"{result.detail}; {errors}; {took:.0f} s")

    return action


def _slow_start(argv: list[str], tool: str = "evaluate") -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        began = time.monotonic()
        run_ = evaluate if tool == "evaluate" else calibrate_cli
        code, err = run_("--policy", "fault_policies:SlowStart", "--episode-timeout", "2", *argv)
        took = time.monotonic() - began
        ok = code == 2 and "took longer than the episode timeout of 2 s" in err and took < 20
        return Outcome(ok, f"exit {code} after {took:.1f} s")

    return action


def _stuck(sig: int, code: int) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        log = tmp / "log"
        p = start("riskenv.evaluate", "--policy", "random", "fault_policies:Stuck", "--option",
                  f"log={log}", "--out", str(tmp / "o"), "--episode-timeout", "0", *FAST)  # fmt: skip
        if not wait_for(lambda: log.exists() and "stuck" in log.read_text(), 120):
            p.kill()
            return Outcome(False, "never got stuck")
        time.sleep(0.5)
        p.send_signal(sig)
        returned, err, took = finish(p, 30)
        result = clean(returned, err, code)
        ok = result.passed and took < 15 and [r["policy"] for r in rows(tmp / "o")] == ["random"]
        return Outcome(ok, f"{result.detail}; {took:.1f} s")

    return action


def _not_ray(tmp: Path) -> Outcome:
    """A TCP server that accepts and stays silent: refused in seconds, not a hang."""
    if importlib.util.find_spec("ray") is None:
        return Outcome(False, "ray is not installed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    held: list[socket.socket] = []
    threading.Thread(target=lambda: held.append(server.accept()[0]), daemon=True).start()
    began = time.monotonic()
    try:
        code, err = evaluate("--backend", "ray", "--address", f"127.0.0.1:{server.getsockname()[1]}",
                             "--policy", "random", *FAST)  # fmt: skip
    finally:
        server.close()
    took = time.monotonic() - began
    ok = code == 2 and "does not answer as a Ray cluster does" in err and took < 30
    return Outcome(ok, f"exit {code} after {took:.1f} s")


def limit_cases() -> list[Case]:
    cases = [
        Case("limits", "calibrate --episode-timeout, 1 worker", _calibrate_timeout([]), "ok"),
        Case(
            "limits",
            "calibrate --episode-timeout, 2 workers",
            _calibrate_timeout(["--workers", "2"]),
            "ok",
        ),
        Case(
            "limits",
            "calibrate --episode-timeout, Ray",
            _calibrate_timeout(["--backend", "ray", "--workers", "1"], "30"),
            "ok",
        ),
        Case("limits", "constructor blocks (evaluate)", _slow_start(FAST), "error"),
        Case(
            "limits",
            "constructor blocks (calibrate)",
            _slow_start(["--episodes", "1", "--quiet"], "calibrate"),
            "error",
        ),
        Case("limits", "stuck in C, 1 worker, SIGINT", _stuck(signal.SIGINT, 130), "ok"),
        Case("limits", "stuck in C, 1 worker, SIGTERM", _stuck(signal.SIGTERM, 143), "ok"),
        Case("limits", "Ray address that is not Ray", _not_ray, "error"),
    ]
    for value in ("1e20", "1e308", "inf"):
        want = "ok" if value == "inf" else "error"
        cases.append(Case("limits", f"--episode-timeout {value}", _timeout_flag(value), want))
        cases.append(
            Case(
                "limits",
                f"calibrate --episode-timeout {value}",
                _timeout_flag(value, "calibrate"),
                want,
            )
        )
    cases += [
        Case(
            "limits",
            "run(episode_timeout=1e20)",
            api_case(lambda t: run(policies=["random"], episode_timeout=1e20), mentions="at most"),
            "error",
        ),
        Case(
            "limits",
            "calibrate.run(episode_timeout=1e20)",
            api_case(
                lambda t: calibrate.run("mpc", episodes=1, episode_timeout=1e20), mentions="at most"
            ),
            "error",
        ),
    ]
    return cases


def _timeout_flag(value: str, tool: str = "evaluate") -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        if tool == "evaluate":
            code, err = evaluate("--policy", "random", "--episode-timeout", value, *FAST)
        else:
            code, err = calibrate_cli("--policy", "fault_policies:Predicts", "--episodes", "1",
                                      "--alpha", "0.9", "--episode-timeout", value, "--quiet")  # fmt: skip
        if value == "inf":
            return clean(code, err, 0)
        return Outcome(code == 2 and "at most" in err and "Traceback" not in err, f"exit {code}")

    return action
