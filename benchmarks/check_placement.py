"""Every preset and family instance places on every seed: sample the layouts of many
seeds exactly as ``env.reset(seed=s)`` does (:func:`riskenv.scenarios.placement.sample_layout` on
the placement stream), count the restarts, and fail on any seed that does not place.

    python benchmarks/check_placement.py [--seeds 100000] [--first 0]

Prints a table (per scenario: seeds, seeds that needed restarts, the most restarts,
failures, time) and writes ``benchmarks/results/placement.json``. Exit code 1 if any
seed failed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from riskenv import scenarios
from riskenv.results.files import machine_meta
from riskenv.scenarios.placement import PlacementError, check_layout, sample_layout

SCENARIOS = (
    *scenarios.names(),
    "circle-4", "circle-20", "circle-50",
    "random-3r2o", "random-5r5o", "random-10r10o", "random-20r20o",
)  # fmt: skip
"""The presets, and instances of each family."""
OUT = Path(__file__).resolve().parent / "results" / "placement.json"


def placement_stream(seed: int) -> np.random.Generator:
    """The placement generator of ``env.reset(seed=seed)`` (riskenv.envs.navigation)."""
    root = np.random.SeedSequence(seed)
    return np.random.default_rng(root.spawn(1)[0].spawn(3)[0])


def check(name: str, first: int, count: int) -> dict:
    """Sample seeds first … first+count−1 of scenario ``name``; the tallies."""
    sc = scenarios.get(name)
    restarts, failed = [], []
    start = time.perf_counter()
    for seed in range(first, first + count):
        try:
            layout, k = sample_layout(sc, placement_stream(seed))
            check_layout(layout, *sc.geometry, sc.obstacle_max_speed)
        except PlacementError as err:
            failed.append({"seed": seed, "error": str(err)})
            continue
        if k:
            restarts.append((seed, k))
    return {
        "scenario": name,
        "seeds": count,
        "first": first,
        "restarted": len(restarts),
        "most_restarts": max((k for _, k in restarts), default=0),
        "restarted_seeds": [s for s, _ in restarts[:20]],
        "failed": failed,
        "seconds": round(time.perf_counter() - start, 1),
    }


def main(argv: list[str] | None = None) -> int:
    """Check every scenario of :data:`SCENARIOS`; 1 if a seed failed."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=100_000, help="seeds per scenario")
    p.add_argument("--first", type=int, default=0, help="first seed")
    p.add_argument("--scenario", nargs="+", default=list(SCENARIOS), help="scenarios to check")
    args = p.parse_args(argv)
    if args.seeds < 1 or args.first < 0:
        p.error("--seeds must be >= 1 and --first >= 0")
    rows = []
    print("| scenario | seeds | restarted | most restarts | failed | s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in args.scenario:
        row = check(name, args.first, args.seeds)
        rows.append(row)
        print(f"| {name} | {row['seeds']} | {row['restarted']} | {row['most_restarts']} | "
              f"{len(row['failed'])} | {row['seconds']} |", flush=True)  # fmt: skip
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"meta": machine_meta(), "rows": rows}, indent=2) + "\n")
    return 1 if any(r["failed"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
