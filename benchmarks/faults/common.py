"""What every class of the fault battery shares: a case, its outcome, and the
two checks (a CLI run, an API call)."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from riskenv.evaluate import cli

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["--max-steps", "3", "--quiet"]
CLEAR = (ValueError, TypeError)


@dataclass
class Case:
    """One input: its class, a name, what to do, and what must come of it."""

    kind: str
    name: str
    action: Callable[[Path], Any]
    expect: str = "error"  # or "ok"
    mentions: str = ""


@dataclass
class Outcome:
    passed: bool
    detail: str


# ----------------------------------------------------------------------- the checks


def cli_case(argv: list[str], expect: str = "error", mentions: str = "", code: int | None = None):
    """A case running the CLI with ``argv`` (``{tmp}`` is the case's directory)."""

    def action(tmp: Path) -> Outcome:
        args = [a.replace("{tmp}", str(tmp)) for a in argv]
        err, out = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                returned = cli.main(args)
        except SystemExit as exit_:
            returned = exit_.code
        except BaseException as exc:  # a traceback on the command line
            return Outcome(False, f"traceback: {type(exc).__name__}: {exc}")
        text = err.getvalue()
        if expect == "ok":
            want = (0,) if code is None else (code,)
            ok = returned in want
            return Outcome(ok, f"exit {returned}: {text.strip()[-200:]}")
        ok = returned == (code or 2) and text.strip() != "" and mentions.lower() in text.lower()
        return Outcome(
            ok, f"exit {returned}: {text.strip().splitlines()[-1] if text.strip() else ''}"
        )

    return action


def api_case(call: Callable[[Path], Any], expect: str = "error", mentions: str = ""):
    """A case calling ``call(tmp)``; an error must be a clear one naming ``mentions``."""

    def action(tmp: Path) -> Outcome:
        try:
            with (
                contextlib.redirect_stderr(io.StringIO()),
                contextlib.redirect_stdout(io.StringIO()),
            ):
                call(tmp)
        except CLEAR as err:
            if expect == "ok":
                return Outcome(False, f"raised {type(err).__name__}: {err}")
            message = str(err)
            ok = bool(message) and mentions.lower() in message.lower()
            return Outcome(ok, f"{type(err).__name__}: {message[:200]}")
        except BaseException as err:
            return Outcome(False, f"unclear {type(err).__name__}: {err}")
        if expect == "ok":
            return Outcome(True, "ran")
        return Outcome(False, "accepted silently")

    return action


def episodes_dir(tmp: Path) -> Path:
    """A results directory of two short random episodes in ``tmp/o``."""
    out = tmp / "o"
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["--policy", "random", "--episodes", "2", "--out", str(out), *SHORT]) == 0
    return out
