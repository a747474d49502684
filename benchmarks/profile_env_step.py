"""Where one env step's time goes: µs per step and share per part, random actions.

    taskset -c 1 python benchmarks/profile_env_step.py [--scenario paper-3r2o]
        [--steps 5000] [--repeats 5] [--clock wall|cpu]
        [--out benchmarks/results/profile_env_step.json]

Each part is timed with ``time.perf_counter`` (``--clock cpu``: ``time.process_time``,
which leaves out the time the process waits for a busy core, for a shared machine;
its reads cost more, which lands in ``other``) by wrapping the function that does it on
this env instance (the package is not changed): ``actions`` (checking the actions dict,
:func:`riskenv.envs.actions.to_commands`), ``physics`` (the pymunk world: its step,
reading positions, parking, contact flags), ``obstacle motion``
(:func:`riskenv.sim.obstacles.obstacle_motion`, or its float path), ``manoeuvre
record`` (the obstacles' bit flags of the step), ``sensing``
(:meth:`riskenv.sim.sensing.Sensor.observe`),
``observation`` (encoding the vectors), ``rewards``
(:func:`riskenv.envs.rewards.reward_terms`, or its float rows), ``recorder`` (the ground-truth
:meth:`~riskenv.sim.metrics.EpisodeRecorder.record`), ``infos`` (the per-agent dicts
of ``_transition``, its observations and rewards left out) and ``other`` (the rest of
``env.step``: bookkeeping between the parts, plus the timers' own cost). Random
actions are drawn before timing, and an episode that ends is reset outside the timer.
The parts are those of the fastest of ``--repeats`` timed runs; ``steps/s`` is measured
in separate runs without the timers (interleaved with them), best of the same repeats.
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

import riskenv
import riskenv.envs.navigation as navigation
import riskenv.sim.obstacles as obstacles
import riskenv.sim.simulation as simulation
from riskenv.results.files import machine_meta, write_json

PARTS = ("actions", "physics", "obstacle motion", "manoeuvre record", "sensing",
         "observation", "rewards", "recorder", "infos", "other")  # fmt: skip


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def _timed(fn, part: str, spent: dict[str, float], clock=time.perf_counter):
    """``fn`` that adds its wall time to ``spent[part]``."""

    def wrapper(*args, **kwargs):
        start = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[part] += clock() - start

    return wrapper


def _instrument_world(env, spent: dict[str, float], clock) -> None:
    world = env.simulation.world
    for name in ("step", "robot_positions", "obstacle_positions", "park", "touched"):
        setattr(world, name, _timed(getattr(world, name), "physics", spent, clock))
    world.obstacle_contacts = _timed(world.obstacle_contacts, "manoeuvre record", spent, clock)


def _instrument(env, spent: dict[str, float], clock) -> list[tuple[object, str, object]]:
    """Wrap the parts of ``env``; return (owner, name, original) to undo module patches."""
    sim = env.simulation
    sim.sensor.observe = _timed(sim.sensor.observe, "sensing", spent, clock)
    sim.recorder.record = _timed(sim.recorder.record, "recorder", spent, clock)
    env._observations = _timed(env._observations, "observation", spent, clock)
    transition = env._transition

    def infos(*args):  # _transition, less the observations and rewards it computes
        before = spent["observation"] + spent["rewards"]
        start = clock()
        out = transition(*args)
        inner = spent["observation"] + spent["rewards"] - before
        spent["infos"] += clock() - start - inner
        return out

    env._transition = infos
    patches = [
        (navigation, "to_commands", "actions"),
        (navigation, "reward_terms", "rewards"),
        (navigation, "reward_term_rows", "rewards"),
        (simulation, "obstacle_motion", "obstacle motion"),
        (simulation, "obstacle_motion_floats", "obstacle motion"),
        (simulation, "obstacle_step_floats", "obstacle motion"),
    ]
    undo = []
    for module, name, part in patches:
        if not hasattr(module, name):  # an older tree without this path
            continue
        original = getattr(module, name)
        undo.append((module, name, original))
        setattr(module, name, _timed(original, part, spent, clock))
    manoeuvres = obstacles.ObstacleMotion.manoeuvres
    undo.append((obstacles.ObstacleMotion, "manoeuvres", manoeuvres))
    obstacles.ObstacleMotion.manoeuvres = property(
        _timed(manoeuvres.fget, "manoeuvre record", spent, clock)
    )
    return undo


def run(
    name: str, steps: int, seed: int, profile: bool, clock=time.perf_counter
) -> tuple[float, dict[str, float]]:
    """Seconds for ``steps`` env steps and, if ``profile``, seconds per part."""
    env = riskenv.parallel_env(name)
    n = env.scenario.n_robots
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    spent: dict[str, float] = defaultdict(float)
    undo = _instrument(env, spent, clock) if profile else []
    try:
        env.reset(seed=seed)
        if profile:
            _instrument_world(env, spent, clock)
        total = 0.0
        for k in range(steps):
            if not env.agents:
                env.reset()
                if profile:
                    _instrument_world(env, spent, clock)
            batch = {a: actions[k, i] for i, a in enumerate(env.possible_agents)
                     if a in env.agents}  # fmt: skip
            start = clock()
            env.step(batch)
            total += clock() - start
    finally:
        for owner, attr, original in undo:
            setattr(owner, attr, original)
    if profile:
        spent["other"] = total - sum(spent[p] for p in PARTS if p != "other")
    return total, dict(spent)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-3r2o")
    parser.add_argument("--steps", type=int, default=5000, help="env steps per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each kind; best kept")
    parser.add_argument(
        "--clock", choices=sorted(CLOCKS), default="wall", help="wall or cpu (a shared machine)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("benchmarks/results/profile_env_step.json")
    )
    args = parser.parse_args()
    if args.steps < 1 or args.repeats < 1:
        parser.error(f"--steps and --repeats must be >= 1, got {args.steps} and {args.repeats}")
    plain, profiled = [], []
    for r in range(args.repeats):  # plain and profiled runs interleaved
        clock = CLOCKS[args.clock]
        plain.append(run(args.scenario, args.steps, r, profile=False, clock=clock)[0])
        profiled.append(run(args.scenario, args.steps, r, profile=True, clock=clock))
    total, spent = min(profiled, key=lambda run: run[0])
    us = {p: 1e6 * spent.get(p, 0.0) / args.steps for p in PARTS}
    timed_total = 1e6 * total / args.steps
    steps_per_s = args.steps / min(plain)
    us_step, runs = (
        1e6 / steps_per_s,
        f"best of {args.repeats} × {args.steps} steps, {args.clock} clock",
    )
    print(f"{args.scenario}: {steps_per_s:,.0f} steps/s untimed ({us_step:.1f} µs/step), {runs}")
    print(f"{'part':<18}{'µs/step':>9}{'share':>8}")
    for p in PARTS:
        print(f"{p:<18}{us[p]:>9.1f}{us[p] / timed_total:>8.1%}")
    print(f"{'total (timed)':<18}{timed_total:>9.1f}")
    rows = [{"part": p, "us_per_step": us[p], "share": us[p] / timed_total} for p in PARTS]
    meta = machine_meta(load_average=list(os.getloadavg()))
    write_json(args.out, {
        "benchmark": "profile_env_step", "meta": meta, "scenario": args.scenario,
        "steps": args.steps, "repeats": args.repeats, "clock": args.clock,
        "steps_per_s": steps_per_s,
        "us_per_step_timed": timed_total, "parts": rows,
    })  # fmt: skip
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
