"""A battery of bad inputs and faults against the harness, the env and the APIs.

    python benchmarks/fault_battery.py [--only CLASS ...] [--list]

Each case is a bad input (or a valid edge case) of one class: CLI flags, sweep files,
``run()`` arguments, Scenario fields, actions, ORCA maths, corrupt files in a results
directory, and process faults (a held lock, a hang, signals, also on Ray, where no
process of the run may outlive it, an unreachable Ray). A case passes when the outcome
is the expected one:

* ``error``: a clear error: the CLI exits 2 (or 1 for a fault during the run) with a
  message on stderr, or the API raises ``ValueError``/``TypeError`` (``PlacementError``
  and ``SweepError`` are ``ValueError``\\ s) whose message names what it should
  (``mentions``), and no traceback, no other exception type, no hang;
* ``ok``: a correct run (exit 0, or 1 where an episode is meant to fail, with the
  files it should write).

Prints one line per failing case, a table per class and the pass rate; writes
``benchmarks/results/fault_battery.json``. CLI cases run ``riskenv.cli.main``
in this process (an exception escaping it is a traceback); process faults run real
subprocesses.
"""

# ruff: noqa: E501 (a table of cases, one per line)
from __future__ import annotations

import argparse
import contextlib
import csv
import importlib.util
import io
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "tests"), str(ROOT)]

import riskenv  # noqa: E402
from riskenv import cli, report  # noqa: E402
from riskenv.evaluate import run  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "fault_battery.json"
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


# --------------------------------------------------------------------------- classes


BAD_NUMBERS = ["0", "-1", "nan", "inf", "-inf", "", "x", "1e309", "0x10", "1,5", " "]


def cli_cases() -> list[Case]:
    cases = []
    flags = {
        "--alpha": (
            ["0", "1", "-0.5", "1.5", "nan", "inf", "", "x", "1e309", "0.9.9", " "],
            "alpha",
        ),
        "--episodes": (["0", "-1", "1.5", "", "x", "1e3", " ", "nan"], "episodes"),
        "--seed": (["-1", "1.5", "", "x", "nan", " "], "seed"),
        "--workers": (["0", "-1", "1.5", "", "x"], "workers"),
        "--max-steps": (["0", "-1", "1.5", "", "x", "10000000", "99999999999"], "max-steps"),
        "--episode-timeout": (["-1", "", "x", "nan", "-inf"], "episode-timeout"),
        "--scenario": (
            [
                "",
                " ",
                "nope",
                "random-0r0o",
                "circle-0",
                "paper-3r2o ",
                "PAPER-3R2O",
                "random-3r",
                "circle-x",
                "circle-100000",
            ],
            "",
        ),
        "--policy": (
            [
                "",
                " ",
                "nope",
                "os:getcwd",
                "os:path",
                "x.y:Z",
                ":",
                "a:",
                ":b",
                "riskenv.scenario:Scenario",
                "math:pi",
                "fault_policies:not_a_policy",
                "os:system",
                "builtins:print",
                "riskenv:nothing",
            ],
            "",
        ),
        "--backend": (["x", "", "Local", "ray2"], "backend"),
        "--render": (["x", "", "rgb_array"], "render"),
    }
    for flag, (values, mentions) in flags.items():
        for value in values:
            argv = [flag, value, *SHORT]
            cases.append(Case("cli", f"{flag} {value!r}", cli_case(argv, mentions=mentions)))
    combos = [
        (["--resume"], "--out"),
        (["--plot"], "--out"),
        (["--overwrite"], "--out"),
        (["--out", "{tmp}/o", "--resume", "--overwrite"], "contradict"),
        (["--address", "h:1"], "ray"),
        (["--render", "human", "--workers", "2"], "workers"),
        (["--video", "{tmp}/v.mp4", "--workers", "2"], "workers"),
        (["--video", "{tmp}/v.mp4", "--render", "human"], ""),
        (["--video", ""], "--video"),
        (["--out", ""], "--out"),
        (["--out", " "], "--out"),
        (["--out", "/proc/riskenv"], "cannot be used"),
        (["--out", "/dev/null"], "--out"),
        (["--out", "{tmp}/file"], "--out"),
        (["--sweep", ""], "--sweep"),
        (["--sweep", "{tmp}/none.toml"], "cannot read"),
        (["--sweep", "{tmp}", "--quiet"], "cannot read"),
        (["--checkpoint", "{tmp}/none", "--policy", "ppo"], "checkpoint"),
        (["--checkpoint", "", "--policy", "ppo"], "--checkpoint"),
        (["--checkpoint", "{tmp}", "--policy", "random"], "checkpoint"),
        (["--backend", "ray", "--address", "127.0.0.1:9"], "cannot reach"),
        (["--backend", "ray", "--address", "nohost"], "host:port"),
        (["--backend", "ray", "--address", "h:1", "--workers", "2"], "address"),
        (["--address", ""], "--address"),
        (["--policy", "random", "--alpha"], "alpha"),
        (["--policy"], "policy"),
        (["--episodes"], "episodes"),
        (["--unknown"], "unrecognized"),
        (["extra"], "unrecognized"),
        (["--sweep", "{tmp}/s.toml", "--policy", "random"], "leave out"),
    ]
    for argv, mentions in combos:
        action = cli_case([*argv, *SHORT], mentions=mentions)
        cases.append(Case("cli", " ".join(argv), _with_files(action)))
    good = [
        ["--policy", "random"],
        ["--policy", "random", "--alpha", "0.000001", "0.999999"],
        ["--policy", "rvo", "--scenario", "circle-3"],
        ["--policy", "random", "--scenario", "random-1r0o"],
        ["--policy", "random", "--seed", "0"],
        ["--policy", "random", "--seed", str(2**62)],
        ["--policy", "random", "--max-steps", "1"],
        ["--policy", "random", "--episode-timeout", "0"],
        ["--policy", "random", "--workers", "2", "--episodes", "3"],
        ["--policy", "random", "--out", "{tmp}/o ü ß"],
        ["--policy", "random", "--out", "{tmp}/o", "--plot"],
        ["--policy", "random", "mpc", "--alpha", "0.9", "0.9"],
        ["--policy", "random", "--scenario", "circle-1"],
        ["--policy", "random", "--scenario", "random-1000r1000o", "--max-steps", "1"],
    ]
    for argv in good:
        cases.append(Case("cli", "ok " + " ".join(argv), cli_case([*argv, *SHORT], "ok"), "ok"))
    return cases


