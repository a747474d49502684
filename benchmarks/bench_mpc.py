"""MPC speed, both solvers side by side: per-robot solve time, team cycle, where a cycle goes.

    python benchmarks/bench_mpc.py [--seed 7] [--repeats 3] [--team-steps 50]
        [--out benchmarks/results/bench_mpc.json]

One closed-loop episode per (paper preset, α) and one of ``--team-steps`` cycles on
random-50r50o (50 robots among 50 obstacles), each once per solver in alternation,
``--repeats`` times; a row keeps each solver's repeat with the lowest mean (the machine
is shared), so the ratio compares the two within one run. BLAS is pinned to one
thread. Targets (issue 15): paper-3r2o mean <= 0.25 ms and P95 <= 0.5 ms per solve,
paper-5r4o mean <= 0.35 ms, random-50r50o team cycle <= 50 ms mean. Then the
breakdown of the team cycle of random-50r50o with the default solver: belief update
and prediction, inflation, predicting the others, building the problem, the solve,
and the rest (decoding observations, the rollout, the BLAS limit), once with the
belief's batched filters (the default) and once with filterpy's, one per obstacle.
``check``: the safety check (issue 12) when nothing is violated, ms per solve (the
median passing check plus its share of the median cycle set-up), and as a share of
each solver's mean solve in the same run (target: at most 10% of the scipy solve,
today's).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

import controllers.mpc as mpc
import riskenv
from controllers import BeliefConfig, ObstacleBelief, PlanningProblem, RiskBoundedMPC
from controllers.belief import KALMANS
from riskenv.results.files import machine_meta, write_json

CASES = [(n, a) for n in ("paper-3r2o", "paper-5r2o", "paper-5r4o") for a in (0.90, 0.95, 0.99)]
TEAM = "random-50r50o"


WARM_STARTS = mpc.MPCConfig().warm_starts
"""The MPC's warm starts in every episode (``--warm-starts``; the default's by default)."""

SIDE_TRIGGER = mpc.MPCConfig().side_trigger
"""When its side starts run (``--side-trigger``; the default's by default)."""


def episode(name: str, alpha: float, seed: int, solver: str, steps: int | None) -> dict:
    """One closed-loop episode (at most ``steps`` cycles): solve statistics, cycle times.
    A solve is all of a robot's warm starts in one cycle."""
    env = riskenv.parallel_env(name, **({"max_steps": steps} if steps else {}))
    policy = RiskBoundedMPC(
        alpha=alpha, solver=solver, warm_starts=WARM_STARTS, side_trigger=SIDE_TRIGGER
    )
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    cycles = []
    while env.agents:
        start = time.perf_counter()
        actions = policy.act({a: obs[a] for a in env.agents})
        cycles.append(time.perf_counter() - start)
        obs, *_ = env.step(actions)
    stats = policy.statistics()
    solves, cycle = 1e3 * np.array(stats["solve_times_s"]), 1e3 * np.array(cycles)
    # the safety check when nothing is violated: one passing check + its share of the
    # cycle's set-up (issue 12: at most 10% of the mean solve); medians, since one
    # pause of the shared machine outweighs a thousand 20 µs checks in a mean
    share = len(stats["safety_begin_times_s"]) / len(solves)  # set-ups per solve
    check = np.median(stats["safety_check_times_s"]) + share * np.median(
        stats["safety_begin_times_s"]
    )
    return {
        "solves": int(solves.size),
        "mean_solve_ms": float(solves.mean()),
        "p95_solve_ms": float(np.percentile(solves, 95)),
        "mean_iterations": float(np.mean(stats["iterations"])),
        "mean_evaluations": float(np.mean(stats["evaluations"])),
        "check_ms": float(1e3 * check),
        "safety_interventions": int(stats["safety_interventions"]),
        "mean_cycle_ms": float(cycle.mean()),
        "p95_cycle_ms": float(np.percentile(cycle, 95)),
        "success": bool(env.episode_metrics().success),
    }


def side_by_side(name: str, alpha: float, seed: int, steps: int | None, repeats: int) -> dict:
    """Both solvers, alternating, ``repeats`` times; each solver's best repeat."""
    best: dict[str, dict] = {}
    for _ in range(repeats):
        for solver in mpc.SOLVERS:
            row = episode(name, alpha, seed, solver, steps)
            if solver not in best or row["mean_solve_ms"] < best[solver]["mean_solve_ms"]:
                best[solver] = row
    scenario = riskenv.scenarios.get(name)
    return {"scenario": name, "alpha": alpha, "robots": scenario.n_robots, **best}


@contextlib.contextmanager
def timed(owner: object, attribute: str, totals: dict[str, float], label: str):
    """Add the wall time of every call of ``owner.attribute`` to ``totals[label]``."""
    real = getattr(owner, attribute)

    @functools.wraps(real)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            totals[label] += time.perf_counter() - start

    setattr(owner, attribute, wrapper)
    try:
        yield
    finally:
        setattr(owner, attribute, real)


def breakdown(seed: int, steps: int, kalman: str) -> dict[str, float]:
    """ms per team cycle of random-50r50o spent in each part (default solver), with the
    belief's filters run by ``kalman`` (``"batched"`` or the ``"filterpy"`` reference)."""
    env = riskenv.parallel_env(TEAM, max_steps=steps)
    policy = RiskBoundedMPC(
        belief=BeliefConfig(kalman=kalman), warm_starts=WARM_STARTS, side_trigger=SIDE_TRIGGER
    )
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    totals: dict[str, float] = defaultdict(float)
    parts = [
        (ObstacleBelief, "update", "belief update"),
        (ObstacleBelief, "predict", "belief prediction over N"),
        (policy, "_inflate", "inflation (R_safe)"),
        (RiskBoundedMPC, "_others", "predicting the others"),
        (PlanningProblem, "__post_init__", "building the problem"),
        (mpc, "solve", "solve"),
    ]
    cycles = 0
    with contextlib.ExitStack() as stack:
        for owner, attribute, label in parts:
            stack.enter_context(timed(owner, attribute, totals, label))
        while env.agents:
            start = time.perf_counter()
            actions = policy.act({a: obs[a] for a in env.agents})
            totals["cycle"] += time.perf_counter() - start
            cycles += 1
            obs, *_ = env.step(actions)
    out = {label: 1e3 * totals[label] / cycles for *_, label in parts}
    out["rest"] = 1e3 * totals["cycle"] / cycles - sum(out.values())
    out["cycle"] = 1e3 * totals["cycle"] / cycles
    return out


def print_row(row: dict) -> None:
    new, ref = row["newton"], row["scipy"]
    print(
        f"{row['scenario']:<15}{row['alpha']:>5.2f}{new['solves']:>7}"
        f"{new['mean_solve_ms']:>8.3f}{new['p95_solve_ms']:>8.3f}{new['mean_iterations']:>6.1f}"
        f"{ref['mean_solve_ms']:>8.3f}{ref['p95_solve_ms']:>8.3f}{ref['mean_iterations']:>6.1f}"
        f"{ref['mean_solve_ms'] / new['mean_solve_ms']:>7.1f}x"
        f"{new['mean_cycle_ms']:>9.2f}{ref['mean_cycle_ms']:>9.2f}"
        f"{new['check_ms']:>8.3f}{100 * new['check_ms'] / new['mean_solve_ms']:>7.0f}%"
        f"{100 * ref['check_ms'] / ref['mean_solve_ms']:>7.0f}%"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--repeats", type=int, default=3, help="episodes per solver and row")
    parser.add_argument("--team-steps", type=int, default=50, help="cycles of the 50-robot run")
    parser.add_argument("--max-steps", type=int, default=None, help="cap every episode (smoke)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_mpc.json"))
    parser.add_argument("--warm-starts", nargs="+", choices=mpc.WARM_STARTS, metavar="NAME",
                        help="the MPC's warm starts (default: the MPC's default); "
                        "'shifted' alone times one solver call per solve")  # fmt: skip
    parser.add_argument("--side-trigger", choices=mpc.SIDE_TRIGGERS,
                        default=mpc.MPCConfig().side_trigger,
                        help="when the side starts run (default: the MPC's default)")  # fmt: skip
    args = parser.parse_args()
    global WARM_STARTS, SIDE_TRIGGER
    WARM_STARTS = tuple(args.warm_starts or WARM_STARTS)
    SIDE_TRIGGER = args.side_trigger
    if (
        args.repeats < 1
        or args.team_steps < 1
        or (args.max_steps is not None and args.max_steps < 1)
    ):
        parser.error(
            f"--repeats, --team-steps and --max-steps must be >= 1, got {args.repeats}, "
            f"{args.team_steps}, {args.max_steps}"
        )
    print(f"{'':<27}{'newton':^22}{'scipy L-BFGS-B':^22}{'':>8}{'team cycle ms':^18}")
    print(
        f"{'scenario':<15}{'α':>5}{'solves':>7}{'mean':>8}{'P95':>8}{'iters':>6}"
        f"{'mean':>8}{'P95':>8}{'iters':>6}{'ratio':>8}{'newton':>9}{'scipy':>9}"
        f"{'check':>8}{'/newton':>8}{'/scipy':>8}"
    )
    rows = []
    with threadpool_limits(limits=1):
        for solver in mpc.SOLVERS:  # warm-up: numba's first load
            episode(CASES[0][0], 0.95, args.seed, solver, 2)
        team = min(args.team_steps, args.max_steps or args.team_steps)
        for name, alpha, steps in [(n, a, args.max_steps) for n, a in CASES] + [(TEAM, 0.95, team)]:
            rows.append(side_by_side(name, alpha, args.seed, steps, args.repeats))
            print_row(rows[-1])
        parts = {}
        for kalman in KALMANS * args.repeats:  # alternating; each engine's fastest cycle
            run = breakdown(args.seed, team, kalman)
            if kalman not in parts or run["cycle"] < parts[kalman]["cycle"]:
                parts[kalman] = run
    print(f"\n{TEAM}, default solver ({mpc.MPCConfig().solver}), ms per team cycle, by belief:")
    print(f"  {'part':<28}" + "".join(f"{k:>18}" for k in KALMANS))
    for label in parts[KALMANS[0]]:
        cells = "".join(
            f"{parts[k][label]:>10.2f} ({100 * parts[k][label] / parts[k]['cycle']:>3.0f}%)"
            for k in KALMANS
        )
        print(f"  {label:<28}{cells}")
    meta = machine_meta(seed=args.seed, repeats=args.repeats, team_steps=team,
                        warm_starts=list(WARM_STARTS), side_trigger=SIDE_TRIGGER)  # fmt: skip
    write_json(
        args.out, {"benchmark": "mpc_solve", "meta": meta, "rows": rows, "team_breakdown_ms": parts}
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
