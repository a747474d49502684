"""Scenario fields replaced by bad values, and presets that must build."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import riskenv

from .common import Case, api_case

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
