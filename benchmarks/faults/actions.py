"""Bad actions passed to ``env.step``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import riskenv

from .common import Case, api_case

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
