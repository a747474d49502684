"""Print one markdown table from evaluation directories: per policy and scene, success
with its Wilson 95% interval, contacts by kind (totals) and the time to finish.

    python tools/compare.py DIR [DIR ...]

Each DIR is the ``--out`` of ``python -m riskenv.evaluate``; rows keep the order of
the directories and, within one, of its episodes.csv. Episodes that raised are counted
and shown, never dropped.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Sequence
from pathlib import Path

from scipy.stats import binomtest

from riskenv.episodes.records import mean_ci95

KINDS = ("collisions_robot", "collisions_obstacle", "collisions_wall")


def wilson(successes: int, n: int) -> tuple[float, float]:
    """The Wilson 95% interval of ``successes`` out of ``n``."""
    ci = binomtest(successes, n).proportion_ci(confidence_level=0.95, method="wilson")
    return ci.low, ci.high


def rows_of(directory: Path) -> list[dict[str, str]]:
    """The episodes of one evaluation directory."""
    path = directory / "episodes.csv"
    if not path.is_file():
        raise SystemExit(f"error: {directory} has no episodes.csv (not an evaluation --out DIR)")
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def summarise(episodes: list[dict[str, str]]) -> dict[str, object]:
    """Success, contacts by kind, episodes with a robot or wall contact, time to finish."""
    ran = [e for e in episodes if not e.get("error")]
    wins = sum(e["success"] in ("True", "true", "1") for e in ran)
    low, high = wilson(wins, len(ran)) if ran else (math.nan, math.nan)
    times = [float(e["time_to_finish_s"]) for e in ran
             if e["success"] in ("True", "true", "1")]  # fmt: skip
    kinds = {k: sum(int(float(e[k])) for e in ran) for k in KINDS}
    return {"n": len(ran), "failed": len(episodes) - len(ran), "wins": wins, "low": low,
            "high": high, "time": mean_ci95(times), **kinds}  # fmt: skip


def table(directories: Sequence[Path]) -> str:
    """The markdown table of every (policy, scene) in ``directories``."""
    lines = [
        "| policy | scene | success (Wilson 95%) | robot / obstacle / wall contacts "
        "| time to finish (s) | episodes |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for directory in directories:
        groups: dict[tuple[str, str], list[dict[str, str]]] = {}
        for e in rows_of(directory):
            groups.setdefault((e["policy"], e["scenario"]), []).append(e)
        for (policy, scene), episodes in groups.items():
            s = summarise(episodes)
            rate = 100 * s["wins"] / s["n"] if s["n"] else math.nan
            m, h = s["time"]
            failed = f" ({s['failed']} failed)" if s["failed"] else ""
            lines.append(
                f"| {policy} | {scene} | {rate:.1f}% [{100 * s['low']:.1f}, {100 * s['high']:.1f}] "
                f"| {s['collisions_robot']} / {s['collisions_obstacle']} / {s['collisions_wall']} "
                f"| {m:.2f} ± {h:.2f} | {s['n']}{failed} |"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/compare.py", description=__doc__.split("\n")[0])
    p.add_argument("dirs", nargs="+", type=Path, metavar="DIR")
    print(table(p.parse_args(argv).dirs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
