"""Environment speed: env steps per second with random actions (physics + sensing, no policy).

    python benchmarks/bench_env.py [--steps 5000] [--out benchmarks/results/bench_env.json]

Random actions are drawn before timing; an episode that ends is reset outside the
timer. Reports the best of ``--repeats`` runs (the machine is shared and noisy) and the
share of the time spent in the pymunk world. Target: >= 5,000 steps/s on paper-3r2o.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import riskenv
from riskenv.results.files import machine_meta, write_json

SCENARIOS = ["paper-3r2o", "paper-5r2o", "paper-5r4o", "random-20r20o"]


def measure(name: str, steps: int, seed: int = 0) -> dict:
    """Time ``steps`` env steps of ``name``; return steps/s and the world's share."""
    env = riskenv.parallel_env(name)
    n = env.scenario.n_robots
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    world_time = 0.0

    def reset(**kwargs) -> None:
        """Reset, and time the new world's physics step on this instance only."""
        env.reset(**kwargs)
        world = env.simulation.world
        physics = world.step

        def timed(*args):
            nonlocal world_time
            start = time.perf_counter()
            out = physics(*args)
            world_time += time.perf_counter() - start
            return out

        world.step = timed

    reset(seed=seed)
    total = 0.0
    for k in range(steps):
        if not env.agents:
            reset()
        batch = {a: actions[k, i] for i, a in enumerate(env.possible_agents) if a in env.agents}
        start = time.perf_counter()
        env.step(batch)
        total += time.perf_counter() - start
    return {
        "scenario": name,
        "robots": n,
        "obstacles": env.scenario.n_obstacles,
        "steps": steps,
        "steps_per_s": steps / total,
        "us_per_step": 1e6 * total / steps,
        "world_share": world_time / total,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps per scenario")
    parser.add_argument("--repeats", type=int, default=3, help="runs per scenario; best kept")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_env.json"))
    args = parser.parse_args()
    if args.steps < 1 or args.repeats < 1:
        parser.error(f"--steps and --repeats must be >= 1, got {args.steps} and {args.repeats}")
    rows = []
    print(f"{'scenario':<16}{'robots':>7}{'obst.':>6}{'steps/s':>10}{'µs/step':>9}{'world':>7}")
    for name in SCENARIOS:
        runs = [measure(name, args.steps, seed=r) for r in range(args.repeats)]
        row = max(runs, key=lambda r: r["steps_per_s"])
        rows.append(row)
        print(
            f"{name:<16}{row['robots']:>7}{row['obstacles']:>6}{row['steps_per_s']:>10.0f}"
            f"{row['us_per_step']:>9.1f}{row['world_share']:>7.0%}"
        )
    meta = machine_meta()
    write_json(args.out, {"benchmark": "env_steps", "meta": meta, "rows": rows})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
