"""The compiled solver against scipy's L-BFGS-B: equal cost on recorded problems, same closed loop.

    python benchmarks/bench_solver.py [--seed 7] [--repeats 5] [--episodes 100]
        [--workers 2] [--out benchmarks/results/bench_solver.json]

Part 1 records every per-robot problem (problem, weights, warm start) of one closed-loop
episode per paper preset and α ∈ {0.90, 0.95, 0.99}, driven by ``solver="scipy"``,
then solves each with both solvers from the same start, in alternation, best of
``--repeats`` wall times each, with BLAS pinned to one thread. It prints the
distribution of J_newton / J_scipy and the time, iterations and outcomes of each.
Target: a ratio <= 1.005 on at least 99% of the problems.

Part 2 runs ``--episodes`` seeds (from ``--seed``) per preset at α 0.95 with each
solver through :func:`riskenv.evaluate.run` and prints the success rate (Wilson 95%
interval), collisions, min d(R,O) and time to finish (mean ± Student-t 95%); the two
solvers agree when the intervals overlap. ``--episodes 0`` skips it.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from pathlib import Path

import numpy as np
from scipy.stats import binomtest
from threadpoolctl import threadpool_limits

import controllers.mpc as mpc
import riskenv
from controllers.solver import OUTCOMES
from riskenv.episodes.records import mean_ci95
from riskenv.evaluate import run
from riskenv.results.files import machine_meta, write_json

PRESETS = ("paper-3r2o", "paper-5r2o", "paper-5r4o")
ALPHAS = (0.90, 0.95, 0.99)
TOLERANCE = 1.005


@contextlib.contextmanager
def recording(problems: list):
    """Record every (problem, weights, start, keywords) the MPC hands to ``solve``."""
    real = mpc.solve

    def record(problem, weights, start, **keywords):
        problems.append((problem, weights, np.array(start), keywords))
        return real(problem, weights, start, **keywords)

    mpc.solve = record
    try:
        yield problems
    finally:
        mpc.solve = real


def record_problems(seed: int, max_steps: int | None = None) -> list:
    """The problems of one scipy-driven episode per preset and α."""
    problems: list = []
    mpc.RiskBoundedMPC().reset(riskenv.parallel_env(PRESETS[0]))  # its warm-up solve, unrecorded
    with recording(problems):
        for name in PRESETS:
            for alpha in ALPHAS:
                env = riskenv.parallel_env(name, **({"max_steps": max_steps} if max_steps else {}))
                policy = mpc.RiskBoundedMPC(alpha=alpha, solver="scipy")
                obs, _ = env.reset(seed=seed)
                policy.reset(env, seed)
                while env.agents:
                    obs, *_ = env.step(policy.act({a: obs[a] for a in env.agents}))
    return problems


def compare(problems: list, repeats: int) -> dict[str, dict[str, np.ndarray]]:
    """Per solver: cost, best wall time (s), iterations, evaluations, outcome per problem."""
    out = {s: {k: [] for k in ("cost", "time", "iterations", "evaluations", "outcome")}
           for s in mpc.SOLVERS}  # fmt: skip
    for problem, weights, start, keywords in problems:
        keywords = {k: v for k, v in keywords.items() if k != "solver"}
        best = dict.fromkeys(mpc.SOLVERS, np.inf)
        for _ in range(repeats):
            for solver in mpc.SOLVERS:
                t0 = time.perf_counter()
                result = mpc.solve(problem, weights, start, solver=solver, **keywords)
                best[solver] = min(best[solver], time.perf_counter() - t0)
        for solver in mpc.SOLVERS:
            result = mpc.solve(problem, weights, start, solver=solver, **keywords)
            row = out[solver]
            row["cost"].append(result.cost)
            row["time"].append(best[solver])
            row["iterations"].append(result.iterations)
            row["evaluations"].append(result.evaluations)
            row["outcome"].append(result.outcome)
    return {s: {k: np.array(v) for k, v in d.items()} for s, d in out.items()}


def report_costs(data: dict) -> dict:
    """Print and return the cost-ratio distribution and each solver's time and outcomes."""
    ratio = data["newton"]["cost"] / data["scipy"]["cost"]
    quantiles = (0, 1, 5, 50, 95, 99, 100)
    values = np.percentile(ratio, quantiles)
    within = float(np.mean(ratio <= TOLERANCE))
    print(f"J_newton / J_scipy over {ratio.size} problems:")
    print("  " + "  ".join(f"P{q}={v:.5f}" for q, v in zip(quantiles, values, strict=True)))
    print(f"  <= {TOLERANCE}: {100 * within:.1f}%   lower than scipy: "
          f"{100 * np.mean(ratio < 1):.1f}%")  # fmt: skip
    print(f"{'solver':<8}{'mean ms':>9}{'P95 ms':>8}{'iters':>7}{'evals':>7}  outcomes")
    summary = {"ratio_quantiles": dict(zip(map(str, quantiles), values.tolist(), strict=True)),
               "within_tolerance": within, "problems": int(ratio.size)}  # fmt: skip
    for solver, d in data.items():
        ms = 1e3 * d["time"]
        outcomes = {o: int(np.sum(d["outcome"] == o)) for o in OUTCOMES}
        its, evals = d["iterations"].mean(), d["evaluations"].mean()
        print(f"{solver:<8}{ms.mean():>9.3f}{np.percentile(ms, 95):>8.3f}"
              f"{its:>7.1f}{evals:>7.1f}  {outcomes}")  # fmt: skip
        summary[solver] = {
            "mean_ms": float(ms.mean()), "p95_ms": float(np.percentile(ms, 95)),
            "mean_iterations": float(d["iterations"].mean()),
            "mean_evaluations": float(d["evaluations"].mean()), "outcomes": outcomes,
        }  # fmt: skip
    summary["speedup_mean"] = summary["scipy"]["mean_ms"] / summary["newton"]["mean_ms"]
    print(f"speed-up of the mean solve: {summary['speedup_mean']:.2f}x")
    return summary