def _with_files(action: Callable[[Path], Outcome]) -> Callable[[Path], Outcome]:
    def prepared(tmp: Path) -> Outcome:
        (tmp / "file").write_text("x")
        (tmp / "s.toml").write_text(
            'seeds=[1]\n[[policy]]\nname="random"\n[[scenario]]\nname="paper-3r2o"\n'
        )
        return action(tmp)

    return prepared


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


def api_cases() -> list[Case]:
    fast = {"max_steps": 3}
    bad: list[tuple[str, dict[str, Any], str]] = [
        ("alphas str", {"alphas": "0.9"}, "0.9"),
        ("alphas empty", {"alphas": []}, "alpha"),
        ("alphas bool", {"alphas": [True]}, "alpha"),
        ("alphas nan", {"alphas": [math.nan]}, "alpha"),
        ("alphas 1", {"alphas": 1}, "alpha"),
        ("alphas None", {"alphas": None}, "alphas"),
        ("alphas dict", {"alphas": {0.9: 1}}, "alphas"),
        ("alphas nested", {"alphas": [[0.9]]}, "alpha"),
        ("policies int", {"policies": [1]}, "policies"),
        ("policies empty", {"policies": []}, "policy"),
        ("policies ''", {"policies": ""}, "policy"),
        ("policies None", {"policies": None}, "policies"),
        ("policies os:getcwd", {"policies": ["os:getcwd"]}, "not a policy"),
        ("policies factory str", {"policies": ["fault_policies:not_a_policy"]}, "not a policy"),
        ("scenario int", {"scenario": 3}, "scenario"),
        ("scenario ''", {"scenario": ""}, "scenario"),
        ("scenario nope", {"scenario": "nope"}, "nope"),
        ("episodes 0", {"episodes": 0}, "episodes"),
        ("episodes 1.5", {"episodes": 1.5}, "episodes"),
        ("episodes '3'", {"episodes": "3"}, "episodes"),
        ("episodes True", {"episodes": True}, "episodes"),
        ("seed -1", {"seed": -1}, "seed"),
        ("seed 1.0", {"seed": 1.0}, "seed"),
        ("seed '1'", {"seed": "1"}, "seed"),
        ("options list", {"options": [1]}, "options"),
        ("options alpha", {"options": {"alpha": 0.9}}, "alpha"),
        ("options unknown", {"options": {"nope": 1}}, "nope"),
        ("overrides list", {"overrides": [1]}, "overrides"),
        ("overrides unknown", {"overrides": {"nope": 1}}, "nope"),
        ("overrides v_max 1e9", {"overrides": {"v_max": 1e9}}, "v_max"),
        ("overrides sigma 1e300", {"overrides": {"sigma_meas": 1e300}}, "sigma_meas"),
        ("overrides name ''", {"overrides": {"name": ""}}, "name"),
        ("workers 0", {"workers": 0}, "workers"),
        ("workers '2'", {"workers": "2"}, "workers"),
        ("workers 1.5", {"workers": 1.5}, "workers"),
        ("out ''", {"out": ""}, "out"),
        ("out int", {"out": 3}, "out"),
        ("plot without out", {"plot": True}, "out"),
        ("plot 'yes'", {"plot": "yes"}, "plot"),
        ("resume without out", {"resume": True}, "out"),
        ("resume 1", {"resume": 1}, "resume"),
        ("progress 'no'", {"progress": "no"}, "progress"),
        ("render x", {"render": "x"}, "render"),
        ("video and workers", {"video": "v.mp4", "workers": 2}, "workers"),
        ("backend x", {"backend": "x"}, "backend"),
        ("backend int", {"backend": 1}, "backend"),
        ("address local", {"address": "h:1"}, "ray"),
        ("address int", {"address": 5}, "address"),
        (
            "sweep and policies",
            {"sweep": "examples/sweep.toml", "policies": ["random"]},
            "leave out",
        ),
        ("sweep and alphas", {"sweep": "examples/sweep.toml", "alphas": [0.9]}, "leave out"),
        ("sweep int", {"sweep": 3}, "sweep"),
        ("sweep missing", {"sweep": "nope.toml"}, "nope.toml"),
        ("timeout -1", {"episode_timeout": -1}, "episode_timeout"),
        ("timeout str", {"episode_timeout": "5"}, "episode_timeout"),
        ("timeout nan", {"episode_timeout": math.nan}, "episode_timeout"),
        ("main policy with workers", {"policies": ["__main__:X"], "workers": 2}, ""),
    ]
    cases = []
    for name, kwargs, mentions in bad:

        def call(tmp: Path, kwargs: dict[str, Any] = kwargs) -> Any:
            args = {"policies": ["random"], "overrides": fast, **kwargs}
            if "sweep" in kwargs:
                args.pop("overrides")
                if args.get("policies") == ["random"] and "policies" not in kwargs:
                    args.pop("policies")
            if "out" in kwargs and kwargs["out"] not in ("", 3):
                args["out"] = tmp / str(kwargs["out"])
            return run(**args)

        cases.append(Case("run()", name, api_case(call, mentions=mentions)))
    good = [
        ("one alpha as float", {"alphas": 0.9}),
        ("policy as str", {"policies": "random"}),
        ("timeout None", {"episode_timeout": None}),
        ("Path out", {"out": "o"}),
        ("tuple alphas", {"alphas": (0.5, 0.6)}),
        ("numpy alpha", {"alphas": [np.float32(0.5)]}),
    ]
    for name, kwargs in good:

        def call(tmp: Path, kwargs: dict[str, Any] = kwargs) -> Any:
            args = {"policies": ["random"], "overrides": fast, **kwargs}
            if "out" in kwargs:
                args["out"] = tmp / "o"
            return run(**args)

        cases.append(Case("run()", "ok " + name, api_case(call, "ok"), "ok"))
    return cases


