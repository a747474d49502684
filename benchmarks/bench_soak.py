"""Memory over a long run: many mpc episodes in one process, and very long episodes.

    python benchmarks/bench_soak.py [--episodes 10000] [--scenario paper-5r4o]
        [--every 100] [--policy mpc] [--steps 1000000] [--harness]

Part 1 runs ``--episodes`` episodes of ``--policy`` one after another in this process,
exactly as the harness's one-worker backend does (:func:`riskenv.episodes.records.run_episode`,
a fresh env and policy per episode, BLAS on one thread), and prints the resident set
size (RSS, from ``/proc/self/statm``) every ``--every`` episodes. The target is under
5% growth from episode 100 to the end. ``--harness`` runs them through
:func:`riskenv.evaluate.run` with ``out=`` instead, sampling RSS every ``--every``
seconds, which adds what the harness keeps per episode. Part 2 steps one environment
with zero actions for ``--steps`` steps (``max_steps`` raised to match) and reports
the growth of RSS per million steps: the recorder keeps every step
(``riskenv.sim.metrics``), which is why ``max_steps`` has a ceiling
(:data:`riskenv.scenarios.scenario.MAX_STEPS_CEILING`).
Writes ``benchmarks/results/bench_soak.json``.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

import numpy as np

from riskenv import scenarios
from riskenv.envs.navigation import RiskNavEnv
from riskenv.episodes.loop import one_blas_thread, run_episode
from riskenv.episodes.records import EpisodeTask
from riskenv.results.files import machine_meta, write_json

OUT = Path(__file__).resolve().parent / "results" / "bench_soak.json"
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    """This process's resident set size (MB)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / 1e6


def soak(policy: str, scenario: str, episodes: int, every: int) -> list[dict]:
    """RSS after every ``every`` episodes (and the first), as rows."""
    sc = scenarios.get(scenario)
    curve = []
    start = time.perf_counter()
    with one_blas_thread():
        for k in range(1, episodes + 1):
            outcome = run_episode(EpisodeTask(policy, 0.95, sc, k))
            if outcome.record.error:
                raise SystemExit(f"episode {k} failed: {outcome.record.error}")
            del outcome
            if k == 1 or k % every == 0 or k == episodes:
                gc.collect()
                curve.append({"episode": k, "rss_mb": round(rss_mb(), 2),
                              "seconds": round(time.perf_counter() - start, 1)})  # fmt: skip
                print(f"| {k} | {curve[-1]['rss_mb']:.1f} | {curve[-1]['seconds']:.0f} |",
                      flush=True)  # fmt: skip
    return curve


def soak_harness(policy: str, scenario: str, episodes: int, every: float) -> list[dict]:
    """RSS every ``every`` seconds while :func:`riskenv.evaluate.run` runs the episodes
    into a temporary ``out`` in this process (the rows of its episodes.csv count them)."""
    import tempfile
    import threading

    from riskenv.evaluate import run

    curve: list[dict] = []
    with tempfile.TemporaryDirectory() as out:
        log, stop, start = Path(out) / "episodes.csv", threading.Event(), time.perf_counter()

        def sample() -> None:
            while not stop.wait(every):
                done = max(0, len(log.read_bytes().splitlines()) - 1) if log.exists() else 0
                curve.append({"episode": done, "rss_mb": round(rss_mb(), 2),
                              "seconds": round(time.perf_counter() - start, 1)})  # fmt: skip
                print(f"| {done} | {curve[-1]['rss_mb']:.1f} | {curve[-1]['seconds']:.0f} |",
                      flush=True)  # fmt: skip

        thread = threading.Thread(target=sample, daemon=True)
        thread.start()
        try:
            run(policies=[policy], scenario=scenario, seed=1, episodes=episodes, out=out)
        finally:
            stop.set()
            thread.join()
    return curve


def long_episode(scenario: str, steps: int) -> dict:
    """RSS growth of one env stepped ``steps`` times with zero actions."""
    sc = scenarios.get(scenario).replace(max_steps=steps)
    env = RiskNavEnv(sc)
    env.reset(seed=7)
    zero = {a: np.zeros(2) for a in env.possible_agents}
    gc.collect()
    before, start = rss_mb(), time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            break
        env.step({a: zero[a] for a in env.agents})
    gc.collect()
    grown = rss_mb() - before
    done = env.simulation.steps
    env.close()
    return {"steps": int(done), "rss_growth_mb": round(grown, 1),
            "mb_per_million_steps": round(grown / done * 1e6, 1),
            "seconds": round(time.perf_counter() - start, 1)}  # fmt: skip


def growth(curve: list[dict], after: int) -> float | None:
    """Relative RSS growth from the first point at or after episode ``after`` to the end."""
    base = next((c["rss_mb"] for c in curve if c["episode"] >= after), None)
    if base is None or curve[-1]["episode"] <= after:
        return None
    return curve[-1]["rss_mb"] / base - 1


def main(argv: list[str] | None = None) -> int:
    """Run both parts; print the curve and the figures; write the JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=10_000)
    p.add_argument("--every", type=int, default=100)
    p.add_argument("--policy", default="mpc")
    p.add_argument("--scenario", default="paper-5r4o")
    p.add_argument("--steps", type=int, default=1_000_000, help="steps of part 2; 0 skips it")
    p.add_argument(
        "--harness",
        action="store_true",
        help="part 1 through riskenv.evaluate.run "
        "with out= (RSS sampled every --every seconds) instead of run_episode",
    )
    args = p.parse_args(argv)
    if args.episodes < 1 or args.every < 1 or args.steps < 0:
        p.error("--episodes and --every must be >= 1, --steps >= 0")
    print(f"{args.policy} on {args.scenario}, {args.episodes} episodes in one process")
    print("| episode | RSS (MB) | s |\n| --- | --- | --- |")
    if args.harness:
        curve = soak_harness(args.policy, args.scenario, args.episodes, args.every)
    else:
        curve = soak(args.policy, args.scenario, args.episodes, args.every)
    rise = growth(curve, 100)
    shown = "n/a (too few episodes)" if rise is None else f"{100 * rise:.2f}%"
    print(f"growth after episode 100: {shown} (target < 5%)")
    long = long_episode(args.scenario, args.steps) if args.steps else None
    if long:
        print(f"one episode of {long['steps']} steps: RSS +{long['rss_growth_mb']} MB, "
              f"{long['mb_per_million_steps']} MB per million steps")  # fmt: skip
    write_json(OUT, {"meta": machine_meta(**vars(args)), "curve": curve,
                     "growth_after_100": rise, "long_episode": long})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
