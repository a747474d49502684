"""Environment speed: env steps per second with random actions (physics + sensing, no policy).

    taskset -c 1 python benchmarks/bench_env.py [--steps 5000] [--peer-steps 1000]
        [--repeats 5] [--sizes 3 5 10 20] [--clock wall|cpu]
        [--out benchmarks/results/bench_env.json]

Steps are timed by wall clock (``time.perf_counter``), or with ``--clock cpu`` by
``time.process_time``, which leaves out the time the process waits for a core that
other jobs share (a busy machine's figure, closer to an idle core's).

**Table 1, scenarios.** Random actions are drawn before timing; an episode that ends is
reset outside the timer. Each row is the best of ``--repeats`` runs (the machine is
shared and noisy), with the share of the time spent in the pymunk world. Target:
>= 6,500 steps/s on paper-3r2o on one core.

**Table 2, the MPE2 peer.** PettingZoo MPE2's ``simple_spread_v3`` (N agents, N
landmarks, continuous actions, its default 25-step episodes) against riskenv's
``random-NrNo`` (N robots, N obstacles), the same protocol for both: actions sampled
from the action space before timing, resets outside the timer. The two are measured
side by side in one run, interleaved (MPE2, riskenv, MPE2, … for each repeat), each
its best of ``--repeats`` runs of ``--peer-steps`` steps (MPE2 at N = 20 runs about 150
steps/s). The MPE2 column appears only where ``mpe2`` is installed
(``pip install mpe2``, or the ``mpe2`` extra: for measuring only, the package never
imports it). Target: riskenv >= 2x MPE2 at every N.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import time
from pathlib import Path

import numpy as np

import riskenv
from riskenv.results.files import machine_meta, write_json

SCENARIOS = ["paper-3r2o", "paper-5r2o", "paper-5r4o", "random-20r20o"]
PEER_SIZES = (3, 5, 10, 20)
TARGET_STEPS_PER_S = 6500.0
TARGET_PEER_RATIO = 2.0
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def measure(
    name: str, steps: int, seed: int = 0, world_share: bool = True, clock=time.perf_counter
) -> dict:
    """Time ``steps`` env steps of ``name`` by ``clock``; return steps/s and (optionally)
    the world's share, timed around the world's step on this instance only."""
    env = riskenv.parallel_env(name)
    n = env.scenario.n_robots
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    world_time = 0.0

    def reset(**kwargs) -> None:
        env.reset(**kwargs)
        if not world_share:
            return
        world = env.simulation.world
        physics = world.step

        def timed(*args):
            nonlocal world_time
            start = clock()
            out = physics(*args)
            world_time += clock() - start
            return out

        world.step = timed

    reset(seed=seed)
    total = 0.0
    for k in range(steps):
        if not env.agents:
            reset()
        batch = {a: actions[k, i] for i, a in enumerate(env.possible_agents) if a in env.agents}
        start = clock()
        env.step(batch)
        total += clock() - start
    return {
        "scenario": name,
        "robots": n,
        "obstacles": env.scenario.n_obstacles,
        "steps": steps,
        "steps_per_s": steps / total,
        "us_per_step": 1e6 * total / steps,
        "world_share": world_time / total if world_share else None,
    }


def measure_mpe2(n: int, steps: int, seed: int = 0, clock=time.perf_counter) -> float:
    """Steps/s of MPE2 ``simple_spread_v3`` with ``n`` agents and landmarks."""
    from mpe2 import simple_spread_v3  # the peer, measured only

    env = simple_spread_v3.parallel_env(N=n, continuous_actions=True)
    env.reset(seed=seed)
    spaces = [env.action_space(a) for a in env.possible_agents]
    for k, space in enumerate(spaces):
        space.seed(seed + k)
    actions = [[space.sample() for space in spaces] for _ in range(steps)]
    total = 0.0
    for k in range(steps):
        if not env.agents:
            env.reset()
        batch = dict(zip(env.agents, actions[k], strict=False))
        start = clock()
        env.step(batch)
        total += clock() - start
    return steps / total


def peer_rows(sizes: list[int], steps: int, repeats: int, clock=time.perf_counter) -> list[dict]:
    """Best of ``repeats`` steps/s per N, MPE2 (if installed) and riskenv interleaved."""
    peer = importlib.util.find_spec("mpe2") is not None
    best: dict[int, dict[str, float]] = {n: {"mpe2": 0.0, "riskenv": 0.0} for n in sizes}
    for r in range(repeats):
        for n in sizes:
            if peer:
                best[n]["mpe2"] = max(best[n]["mpe2"], measure_mpe2(n, steps, r, clock))
            ours = measure(f"random-{n}r{n}o", steps, seed=r, world_share=False, clock=clock)
            best[n]["riskenv"] = max(best[n]["riskenv"], ours["steps_per_s"])
    rows = []
    for n in sizes:
        mpe2 = best[n]["mpe2"] if peer else None
        ours = best[n]["riskenv"]
        rows.append({"n": n, "scenario": f"random-{n}r{n}o", "mpe2_steps_per_s": mpe2,
                     "riskenv_steps_per_s": ours,
                     "ratio": ours / mpe2 if mpe2 else None})  # fmt: skip
    return rows


def print_peer(rows: list[dict]) -> None:
    """The peer table; without mpe2, riskenv's column alone."""
    peer = rows and rows[0]["mpe2_steps_per_s"] is not None
    print("\nMPE2 simple_spread_v3 (N agents, N landmarks) against riskenv random-NrNo")
    if not peer:
        print("(mpe2 is not installed: pip install mpe2 adds its column)")
        print(f"{'N':>4}{'riskenv steps/s':>17}")
        for row in rows:
            print(f"{row['n']:>4}{row['riskenv_steps_per_s']:>17,.0f}")
        return
    print(f"{'N':>4}{'MPE2 steps/s':>14}{'riskenv steps/s':>17}{'ratio':>8}")
    for row in rows:
        print(f"{row['n']:>4}{row['mpe2_steps_per_s']:>14,.0f}"
              f"{row['riskenv_steps_per_s']:>17,.0f}{row['ratio']:>7.2f}×")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps per run")
    parser.add_argument("--peer-steps", type=int, default=1000, help="env steps per peer run")
    parser.add_argument("--repeats", type=int, default=5, help="runs per row; best kept")
    parser.add_argument("--sizes", type=int, nargs="+", default=list(PEER_SIZES),
                        help="team sizes N of the MPE2 table")  # fmt: skip
    parser.add_argument(
        "--clock", choices=sorted(CLOCKS), default="wall", help="wall or cpu (a shared machine)"
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_env.json"))
    args = parser.parse_args()
    clock = CLOCKS[args.clock]
    if min(args.steps, args.peer_steps, args.repeats) < 1:
        parser.error(
            f"--steps, --peer-steps and --repeats must be >= 1, got {args.steps}, "
            f"{args.peer_steps} and {args.repeats}"
        )
    if any(n < 1 for n in args.sizes):
        parser.error(f"--sizes must be positive team sizes, got {args.sizes}")
    rows = []
    print(f"{'scenario':<16}{'robots':>7}{'obst.':>6}{'steps/s':>10}{'µs/step':>9}{'world':>7}")
    for name in SCENARIOS:
        runs = [measure(name, args.steps, seed=r, clock=clock) for r in range(args.repeats)]
        row = max(runs, key=lambda r: r["steps_per_s"])
        rows.append(row)
        print(
            f"{name:<16}{row['robots']:>7}{row['obstacles']:>6}{row['steps_per_s']:>10.0f}"
            f"{row['us_per_step']:>9.1f}{row['world_share']:>7.0%}"
        )
    peers = peer_rows(args.sizes, args.peer_steps, args.repeats, clock)
    print_peer(peers)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    meta = machine_meta(load_average=list(load))
    write_json(args.out, {"benchmark": "env_steps", "meta": meta, "clock": args.clock,
                          "rows": rows, "peer": peers})  # fmt: skip
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