SCENARIO_BAD: dict[str, list[Any]] = {
    "name": ["", 3, None, "x" * 300, "a\nb"],
    "n_robots": [0, -1, 1.5, True, "3", 10**6, None],
    "n_obstacles": [-1, 1.5, "2", 10**6],
    "workspace": [
        (0, 10),
        (-1, 10),
        (10,),
        (10, 10, 10),
        "10x10",
        (math.inf, 10),
        (1e9, 1e9),
        (math.nan, 1),
    ],
    "robot_radius": [0, -0.25, math.nan, math.inf, "0.25", 1e9, True],
    "obstacle_radius": [0, -1, math.nan, 1e9],
    "v_max": [0, -1, math.nan, math.inf, 1e9, 1e300, "1"],
    "dt": [0, -0.2, math.nan, 1e-9, 1e6],
    "obstacle_speed": [(0.5, 0.2), (-1, 0.2), (0.2,), (0.2, 0.9), (0, math.inf)],
    "obstacle_velocity_noise": [-1, math.nan, 1e300],
    "obstacle_max_speed": [-1, math.nan, 1e300],
    "sigma_meas": [-1, math.nan, math.inf, 1e300, "0.25"],
    "goal_tolerance": [0, -1, math.nan, 1e300],
    "max_steps": [0, -1, 1.5, 10**12],
    "physics_substeps": [0, 1, 2, 10**9],
    "seed": [-1, 1.5, 2**70, "7"],
    "placement": [None, 3, "lanes"],
}


