"""Two source trees of riskenv side by side: env steps/s of each, interleaved, and the ratio.

    git worktree add /tmp/riskenv-old 9c0c9ee
    taskset -c 1 python benchmarks/bench_env_trees.py /tmp/riskenv-old . [--scenario paper-3r2o]
        [--steps 5000] [--repeats 5] [--out benchmarks/results/bench_env_trees.json]

On a shared machine a figure measured alone says little; two trees measured in one run,
alternating (old, new, old, new, …), share the same load. Each repeat runs each tree in
a fresh Python process (``PYTHONPATH`` set to the tree, so that tree's ``riskenv`` is
imported; ``taskset`` is inherited) that steps ``parallel_env(scenario)`` with random
actions drawn before timing, resets outside the timer, as ``bench_env.py`` does. Each
tree's figure is its best repeat, by wall clock and by CPU time (``time.process_time``,
which leaves out the time the process waited for the core); the ratio is new / old.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from riskenv.results.files import machine_meta, write_json

CHILD = """
import json, sys, time
import numpy as np
import riskenv
name, steps, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
env = riskenv.parallel_env(name)
n = env.scenario.n_robots
actions = np.random.default_rng(seed).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
env.reset(seed=seed)
wall = cpu = 0.0
for k in range(steps):
    if not env.agents:
        env.reset()
    batch = {a: actions[k, i] for i, a in enumerate(env.possible_agents) if a in env.agents}
    c, t = time.process_time(), time.perf_counter()
    env.step(batch)
    wall += time.perf_counter() - t
    cpu += time.process_time() - c
print(json.dumps({"file": riskenv.__file__, "wall": steps / wall, "cpu": steps / cpu}))
"""


def measure(tree: Path, scenario: str, steps: int, seed: int) -> dict:
    """Steps/s of ``tree``'s riskenv in a fresh process: wall clock and CPU time."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    args = [sys.executable, "-c", CHILD, scenario, str(steps), str(seed)]
    done = subprocess.run(args, env=env, cwd=tree, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"the run of {tree} failed:\n{done.stderr}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(out["file"]).resolve().parents[1] != tree.resolve():
        raise SystemExit(f"{tree} did not provide riskenv: it came from {out['file']}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, help="the tree measured first in each repeat")
    parser.add_argument("new", type=Path, help="the tree compared with it")
    parser.add_argument("--scenario", default="paper-3r2o")
    parser.add_argument("--steps", type=int, default=5000, help="env steps per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each tree; best kept")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_env_trees.json"))
    args = parser.parse_args()
    if args.steps < 1 or args.repeats < 1:
        parser.error(f"--steps and --repeats must be >= 1, got {args.steps} and {args.repeats}")
    for tree in (args.old, args.new):
        if not (tree / "riskenv" / "__init__.py").is_file():
            parser.error(f"{tree} is not a riskenv source tree (no riskenv/__init__.py)")
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    for r in range(args.repeats):
        for tag in ("old", "new"):
            runs[tag].append(measure(getattr(args, tag), args.scenario, args.steps, seed=r))
    best = {tag: {k: max(run[k] for run in runs[tag]) for k in ("wall", "cpu")} for tag in runs}
    print(f"{args.scenario}: steps/s, best of {args.repeats} × {args.steps} steps, interleaved")
    print(f"{'tree':<6}{'wall':>9}{'cpu':>9}  runs (wall)")
    for tag in ("old", "new"):
        each = " ".join(f"{run['wall']:,.0f}" for run in runs[tag])
        print(f"{tag:<6}{best[tag]['wall']:>9,.0f}{best[tag]['cpu']:>9,.0f}  {each}")
    ratio = {k: best["new"][k] / best["old"][k] for k in ("wall", "cpu")}
    print(f"{'new/old':<6}{ratio['wall']:>9.3f}{ratio['cpu']:>9.3f}")
    meta = machine_meta(load_average=list(os.getloadavg()))
    write_json(args.out, {
        "benchmark": "bench_env_trees", "meta": meta, "scenario": args.scenario,
        "steps": args.steps, "repeats": args.repeats, "trees": {"old": str(args.old),
        "new": str(args.new)}, "runs": runs, "best": best, "ratio": ratio,
    })  # fmt: skip
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
