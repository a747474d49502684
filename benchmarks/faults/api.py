# ruff: noqa: E501 (a table of cases, one per line)
"""Issue 20, class 2: the Python API as careful as the CLI: a results directory is not
replaced without asking, numpy numbers name rows as plain ones, and calibrate.run
checks its arguments as evaluate.run does."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from riskenv import calibrate
from riskenv.evaluate import run

from .common import Case, Outcome, api_case

FAST = {"max_steps": 3}


def _twice(tmp: Path) -> None:
    run(policies=["random"], out=tmp / "o", overrides=FAST)
    run(policies=["random"], out=tmp / "o", overrides=FAST)


def _save_twice(tmp: Path) -> None:
    results = run(policies=["random"], overrides=FAST)
    results.save(tmp / "o")
    results.save(tmp / "o")


def _overwrite(tmp: Path) -> Outcome:
    run(policies=["random"], out=tmp / "o", overrides=FAST)
    again = run(policies=["random"], out=tmp / "o", overrides=FAST, seed=3, overwrite=True)
    seeds = [e.seed for e in again.episodes]
    return Outcome(seeds == [3] and again.rows[0]["episodes"] == 1, f"seeds {seeds}")


def _numpy_override(tmp: Path) -> Outcome:
    first = run(
        policies=["random"], out=tmp / "o", overrides={**FAST, "sigma_meas": np.float64(0.5)}
    )
    again = run(
        policies=["random"], out=tmp / "o", overrides={**FAST, "sigma_meas": 0.5}, resume=True
    )
    names = [r["scenario"] for r in again.rows]
    ok = (
        again.meta["resumed_episodes"] == 1
        and len(names) == 1
        and "np." not in first.rows[0]["scenario"]
    )
    return Outcome(ok, f"rows {names}, resumed {again.meta['resumed_episodes']}")


def _numpy_option(tmp: Path) -> Outcome:
    result = run(policies=["mpc"], options={"horizon": np.int64(6)}, overrides=FAST)
    name = result.rows[0]["policy"]
    return Outcome(name == "mpc[horizon=6]", name)


def _calibrate(**kwargs):
    return lambda tmp: calibrate.run(**{"policies": ["mpc"], "episodes": 1, **kwargs})


def api_surface_cases() -> list[Case]:
    return [
        Case("api", "run(out=DIR) twice", api_case(_twice, mentions="already holds episodes"), "error"),
        Case("api", "Results.save(DIR) twice", api_case(_save_twice, mentions="already holds results"), "error"),
        Case("api", "run(overwrite=True) starts afresh", _overwrite, "ok"),
        Case("api", "run(overwrite=True, resume=True)", api_case(
            lambda t: run(policies=["random"], out=t, overrides=FAST, resume=True, overwrite=True),
            mentions="contradict"), "error"),
        Case("api", "run(overwrite='yes')", api_case(
            lambda t: run(policies=["random"], out=t, overwrite="yes"), mentions="overwrite"), "error"),
        Case("api", "np.float64 override names the row as 0.5", _numpy_override, "ok"),
        Case("api", "np.int64 option names the row as 6", _numpy_option, "ok"),
        Case("api", "calibrate alphas '0'", api_case(_calibrate(alphas="0"), mentions="alphas must be a number or a list"), "error"),
        Case("api", "calibrate alphas ['0.9']", api_case(_calibrate(alphas=["0.9"]), mentions="'0.9' (str)"), "error"),
        Case("api", "calibrate workers -1", api_case(_calibrate(workers=-1), mentions="workers must be an integer >= 1, got -1"), "error"),
        Case("api", "calibrate workers 0", api_case(_calibrate(workers=0), mentions="workers"), "error"),
        Case("api", "calibrate episodes '2'", api_case(_calibrate(episodes="2"), mentions="episodes"), "error"),
        Case("api", "calibrate backend nope", api_case(_calibrate(backend="nope"), mentions="backend"), "error"),
        Case("api", "calibrate options list", api_case(_calibrate(options=[1]), mentions="options"), "error"),
        Case("api", "calibrate timeout -1", api_case(_calibrate(episode_timeout=-1), mentions="episode_timeout"), "error"),
        Case("api", "calibrate resume without out", api_case(_calibrate(resume=True), mentions="out"), "error"),
        Case("api", "calibrate out twice", api_case(_calibrate_twice, mentions="already holds episodes"), "error"),
    ]  # fmt: skip


def _calibrate_twice(tmp: Path) -> None:
    from riskenv.scenarios import get

    short = get("paper-3r2o").replace(max_steps=6)
    for _ in range(2):
        calibrate.run("mpc", 0.9, short, episodes=1, out=tmp / "c")
