"""Bad arguments to ORCA's ``orca_velocities``: the numpy reference and the compiled one."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .common import Case, api_case


def orca_cases() -> list[Case]:
    from baselines import orca, orca_compiled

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
    for prefix, module in (("", orca), ("compiled ", orca_compiled)):
        run = module.orca_velocities
        for name, args, change, mentions in bad:

            def call(tmp: Path, args: tuple = args, change: dict = change, run=run) -> Any:
                return run(*args, **{**kw, **change})

            cases.append(Case("orca", prefix + name, api_case(call, mentions=mentions)))
        ok = api_case(lambda tmp, run=run: run(*two, **kw), "ok")
        cases.append(Case("orca", f"{prefix}ok", ok, "ok"))
    return cases
