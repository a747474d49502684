# ruff: noqa: E501 (a table of cases, one per line)
"""Issue 20, class 1: calibration scores only what it can measure: non-finite
predictions and invalid covariances are unscored (counted), not covered; one episode
gives no interval; levels that differ past two decimals print apart."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from riskenv import calibrate
from riskenv.calibrate import coverage
from riskenv.scenarios import get

from .common import Case, Outcome

SHORT = get("paper-3r2o").replace(max_steps=20)


def _unscored(kind: str) -> Callable[[Path], Outcome]:
    def action(tmp: Path) -> Outcome:
        result = calibrate.run(
            "fault_policies:Predicts", 0.9, SHORT, seed=3, episodes=2, options={"kind": kind}
        )
        row = result.rows[0]
        ok = row["samples"] == 0 and row["unscored_samples"] > 0 and math.isnan(row["coverage"])
        return Outcome(
            ok,
            f"samples {row['samples']}, unscored {row['unscored_samples']}, coverage {row['coverage']}",
        )

    return action


def _radii(tmp: Path) -> Outcome:
    truth = np.zeros((4, 2))
    means = np.array([[np.nan, 0], [np.inf, 0], [0.1, 0], [0.1, 0]])
    covs = np.array([np.eye(2), np.eye(2), -np.eye(2), np.eye(2)])
    disc, maha = coverage.normalised_radii(truth, means, covs)
    ok = bool(np.isnan(disc[:3]).all() and np.isnan(maha[:3]).all() and np.isclose(disc[3], 0.1))
    return Outcome(ok, f"disc {disc.tolist()}")


def _one_episode(tmp: Path) -> Outcome:
    row = calibrate.run("fault_policies:Predicts", 0.9, SHORT, seed=3, episodes=1).rows[0]
    lo, hi = row["coverage_ci95"]
    ok = math.isnan(lo) and math.isnan(hi) and not math.isnan(row["coverage"])
    return Outcome(ok, f"coverage {row['coverage']:.3f} [{lo}, {hi}]")


def _close_levels(tmp: Path) -> Outcome:
    table = calibrate.run(
        "fault_policies:Predicts", [0.951, 0.952], SHORT, seed=3, episodes=1
    ).table()
    ok = "| 0.951 |" in table and "| 0.952 |" in table
    return Outcome(ok, table.splitlines()[-1][:120])


def calibration_cases() -> list[Case]:
    return [
        Case("calibration", "NaN predictions", _unscored("nan"), "ok"),
        Case("calibration", "infinite predictions", _unscored("inf"), "ok"),
        Case("calibration", "negative variances", _unscored("negative"), "ok"),
        Case("calibration", "radii of unmeasurable samples", _radii, "ok"),
        Case("calibration", "one episode: no interval", _one_episode, "ok"),
        Case("calibration", "α 0.951 and 0.952 print apart", _close_levels, "ok"),
    ]