def closed_loop(seed: int, episodes: int, workers: int, max_steps: int | None) -> list[dict]:
    """Per preset and solver: success (Wilson 95%), collisions, min d(R,O), time to finish."""
    rows = []
    print(f"{'scenario':<12}{'solver':<8}{'success (Wilson 95%)':>24}{'collisions':>16}"
          f"{'min d(R,O) m':>18}{'time to finish s':>20}")  # fmt: skip
    for name in PRESETS:
        for solver in mpc.SOLVERS:
            results = run(["mpc"], [0.95], name, seed, episodes, workers=workers,
                          options={"solver": solver},
                          overrides={"max_steps": max_steps} if max_steps else None)  # fmt: skip
            records = results.episodes
            wins = sum(r.success for r in records)
            ci = binomtest(wins, len(records)).proportion_ci(method="wilson")
            row = {"scenario": name, "solver": solver, "episodes": len(records),
                   "success_rate": wins / len(records),
                   "success_ci95": [ci.low, ci.high]}  # fmt: skip
            for key in ("collisions", "min_d_ro_m", "time_to_finish_s"):
                row[key] = mean_ci95([getattr(r, key) for r in records])
            rows.append(row)
            print(f"{name:<12}{solver:<8}{row['success_rate']:>8.2f} [{ci.low:.2f}, {ci.high:.2f}]"
                  + "".join(f"{row[k][0]:>11.3f} ± {row[k][1]:.3f}"
                            for k in ("collisions", "min_d_ro_m", "time_to_finish_s")))  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--repeats", type=int, default=5, help="timed solves per problem")
    parser.add_argument("--episodes", type=int, default=100, help="seeds per preset (part 2)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--max-steps", type=int, default=None, help="cap every episode (smoke)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_solver.json"))
    args = parser.parse_args()
    if args.repeats < 1 or args.episodes < 0 or args.workers < 1 or (args.max_steps or 1) < 1:
        parser.error(
            f"--repeats, --workers and --max-steps must be >= 1 and --episodes >= 0, got "
            f"{args.repeats}, {args.workers}, {args.max_steps}, {args.episodes}"
        )
    with threadpool_limits(limits=1):
        problems = record_problems(args.seed, args.max_steps)
        summary = report_costs(compare(problems, args.repeats))
    loop = (
        closed_loop(args.seed, args.episodes, args.workers, args.max_steps) if args.episodes else []
    )
    meta = machine_meta(seed=args.seed, repeats=args.repeats, episodes=args.episodes)
    write_json(
        args.out, {"benchmark": "solver", "meta": meta, "costs": summary, "closed_loop": loop}
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
