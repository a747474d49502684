"""Sweep throughput: episodes per second of the harness, local workers against Ray.

    python benchmarks/bench_sweep.py [--episodes 200] [--policy rvo] [--max-steps 40]
        [--workers 1 2] [--out benchmarks/results/bench_sweep.json]

Runs a sweep of ``--episodes`` seeds of a cheap policy (``rvo``, ORCA: about 1 ms per
control cycle on paper-3r2o, so 40 ms an episode) cut to ``--max-steps`` cycles,
through the whole harness (:func:`riskenv.evaluate.evaluate` into a temporary
``--out`` directory: each episode's row, fsync'ed, and its trajectory are written as
it finishes), with 1 and 2 local worker processes and as Ray tasks on a local Ray of
2 CPUs (the same 2 cores). Every run starts cold: its worker processes are started
inside the time (the local pool spawns them; Ray, started just before with
``ray.init`` outside the time, starts its workers for the tasks' runtime_env).

Columns: ``wall s`` and ``ep/s`` of the whole sweep; ``start s``, the wall time of the
same sweep cut to two episodes per worker (the fixed cost: starting workers, imports,
loading the numba kernels); ``steady ep/s`` = the other episodes over the difference;
``speed-up`` = steady ep/s against one local worker. Every backend must give the same
episodes (solve times aside), which is checked. The Ray row needs the ray extra (it is
skipped without it).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import tempfile
import time
from pathlib import Path

import riskenv
from riskenv import scenarios
from riskenv.episodes.records import EpisodeRecord
from riskenv.evaluate import Evaluation, evaluate
from riskenv.results.files import machine_meta, write_json
from riskenv.sweep import PolicyEntry, Sweep

SOLVE_TIMES = ("mean_solve_ms", "p95_solve_ms")
RAY_CPUS = 2


def sweep(policy: str, episodes: int, max_steps: int) -> Sweep:
    """``episodes`` seeds (0, 1, …) of ``policy`` on paper-3r2o, cut to ``max_steps``."""
    scenario = scenarios.get("paper-3r2o").replace(max_steps=max_steps)
    return Sweep((PolicyEntry(policy),), (scenario,), tuple(range(episodes)))


def comparable(record: EpisodeRecord) -> dict:
    """The record without solve times, NaN as None (NaN != NaN)."""
    cells = {k: v for k, v in dataclasses.asdict(record).items() if k not in SOLVE_TIMES}
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in cells.items()}


def timed(grid: Sweep, backend: str, workers: int | None) -> tuple[float, list[dict]]:
    """Seconds the harness takes for ``grid`` from cold, and its episodes (comparable).
    For Ray, a local Ray of :data:`RAY_CPUS` CPUs is started before and stopped after."""
    ray = None
    if backend == "ray":
        import ray

        ray.init(num_cpus=RAY_CPUS, include_dashboard=False, logging_level=logging.WARNING)
    try:
        config = Evaluation(sweep=grid, backend=backend, workers=workers)
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            results = evaluate(config, out=out)
            seconds = time.perf_counter() - start
    finally:
        if ray is not None:
            ray.shutdown()
    failed = [o.record.error for o in results.outcomes if o.record.error]
    if failed:
        raise SystemExit(f"{len(failed)} episodes failed, e.g. {failed[0]}")
    return seconds, [comparable(o.record) for o in results.outcomes]


def measure(grid: Sweep, backend: str, workers: int) -> tuple[dict, list[dict]]:
    """One row of the table, and the episodes of the whole sweep."""
    small = dataclasses.replace(grid, seeds=grid.seeds[: 2 * workers])
    start, _ = timed(small, backend, None if backend == "ray" else workers)
    wall, episodes = timed(grid, backend, None if backend == "ray" else workers)
    n, k = len(grid.seeds), len(small.seeds)
    row = {"backend": backend, "workers": workers, "episodes": n, "wall_s": wall,
           "episodes_per_s": n / wall, "start_s": start,
           "steady_episodes_per_s": (n - k) / (wall - start)}  # fmt: skip
    return row, episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--policy", default="rvo", help="a cheap registered policy")
    parser.add_argument("--max-steps", type=int, default=40)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_sweep.json"))
    args = parser.parse_args()
    grid = sweep(args.policy, args.episodes, args.max_steps)
    runs = [("local", w) for w in args.workers]
    try:
        import ray  # noqa: F401
    except ImportError:
        print("ray: not installed (pip install 'riskenv[ray]'), its row is skipped")
    else:
        runs.append(("ray", RAY_CPUS))
    rows, reference = [], None
    print(f"{'backend':<8}{'workers':>8}{'episodes':>9}{'wall s':>8}{'ep/s':>7}"
          f"{'start s':>8}{'steady ep/s':>12}{'speed-up':>9}")  # fmt: skip
    for backend, workers in runs:
        row, episodes = measure(grid, backend, workers)
        reference = reference or episodes
        assert episodes == reference, f"{backend} with {workers} workers gave other episodes"
        row["speedup"] = (
            row["steady_episodes_per_s"] / rows[0]["steady_episodes_per_s"] if rows else 1.0
        )
        rows.append(row)
        print(f"{backend:<8}{workers:>8}{row['episodes']:>9}{row['wall_s']:>8.2f}"
              f"{row['episodes_per_s']:>7.1f}{row['start_s']:>8.2f}"
              f"{row['steady_episodes_per_s']:>12.1f}{row['speedup']:>8.2f}×")  # fmt: skip
    meta = machine_meta(riskenv=riskenv.__version__, policy=args.policy,
                        scenario="paper-3r2o", max_steps=args.max_steps)  # fmt: skip
    write_json(args.out, {"benchmark": "sweep_throughput", "meta": meta, "rows": rows})
    print(f"the same episodes on every backend; wrote {args.out}")


if __name__ == "__main__":
    main()
