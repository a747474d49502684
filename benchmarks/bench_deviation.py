"""How far a robot's new plan deviates from its previous plan shifted (issue 12, point 2).

    python benchmarks/bench_deviation.py [--scenario paper-5r4o] [--seed 500] [--episodes 10]

A robot that plans early in a cycle predicts a later one by its previous plan shifted
one step. This measures, per horizon step k, the distance between that prediction and
the later robot's new plan: the amount by which R_rr would have to be inflated at
step k for the prediction to cover the deviation. Prints percentiles per step and
writes JSON (default benchmarks/results/bench_deviation.json).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import riskenv
from controllers import RiskBoundedMPC
from riskenv.results.files import machine_meta, write_json


def deviations(scenario: str, seed: int, episodes: int) -> tuple[np.ndarray, int, int]:
    """(D, N−1) deviations (m) per later-planning robot, cycle and horizon step 2 … N;
    and the safety interventions and robot–robot collisions over the episodes."""
    rows, interventions, contacts = [], 0, 0
    for s in range(seed, seed + episodes):
        env = riskenv.parallel_env(scenario)
        policy = RiskBoundedMPC()
        obs, _ = env.reset(seed=s)
        policy.reset(env, s)
        previous = [None] * env.scenario.n_robots
        while env.agents:
            order = sorted(int(a.rsplit("_", 1)[1]) for a in env.agents)
            actions = policy.act({a: obs[a] for a in env.agents})
            for j in order[1:]:  # robots that some robot planned before
                old, new = previous[j], policy._paths[j]
                if old is not None and new is not None:  # old shifted: p_2 … p_N, p_N
                    predicted = np.vstack([old[2:], old[-1:]])
                    rows.append(np.hypot(*(new[1:] - predicted).T))
            previous = [None if p is None else p.copy() for p in policy._paths]
            obs, *_ = env.step(actions)
        interventions += policy.statistics()["safety_interventions"]
        contacts += env.unwrapped.episode_metrics().collisions_robot
    return np.array(rows), interventions, contacts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-5r4o")
    parser.add_argument("--seed", type=int, default=500)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_deviation.json"))
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    dev, interventions, contacts = deviations(args.scenario, args.seed, args.episodes)
    print(f"{'step':>5}{'median m':>10}{'P95 m':>8}{'max m':>8}")
    table = []
    for k in range(dev.shape[1]):
        med, p95, top = np.median(dev[:, k]), np.percentile(dev[:, k], 95), dev[:, k].max()
        table.append({"step": k + 2, "median_m": med, "p95_m": p95, "max_m": top})
        print(f"{k + 2:>5}{med:>10.3f}{p95:>8.3f}{top:>8.3f}")
    print(f"interventions {interventions}, robot-robot collisions {contacts}")
    meta = machine_meta(seed=args.seed)
    write_json(
        args.out,
        {
            "benchmark": "plan_deviation",
            "meta": {**meta, "scenario": args.scenario, "episodes": args.episodes},
            "rows": table,
            "safety_interventions": interventions,
            "collisions_robot": contacts,
        },
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
