"""``run()`` called with bad (and valid edge-case) arguments."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from riskenv.evaluate import run

from .common import Case, api_case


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
