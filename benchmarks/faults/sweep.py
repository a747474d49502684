"""Sweep files: each a valid sweep with one thing broken, plus raw garbage."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .common import Case, Outcome, cli_case

SWEEP_OK = """alphas = [0.9]
seeds = [1]
[[policy]]
name = "random"
[[scenario]]
name = "paper-3r2o"
overrides = {max_steps = 3}
"""
SWEEP_BAD = [
    ("alphas = [0.9]", "alphas = [1.5]"),
    ("alphas = [0.9]", "alphas = []"),
    ("alphas = [0.9]", 'alphas = ["0.9"]'),
    ("alphas = [0.9]", "alphas = 0.9"),
    ("alphas = [0.9]", "alphas = [true]"),
    ("alphas = [0.9]", "alphas = [nan]"),
    ("seeds = [1]", "seeds = []"),
    ("seeds = [1]", "seeds = [-1]"),
    ("seeds = [1]", "seeds = [1.5]"),
    ("seeds = [1]", "seeds = [1, 1]"),
    ("seeds = [1]", "seeds = {start = 1}"),
    ("seeds = [1]", "seeds = {start = -1, count = 2}"),
    ("seeds = [1]", "seeds = {start = 1, count = 0}"),
    ("seeds = [1]", 'seeds = "1"'),
    ("seeds = [1]", ""),
    ("seeds = [1]", "seeds = {start = 1, count = 2, x = 1}"),
    ('name = "random"', 'name = "nope"'),
    ('name = "random"', 'name = ""'),
    ('name = "random"', "name = 3"),
    ('name = "random"', 'name = "os:getcwd"'),
    ('name = "random"', 'name = "random"\noptions = {x = 1}'),
    ('name = "random"', 'name = "mpc"\noptions = {horizon = -1}'),
    ('name = "random"', 'name = "mpc"\noptions = {horizon = "8"}'),
    ('name = "random"', 'name = "mpc"\noptions = {alpha = 0.9}'),
    ('name = "random"', 'name = "random"\noptions = 3'),
    ('name = "random"', 'name = "random"\nlabel = ""'),
    ('name = "random"', 'name = "random"\nextra = 1'),
    ('name = "paper-3r2o"', 'name = "nope"'),
    ('name = "paper-3r2o"', 'name = ""'),
    ("overrides = {max_steps = 3}", "overrides = {max_steps = 0}"),
    ("overrides = {max_steps = 3}", "overrides = {v_max = 1e9}"),
    ("overrides = {max_steps = 3}", "overrides = {sigma_meas = 1e300}"),
    ("overrides = {max_steps = 3}", "overrides = {nope = 1}"),
    ("overrides = {max_steps = 3}", 'overrides = {name = "x"}'),
    ("overrides = {max_steps = 3}", "overrides = {n_robots = 100}"),
    ("overrides = {max_steps = 3}", 'overrides = {dt = "0.2"}'),
    ("overrides = {max_steps = 3}", "overrides = {workspace = [1]}"),
    ("overrides = {max_steps = 3}", "overrides = 3"),
    ("[[policy]]", "[policy]"),
    ("[[scenario]]\n", ""),
    ("alphas = [0.9]", "alphas = [0.9"),
    ("alphas = [0.9]", "alphas = [0.9]\nfoo = 1"),
]


def sweep_cases() -> list[Case]:
    cases = []
    for old, new in SWEEP_BAD:
        text = SWEEP_OK.replace(old, new, 1)

        def action(tmp: Path, text: str = text) -> Outcome:
            (tmp / "s.toml").write_text(text)
            return cli_case(["--sweep", "{tmp}/s.toml", "--quiet"], mentions="s.toml")(tmp)

        cases.append(Case("sweep", f"{old!r} -> {new!r}", action))
    cases.append(Case("sweep", "binary file", _raw_sweep(b"\xff\xfe\x00garbage")))
    cases.append(Case("sweep", "empty file", _raw_sweep(b"")))
    cases.append(Case("sweep", "ok", lambda tmp: _ok_sweep(tmp), "ok"))
    return cases


def _raw_sweep(data: bytes) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        (tmp / "s.toml").write_bytes(data)
        return cli_case(["--sweep", "{tmp}/s.toml", "--quiet"], mentions="s.toml")(tmp)

    return action


def _ok_sweep(tmp: Path) -> Outcome:
    (tmp / "s.toml").write_text(SWEEP_OK)
    return cli_case(["--sweep", "{tmp}/s.toml", "--quiet"], "ok")(tmp)
