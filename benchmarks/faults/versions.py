# ruff: noqa: E501 (a table of cases, one per line)
"""Issue 20, class 5: --resume does not mix versions: a row made by other policy code or
another checkpoint (any file an option names) is refused unless --force-resume."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

from .common import Case, Outcome
from .helpers import FAST, evaluate, rows

POLICY = '''
import numpy as np


class Driver:
    """Drives at the goal; {note}"""

    def __init__(self, weights: str = "") -> None:
        self.weights = weights

    def reset(self, env, seed=None):
        self.layout, self.sc = env.observation_layout, env.scenario

    def act(self, observations):
        out = {{}}
        for agent, vector in observations.items():
            seen = self.layout.decode(vector)
            out[agent] = np.clip((seen.goal - seen.position) / self.sc.dt, -self.sc.v_max, self.sc.v_max)
        return out
'''


def _module(tmp: Path, name: str, note: str) -> str:
    (tmp / f"{name}.py").write_text(POLICY.format(note=note))
    if str(tmp) not in sys.path:
        sys.path.insert(0, str(tmp))
    return f"{name}:Driver"


def _changed(what: str, force: bool) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        name = f"versioned_{what}_{force}_{abs(hash(str(tmp))) % 10**8}"
        spec = _module(tmp, name, "first version")
        weights = tmp / "weights.bin"
        weights.write_bytes(b"trained once")
        out = str(tmp / "o")
        argv = ["--policy", spec, "--option", f"weights={weights}", "--out", out, *FAST]
        first, _ = evaluate(*argv)
        if what == "code":
            _module(tmp, name, "second version")
        else:
            weights.write_bytes(b"trained again, in place")
        flag = "--force-resume" if force else "--resume"
        code, err = evaluate(*argv, "--episodes", "2", flag)
        held = len(rows(Path(out)))
        if force:
            ok = first == 0 and code == 0 and held == 2
        else:
            ok = first == 0 and code == 2 and "made by other code or files" in err and held == 1
        return Outcome(
            ok and "Traceback" not in err,
            f"exit {first}/{code}, {held} rows: {err.strip().splitlines()[-1][:160] if err.strip() else ''}",
        )

    return action


def _old_file(tmp: Path) -> Outcome:
    """policies.json of a version before fingerprints: the resume goes on."""
    out = tmp / "o"
    evaluate("--policy", "random", "--out", str(out), *FAST)
    path = out / "policies.json"
    data = json.loads(path.read_text())
    path.write_text(
        json.dumps(
            {k: {kk: vv for kk, vv in v.items() if kk != "fingerprint"} for k, v in data.items()}
        )
    )
    code, _err = evaluate(
        "--policy", "random", "--out", str(out), "--episodes", "2", "--resume", *FAST
    )
    recorded = "fingerprint" in json.loads(path.read_text())["random"]
    return Outcome(
        code == 0 and recorded and len(rows(out)) == 2,
        f"exit {code}, fingerprint recorded {recorded}",
    )


def _unchanged(tmp: Path) -> Outcome:
    out = tmp / "o"
    evaluate("--policy", "random", "--out", str(out), *FAST)
    code, _err = evaluate(
        "--policy", "random", "--out", str(out), "--episodes", "2", "--resume", *FAST
    )
    return Outcome(code == 0 and len(rows(out)) == 2, f"exit {code}")


def version_cases() -> list[Case]:
    return [
        Case("versions", "policy code changed", _changed("code", False), "error"),
        Case("versions", "checkpoint retrained in place", _changed("file", False), "error"),
        Case("versions", "policy code changed, --force-resume", _changed("code", True), "ok"),
        Case("versions", "checkpoint changed, --force-resume", _changed("file", True), "ok"),
        Case("versions", "nothing changed", _unchanged, "ok"),
        Case("versions", "policies.json without fingerprints", _old_file, "ok"),
    ]