def scenario_cases() -> list[Case]:
    cases = []
    for field, values in SCENARIO_BAD.items():
        for value in values:

            def call(tmp: Path, field: str = field, value: Any = value) -> Any:
                return riskenv.scenarios.get("paper-3r2o").replace(**{field: value})

            cases.append(
                Case("scenario", f"{field}={value!r}"[:60], api_case(call, mentions=field))
            )
    for name in ("paper-3r2o", "circle-2", "random-1r0o", "random-20r20o", "crossing"):

        def ok(tmp: Path, name: str = name) -> Any:
            env = riskenv.parallel_env(name)
            obs, _ = env.reset(seed=1)
            assert all(np.all(np.isfinite(o)) for o in obs.values())

        cases.append(Case("scenario", f"ok {name}", api_case(ok, "ok"), "ok"))
    return cases


ACTIONS: list[tuple[str, Any, str]] = [
    ("bool", np.array([True, False]), "robot_0"),
    ("bool list", [True, False], "robot_0"),
    ("complex", np.array([1 + 1j, 0]), "robot_0"),
    ("complex list", [1j, 0], "robot_0"),
    ("str list", ["0.5", "0.5"], "robot_0"),
    ("str", "0.5", "robot_0"),
    ("datetime", [__import__("datetime").datetime(2020, 1, 1), 0.0], "robot_0"),
    ("datetime64", np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"), "robot_0"),
    ("object", np.array([0.1, None], dtype=object), "robot_0"),
    ("None", None, "robot_0"),
    ("nan", [math.nan, 0], "robot_0"),
    ("inf", [math.inf, 0], "robot_0"),
    ("shape 3", [0.1, 0.2, 0.3], "robot_0"),
    ("shape 2x2", [[0, 0], [0, 0]], "robot_0"),
    ("scalar", 0.5, "robot_0"),
    ("dict", {"x": 1}, "robot_0"),
    ("empty", [], "robot_0"),
    ("bytes", b"ab", "robot_0"),
    ("Decimal", [__import__("decimal").Decimal(1), 0], "robot_0"),
]


def action_cases() -> list[Case]:
    cases = []
    for name, value, mentions in ACTIONS:

        def call(tmp: Path, value: Any = value) -> Any:
            env = riskenv.parallel_env("paper-3r2o")
            env.reset(seed=1)
            actions = {a: np.zeros(2) for a in env.agents}
            actions["robot_0"] = value
            env.step(actions)

        cases.append(Case("actions", name, api_case(call, mentions=mentions)))
    for name, actions in (("not a dict", [0, 0]), ("unknown agent", {"robot_9": [0, 0]}),
                          ("missing agent", {"robot_0": [0, 0]})):  # fmt: skip

        def call2(tmp: Path, actions: Any = actions) -> Any:
            env = riskenv.parallel_env("paper-3r2o")
            env.reset(seed=1)
            env.step(actions)

        cases.append(Case("actions", name, api_case(call2, mentions="action")))

    def fine(tmp: Path) -> Any:
        env = riskenv.parallel_env("paper-3r2o")
        env.reset(seed=1)
        env.step({a: np.array([0.5, 0], dtype=np.float32) for a in env.agents})
        env.step({a: [np.int64(1), 0] for a in env.agents})

    cases.append(Case("actions", "ok float32/int64", api_case(fine, "ok"), "ok"))
    return cases


def orca_cases() -> list[Case]:
    from baselines.orca import orca_velocities

    kw = dict(
        radius=0.25, max_speed=1.0, neighbor_dist=3.0, max_neighbors=5, time_horizon=2.0, dt=0.2
    )
    two = ([[0, 0], [1, 0]], [[0, 0], [0, 0]], [[1, 0], [-1, 0]])
    bad: list[tuple[str, tuple, dict[str, Any], str]] = [
        ("radius -1", two, {"radius": -1}, "radius"),
        ("radius nan", two, {"radius": math.nan}, "radius"),
        ("dt 0", two, {"dt": 0}, "dt"),
        ("dt -1", two, {"dt": -1}, "dt"),
        ("tau 0", two, {"time_horizon": 0}, "time_horizon"),
        ("max_speed -1", two, {"max_speed": -1}, "max_speed"),
        ("neighbors 1.5", two, {"max_neighbors": 1.5}, "max_neighbors"),
        ("neighbors -1", two, {"max_neighbors": -1}, "max_neighbors"),
        ("neighbor_dist nan", two, {"neighbor_dist": math.nan}, "neighbor_dist"),
        ("empty", ([], [], []), {}, "positions"),
        ("shape", ([[0, 0, 0]], [[0, 0]], [[0, 0]]), {}, "positions"),
        ("mismatch", ([[0, 0]], [[0, 0], [1, 1]], [[0, 0]]), {}, "velocities"),
        ("nan position", ([[math.nan, 0]], [[0, 0]], [[0, 0]]), {}, "positions"),
        ("inf preferred", ([[0, 0]], [[0, 0]], [[math.inf, 0]]), {}, "preferred"),
        ("str", ([["a", "b"]], [[0, 0]], [[0, 0]]), {}, "positions"),
    ]
    cases = []
    for name, args, change, mentions in bad:

        def call(tmp: Path, args: tuple = args, change: dict = change) -> Any:
            return orca_velocities(*args, **{**kw, **change})

        cases.append(Case("orca", name, api_case(call, mentions=mentions)))
    cases.append(Case("orca", "ok", api_case(lambda tmp: orca_velocities(*two, **kw), "ok"), "ok"))
    return cases


CSV_BAD: list[tuple[str, str, str]] = [
    ("success", "yes", "success"),
    ("success", "", "success"),
    ("collisions", "-1", "collisions"),
    ("collisions", "1.5", "collisions"),
    ("mpc_solves", "nan", "mpc_solves"),
    ("mpc_solves", "", "mpc_solves"),
    ("mpc_solves", "inf", "mpc_solves"),
    ("path_length_m", "-3", "path_length_m"),
    ("time_to_finish_s", "x", "float"),
    ("seed", "x", "int"),
    ("seed", "-3", "seed"),
    ("seed", "1.5", "int"),
    ("alpha", "2", "alpha"),
    ("alpha", "x", "float"),
    ("policy", "", "policy"),
    ("scenario", "", "scenario"),
    ("min_d_rr_m", "-inf", "min_d_rr_m"),
    ("solver_failures", "1e400", "solver"),
]


def csv_cases() -> list[Case]:
    cases = []
    for column, value, mentions in CSV_BAD:

        def action(
            tmp: Path, column: str = column, value: str = value, mentions: str = mentions
        ) -> Outcome:
            out = _episodes_dir(tmp)
            with open(out / "episodes.csv", newline="") as f:
                rows = list(csv.DictReader(f))
            rows[1][column] = value
            with open(out / "episodes.csv", "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)
            return _report(out, "episodes.csv:3: malformed row", mentions)

        cases.append(Case("csv", f"{column}={value!r}", action))
    raw = [("wrong header", "a,b\n1,2\n", "columns"), ("binary", "\x00\xff\x00\n", ""),
           ("empty", "", "no episodes"), ("header only", None, "no episodes")]  # fmt: skip
    for name, text, mentions in raw:

        def action2(tmp: Path, text: str | None = text, mentions: str = mentions) -> Outcome:
            out = _episodes_dir(tmp)
            if text is None:
                text = (out / "episodes.csv").read_text().splitlines(keepends=True)[0]
            (out / "episodes.csv").write_text(text, encoding="latin-1")
            return _report(out, "", mentions)

        cases.append(Case("csv", name, action2))
    return cases


def _episodes_dir(tmp: Path) -> Path:
    out = tmp / "o"
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["--policy", "random", "--episodes", "2", "--out", str(out), *SHORT]) == 0
    return out


def _report(out: Path, where: str, mentions: str) -> Outcome:
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = report.main([str(out)])
    except SystemExit as exit_:
        code = exit_.code
    except BaseException as exc:
        return Outcome(False, f"traceback: {type(exc).__name__}: {exc}")
    text = err.getvalue()
    ok = code == 2 and where in text and mentions.lower() in text.lower()
    return Outcome(ok, f"exit {code}: {text.strip().splitlines()[-1] if text.strip() else ''}")


def directory_cases() -> list[Case]:
    def corrupt(name: str, text: str, mentions: str) -> Callable[[Path], Outcome]:
        def action(tmp: Path) -> Outcome:
            out = _episodes_dir(tmp)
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
            out = _episodes_dir(tmp)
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
    out = _episodes_dir(tmp)
    argv = ["--policy", "random", "--out", str(out), "--resume", "--max-steps", "4", "--quiet"]
    result = cli_case(argv, "ok")(tmp)
    with open(out / "episodes.csv", newline="") as f:
        names = sorted({r["scenario"] for r in csv.DictReader(f)})
    ok = result.passed and names == ["paper-3r2o[max_steps=3]", "paper-3r2o[max_steps=4]"]
    return Outcome(ok, f"{result.detail} scenarios {names}")


def _plain_again(tmp: Path) -> Outcome:
    out = _episodes_dir(tmp)
    return cli_case(["--policy", "random", "--out", str(out), *SHORT], mentions="--resume")(tmp)


def _csv_is_dir(tmp: Path) -> Outcome:
    (tmp / "o" / "episodes.csv").mkdir(parents=True)
    return cli_case(["--policy", "random", "--out", str(tmp / "o"), "--resume", *SHORT],
                    mentions="episodes.csv")(tmp)  # fmt: skip


def _resume_ok(tmp: Path) -> Outcome:
    out = _episodes_dir(tmp)
    result = cli_case(
        ["--policy", "random", "--out", str(out), "--resume", "--episodes", "3", *SHORT], "ok"
    )(tmp)
    with open(out / "episodes.csv", newline="") as f:
        seeds = [r["seed"] for r in csv.DictReader(f)]
    return Outcome(result.passed and seeds == ["7", "8", "9"], f"{result.detail} seeds {seeds}")


# --------------------------------------------------------------------------- processes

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
        from riskenv.reaper import descendants, start_time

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


CLASSES = {
    "cli": cli_cases, "sweep": sweep_cases, "run()": api_cases, "scenario": scenario_cases,
    "actions": action_cases, "orca": orca_cases, "csv": csv_cases, "directory": directory_cases,
    "process": process_cases,
}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the battery; 0 if at least 98% pass."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", nargs="+", choices=list(CLASSES), help="run these classes only")
    p.add_argument("--list", action="store_true", help="list the cases and stop")
    args = p.parse_args(argv)
    os.chdir(ROOT)
    cases = [c for k, make in CLASSES.items() if not args.only or k in args.only for c in make()]
    if args.list:
        for c in cases:
            print(f"{c.kind}\t{c.expect}\t{c.name}")
        return 0
    tally: dict[str, list[int]] = {}
    failures, results = [], []
    for case in cases:
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            outcome = case.action(Path(tmp))
            seconds = time.perf_counter() - started
        tally.setdefault(case.kind, [0, 0])[0] += outcome.passed
        tally[case.kind][1] += 1
        results.append(
            {
                "class": case.kind,
                "case": case.name,
                "expect": case.expect,
                "passed": outcome.passed,
                "detail": outcome.detail,
                "s": round(seconds, 2),
            }
        )
        if not outcome.passed:
            failures.append(case)
            print(f"FAIL [{case.kind}] {case.name}: {outcome.detail}", flush=True)
    print("\n| class | cases | passed |\n| --- | --- | --- |")
    for kind, (ok, total) in tally.items():
        print(f"| {kind} | {total} | {ok} |")
    passed = sum(r["passed"] for r in results)
    rate = passed / len(results)
    print(f"\n{passed} of {len(results)} passed: {100 * rate:.1f}% (target >= 98%)")
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(
        json.dumps({"passed": passed, "cases": len(results), "results": results}, indent=1)
    )
    return 0 if rate >= 0.98 else 1


if __name__ == "__main__":
    sys.exit(main())
