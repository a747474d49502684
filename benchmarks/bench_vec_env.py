"""Batched environment speed: agent-steps/s of vector_env and of the PPO VecEnv, one core.

    taskset -c 1 python benchmarks/bench_vec_env.py [--steps 60] [--repeats 3]
        [--out benchmarks/results/bench_vec_env.json] [--agreement 1000]

Rows: ``riskenv.vector_env("paper-3r2o", N)`` with random actions for N = 1, 64, 1024
(agent-steps/s: robots that acted); ``RobotSlotsVecEnv`` with the PPO features over
12 copies (the training default) and 1,024 copies (slot-steps/s); the single
``parallel_env`` for comparison; and the peak RSS of the process after the 1,024-copy
runs. Actions are drawn and one warm-up step taken before timing; resets happen inside
the timer (autoreset is part of a batched step). Best of ``--repeats``.

``--agreement K`` also runs K episodes (max_steps 60, random actions) of a mixed 3- and
5-robot batch with 32 arenas per space and with 1, and of ``parallel_env``, and prints
the mean metrics and the share of episodes equal bit for bit (see
:func:`riskenv.vector_env` on why 32 arenas per space can differ).
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import numpy as np
from scipy.stats import ks_2samp

import riskenv
from baselines.ppo.vec_env import RobotSlotsVecEnv
from riskenv.results.files import machine_meta, write_json


def vector_rate(copies: int, steps: int, seed: int) -> float:
    venv = riskenv.vector_env("paper-3r2o", copies, seed=seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, copies, venv.n_robots, 2))
    venv.step(actions[0])  # warm-up: numpy and numba first calls
    acted = 0
    start = time.perf_counter()
    for k in range(steps):
        info = venv.step(actions[k])[4]
        acted += int(info["live"].sum())
    rate = acted / (time.perf_counter() - start)
    venv.close()
    return rate


def slots_rate(copies: int, steps: int, seed: int) -> float:
    venv = RobotSlotsVecEnv([riskenv.scenarios.get("paper-3r2o")] * copies)
    venv.seed(seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, venv.num_envs, 2)).astype(np.float32)
    venv.step(actions[0])  # warm-up: the belief's numba kernels load on first use
    start = time.perf_counter()
    for k in range(steps):
        venv.step(actions[k])
    rate = steps * venv.num_envs / (time.perf_counter() - start)
    venv.close()
    return rate


def single_rate(steps: int, seed: int) -> float:
    env = riskenv.parallel_env("paper-3r2o")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, 3, 2))
    acted = 0
    start = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            env.reset()
        acted += len(env.agents)
        env.step({a: actions[k, int(a[6:])] for a in env.agents})
    return acted / (time.perf_counter() - start)


def agreement(episodes: int) -> dict:
    """Mean metrics of vector_env (32 and 1 arenas per space) and parallel_env."""
    names = ["paper-3r2o", "paper-5r4o"] * 32
    out = {}
    for label, per_space in (("grouped", 32), ("one_per_space", 1)):
        venv = riskenv.vector_env(names, len(names), max_steps=60, arenas_per_space=per_space)
        venv.reset(seed=0)
        rng, done = np.random.default_rng(0), []
        while len(done) < episodes:
            info = venv.step(rng.uniform(-1.2, 1.2, (len(names), 5, 2)))[4]
            done += [(c, info["final_metrics"][c]) for c in np.flatnonzero(info["_final_obs"])]
        out[label] = done[:episodes]
    # one arena per space is parallel_env bit for bit (tests/test_vector_env.py)
    grouped = {k: [getattr(m, k) for _, m in out["grouped"]] for k in ("min_d_rr_m", "collisions")}
    exact = {k: [getattr(m, k) for _, m in out["one_per_space"]] for k in grouped}
    pairs = zip(sorted(out["grouped"], key=lambda x: x[0]),
                sorted(out["one_per_space"], key=lambda x: x[0]), strict=True)  # fmt: skip
    equal = np.mean([repr(a.as_dict()) == repr(b.as_dict()) for (_, a), (_, b) in pairs])
    return {
        "episodes": episodes,
        "mean_min_d_rr_grouped": float(np.nanmean(grouped["min_d_rr_m"])),
        "mean_min_d_rr_exact": float(np.nanmean(exact["min_d_rr_m"])),
        "mean_collisions_grouped": float(np.mean(grouped["collisions"])),
        "mean_collisions_exact": float(np.mean(exact["collisions"])),
        "ks_pvalue_min_d_rr": float(ks_2samp(grouped["min_d_rr_m"], exact["min_d_rr_m"]).pvalue),
        "ks_pvalue_collisions": float(ks_2samp(grouped["collisions"], exact["collisions"]).pvalue),
        "share_bit_identical": float(equal),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="batched steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per row; best kept")
    parser.add_argument("--agreement", type=int, default=0, help="episodes to compare (0: off)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_vec_env.json"))
    args = parser.parse_args()
    if args.steps < 1 or args.repeats < 1 or args.agreement < 0:
        parser.error("--steps and --repeats must be >= 1 and --agreement >= 0")
    rows = []

    def best(label: str, run) -> None:
        rate = max(run(seed) for seed in range(args.repeats))
        rows.append({"row": label, "agent_steps_per_s": rate})
        print(f"{label:<44}{rate:>12,.0f}")

    print(f"{'row':<44}{'agent-steps/s':>12}")
    best("parallel_env paper-3r2o (1 env)", lambda s: single_rate(args.steps * 50, s))
    for n in (1, 64, 1024):
        best(f"vector_env paper-3r2o x {n}", lambda s, n=n: vector_rate(n, args.steps, s))
    best(
        "RobotSlotsVecEnv 12 x paper-3r2o + features", lambda s: slots_rate(12, 20 * args.steps, s)
    )
    best("RobotSlotsVecEnv 1024 x paper-3r2o + features", lambda s: slots_rate(1024, args.steps, s))
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{'peak RSS (MB) after 1,024 copies':<44}{rss_mb:>12,.0f}")
    result = {"benchmark": "vec_env", "meta": machine_meta(), "rows": rows, "peak_rss_mb": rss_mb}
    if args.agreement:
        result["agreement"] = agreement(args.agreement)
        for key, value in result["agreement"].items():
            print(f"{key:<44}{value:>12.4g}")
    write_json(args.out, result)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
