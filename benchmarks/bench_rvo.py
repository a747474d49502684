"""ORCA speed: time per agent-step of the ``rvo`` policy (one ``act`` call / its robots).

    python benchmarks/bench_rvo.py [--seed 7] [--cycles 0] [--out benchmarks/results/bench_rvo.json]

Runs one closed-loop episode per scenario (circle swaps of 10 to 250 robots and the
three paper presets) and times every ``act`` call: decoding the observations, the
robots' Kalman belief updates, the half-planes and the linear programs. The env step
is not timed. The numba kernels are loaded before timing. ``KF upd.`` is the share of
the act time spent in ``ObstacleBelief.update`` (filterpy, one filter per obstacle
per robot), which the circle swaps do not have. ``arrived`` and ``coll.`` say how the
episode ended (ORCA jams in dense swaps). Targets on a 2-core machine: <= 50 µs per
agent-step at N = 100, and a cost per agent-step that stays flat as N grows.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import riskenv
from baselines.rvo import ORCAPolicy
from controllers.belief import ObstacleBelief
from riskenv.results.files import machine_meta, write_json

SCENARIOS = [
    "circle-10", "circle-50", "circle-100", "circle-250",
    "paper-3r2o", "paper-5r2o", "paper-5r4o",
]  # fmt: skip
TARGET_US = 50.0


def warm_up() -> None:
    """Load (or compile) the numba linear programs once, before anything is timed."""
    env = riskenv.parallel_env("paper-3r2o", max_steps=1)
    policy = ORCAPolicy()
    obs, _ = env.reset(seed=0)
    policy.reset(env, 0)
    policy.act(obs)


def episode(name: str, seed: int, cycles: int) -> dict:
    """One closed-loop episode of ``rvo`` on ``name``; per-agent-step act times."""
    overrides = {"max_steps": cycles} if cycles else {}
    env = riskenv.parallel_env(name, **overrides)
    policy = ORCAPolicy()
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    belief_time = 0.0
    update = ObstacleBelief.update

    def timed(self, measurements):
        nonlocal belief_time
        start = time.perf_counter()
        update(self, measurements)
        belief_time += time.perf_counter() - start

    cycle_times, robots, total = [], 0, 0.0
    ObstacleBelief.update = timed  # only for this episode; restored below
    try:
        while env.agents:
            start = time.perf_counter()
            actions = policy.act(obs)
            elapsed = time.perf_counter() - start
            total += elapsed
            robots += len(actions)
            cycle_times.append(elapsed)
            obs, *_ = env.step(actions)
    finally:
        ObstacleBelief.update = update
    metrics = env.episode_metrics()
    return {
        "scenario": name,
        "robots": env.scenario.n_robots,
        "obstacles": env.scenario.n_obstacles,
        "cycles": len(cycle_times),
        "agent_steps": robots,
        "us_per_agent_step": 1e6 * total / robots,
        "ms_per_cycle": 1e3 * total / len(cycle_times),
        "p95_ms_per_cycle": 1e3 * float(np.percentile(cycle_times, 95)),
        "belief_share": belief_time / total,
        "all_arrived": bool(np.isfinite(metrics.arrival_time_s).all()),
        "collisions": metrics.collisions,
        "lp3_fallbacks": policy.statistics()["lp3_fallbacks"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7, help="episode seed (the paper's 7)")
    parser.add_argument("--cycles", type=int, default=0, help="cap on cycles; 0: whole episode")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_rvo.json"))
    args = parser.parse_args()
    if args.cycles < 0:
        parser.error(f"--cycles must be >= 0, got {args.cycles}")
    warm_up()
    rows = []
    print(
        f"{'scenario':<12}{'robots':>7}{'obst.':>6}{'cycles':>7}{'µs/agent-step':>15}"
        f"{'ms/cycle':>9}{'P95 ms':>8}{'KF upd.':>8}{'arrived':>8}{'coll.':>6}"
    )
    for name in SCENARIOS:
        row = episode(name, args.seed, args.cycles)
        rows.append(row)
        print(
            f"{name:<12}{row['robots']:>7}{row['obstacles']:>6}{row['cycles']:>7}"
            f"{row['us_per_agent_step']:>15.1f}{row['ms_per_cycle']:>9.2f}"
            f"{row['p95_ms_per_cycle']:>8.2f}{row['belief_share']:>8.0%}"
            f"{'all' if row['all_arrived'] else 'no':>8}{row['collisions']:>6}"
        )
    at_100 = next(r for r in rows if r["robots"] == 100)["us_per_agent_step"]
    circles = [r for r in rows if r["scenario"].startswith("circle-")]
    spread = max(r["us_per_agent_step"] for r in circles[1:]) / min(
        r["us_per_agent_step"] for r in circles[1:]
    )
    verdict = "meets" if at_100 <= TARGET_US else "misses"
    print(f"N = 100: {at_100:.1f} µs per agent-step ({verdict} the {TARGET_US:.0f} µs target); "
          f"max/min over N = 50…250: {spread:.2f}")  # fmt: skip
    meta = machine_meta(seed=args.seed, cycles_cap=args.cycles)
    payload = {"benchmark": "rvo_agent_step", "target_us_at_100": TARGET_US, "meta": meta}
    write_json(args.out, {**payload, "rows": rows})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
