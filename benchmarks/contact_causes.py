"""Which robot–robot and robot–wall contacts of a results directory followed an obstacle hit.

    python benchmarks/contact_causes.py DIR [DIR ...] [--window 1.0]

Reads every ``DIR/trajectories/*.npz`` of a harness run (``--out DIR``) and splits its
robot–robot and robot–wall contacts into those that began within ``--window`` s after
an obstacle hit one of their robots (:func:`riskenv.sim.metrics.after_obstacle_hit`: a
robot pushed by an obstacle, which the MPC's safety check cannot prevent) and the rest.
Prints one row per directory and writes ``benchmarks/results/contact_causes.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from riskenv.results.files import machine_meta, write_json
from riskenv.sim.metrics import COLLISION_KINDS, after_obstacle_hit

OUT = Path(__file__).resolve().parent / "results" / "contact_causes.json"


def causes(directory: Path, window: float) -> dict:
    """Counts of one results directory: episodes, and per kind (robot, wall) all
    contacts and those after an obstacle hit, with the seeds of the latter."""
    files = sorted((directory / "trajectories").glob("*.npz"))
    row = {"dir": str(directory), "episodes": len(files), "window_s": window}
    for kind in ("robot", "wall"):
        row[kind] = row[f"{kind}_after_obstacle_hit"] = 0
        row[f"{kind}_own_files"] = []
    for path in files:
        with np.load(path) as data:
            if "collisions" not in data.files:
                why = "written before trajectories held 'collisions'"
                raise SystemExit(f"error: {path} has no contact events ({why})")
            events = data["collisions"]
        pushed = after_obstacle_hit(events, window)
        for kind in ("robot", "wall"):
            mine = events[:, 2] == COLLISION_KINDS.index(kind)
            row[kind] += int(mine.sum())
            row[f"{kind}_after_obstacle_hit"] += int((mine & pushed).sum())
            if (mine & ~pushed).any():
                row[f"{kind}_own_files"].append(path.name)
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dirs", nargs="+", type=Path, metavar="DIR")
    p.add_argument("--window", type=float, default=1.0, help="seconds after a hit; default 1")
    args = p.parse_args(argv)
    if not (math.isfinite(args.window) and args.window >= 0):
        p.error(f"--window must be a finite number of seconds >= 0, got {args.window}")
    for d in args.dirs:
        if not sorted((d / "trajectories").glob("*.npz")):
            p.error(f"{d} has no trajectories/*.npz (a harness run with --out DIR)")
    rows = [causes(d, args.window) for d in args.dirs]
    print("| directory | episodes | robot–robot | of them after an obstacle hit "
          "| robot–wall | of them after an obstacle hit |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        cells = [Path(r["dir"]).name, r["episodes"], r["robot"], r["robot_after_obstacle_hit"]]
        cells += [r["wall"], r["wall_after_obstacle_hit"]]
        print("| " + " | ".join(str(c) for c in cells) + " |")
    write_json(OUT, {"meta": machine_meta(), "rows": rows})
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
