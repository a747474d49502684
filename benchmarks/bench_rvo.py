"""ORCA speed: per agent-step, the ORCA core and the ``rvo`` policy beside RVO2, and
whole ``rvo`` episodes.

    taskset -c 1 python benchmarks/bench_rvo.py [--seed 7] [--states 20] [--repeats 50]
        [--cycles 0] [--episode-repeats 3] [--out benchmarks/results/bench_rvo.json]

**Table 1, circle-swap states** (N = 10, 100, 250). One ``rvo`` episode of circle-N
records ``--states`` states evenly spread over the swap (start to 0.9 crossing
times, all robots still moving); on the same states, side by side, each state's best
of ``--repeats``: the reference ``baselines.orca.orca_velocities`` (numpy
half-planes, k-d tree), the compiled core
``baselines.orca_compiled.orca_velocities``, the whole policy's ``act`` (compiled
implementation: observations in, commands out) and, where ``pyrvo`` is installed
(``pip install pyrvo``, optional, for measuring only), RVO2's C++ ``doStep`` on the
same positions, velocities and preferred velocities (its state set untimed). The core
and RVO2 get the policy's radius (robot + buffer), v_max, neighbour distance and cap,
τ and Δt. Targets on one core: core <= 3 µs at N = 10 and <= 1.5 µs at N = 100; ``act``
<= 2× RVO2 at every N. ``|Δv| RVO2`` is the largest difference of the core's velocities
from RVO2's (RVO2 computes in float32).

**Table 2, episodes.** One closed-loop episode per scenario (circle swaps of 10 to 250
robots and the three paper presets), run ``--episode-repeats`` times (seeded, so the
same episode), each ``act`` call's best time: decoding the observations, the robots'
Kalman belief updates, the half-planes and the linear programs. The env step is not
timed. ``KF upd.`` is the share of the act time spent in ``ObstacleBelief.update``
(filterpy, one filter per obstacle per robot), which the circle swaps do not have.
``arrived`` and ``coll.`` say how the episode ended (ORCA jams in dense swaps).
Target: <= 50 µs per agent-step at N = 100, flat as N grows.

The numba kernels are loaded before anything is timed. Pin to one core (``taskset``):
other processes on the machine change absolute times, not the side-by-side ratios.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import riskenv
from baselines import orca, orca_compiled
from baselines.rvo import ORCAPolicy, preferred_velocities
from controllers.belief import ObstacleBelief
from riskenv.results.files import machine_meta, write_json

SCENARIOS = [
    "circle-10", "circle-50", "circle-100", "circle-250",
    "paper-3r2o", "paper-5r2o", "paper-5r4o",
]  # fmt: skip
TARGET_US = 50.0
STATE_SIZES = (10, 100, 250)
CORE_TARGETS_US = {10: 3.0, 100: 1.5}
ACT_TARGET_RATIO = 2.0


def circle_states(n: int, seed: int, count: int) -> tuple[object, list[dict]]:
    """``count`` observation dicts of one ``rvo`` episode of circle-``n``, evenly spread
    over 0.9 of a lone robot's crossing time, while every robot is still on its way
    (the env is returned for the policy's reset)."""
    env = riskenv.parallel_env(f"circle-{n}")
    sc = env.scenario
    crossing = 2.0 * sc.placement.radius / (sc.v_max * sc.dt)
    wanted = set(np.linspace(0, 0.9 * crossing, count).round().astype(int).tolist())
    policy = ORCAPolicy()
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    states, cycle = [], 0
    while len(env.agents) == n and len(states) < len(wanted):
        if cycle in wanted:
            states.append({a: o.copy() for a, o in obs.items()})
        obs, *_ = env.step(policy.act(obs))
        cycle += 1
    return env, states


def core_inputs(env: object, states: list[dict]) -> tuple[list[tuple], dict]:
    """(positions, velocities, preferred velocities) of every robot per state, and the
    ORCA settings of the policy (robot + buffer radius, v_max, neighbours, τ, Δt)."""
    sc, cfg = env.scenario, ORCAPolicy().config
    layout = env.unwrapped.observation_layout
    inputs = []
    for obs in states:
        seen = layout.decode(np.stack(list(obs.values())).astype(float))
        pref = preferred_velocities(seen.position, seen.goal, sc.v_max, cfg.slowdown_distance)
        inputs.append((seen.position.copy(), seen.velocity.copy(), pref))
    settings = {
        "radius": sc.robot_radius + cfg.buffer, "max_speed": sc.v_max,
        "neighbor_dist": cfg.neighbor_dist, "max_neighbors": cfg.max_neighbors,
        "time_horizon": cfg.time_horizon, "dt": sc.dt,
    }  # fmt: skip
    return inputs, settings


def call_times(function, inputs: list[tuple], settings: dict) -> list[float]:
    """Wall time (s) of ``function(*state, **settings)`` on each state."""
    times = []
    for state in inputs:
        start = time.perf_counter()
        function(*state, **settings)
        times.append(time.perf_counter() - start)
    return times


def act_times(env: object, states: list[dict], seed: int) -> list[float]:
    """Wall time (s) of the ``rvo`` policy's ``act`` on each state, from a reset."""
    policy = ORCAPolicy()
    policy.reset(env, seed)
    times = []
    for obs in states:
        start = time.perf_counter()
        policy.act(obs)
        times.append(time.perf_counter() - start)
    return times


def rvo2_simulator(settings: dict, n: int) -> object | None:
    """A ``pyrvo`` RVO2 simulator of ``n`` agents with the core's settings; None
    without pyrvo (it is optional, for measuring only)."""
    try:
        import pyrvo
    except ImportError:
        return None
    s, tau = settings, settings["time_horizon"]
    sim = pyrvo.RVOSimulator(
        s["dt"], s["neighbor_dist"], s["max_neighbors"], tau, tau, s["radius"], s["max_speed"]
    )
    for _ in range(n):
        sim.add_agent((0.0, 0.0))
    return sim


def rvo2_times(sim: object, inputs: list[tuple]) -> tuple[list[float], list[np.ndarray]]:
    """Wall time (s) of RVO2's ``doStep`` on each state (setting the state is not timed)
    and its new velocities."""
    times, velocities = [], []
    for x, v, pref in inputs:
        for i in range(len(x)):
            sim.set_agent_position(i, (float(x[i, 0]), float(x[i, 1])))
            sim.set_agent_velocity(i, (float(v[i, 0]), float(v[i, 1])))
            sim.set_agent_pref_velocity(i, (float(pref[i, 0]), float(pref[i, 1])))
        start = time.perf_counter()
        sim.do_step()
        times.append(time.perf_counter() - start)
        velocities.append(np.array([sim.get_agent_velocity(i).to_tuple() for i in range(len(x))]))
    return times, velocities


def states_row(n: int, seed: int, count: int, repeats: int) -> dict:
    """Table 1's row for circle-``n``: µs per agent-step of each implementation. The
    repeats interleave the implementations; each state's time is its best of the
    repeats (a call preempted by another process loses), summed over the states."""
    env, states = circle_states(n, seed, count)
    inputs, settings = core_inputs(env, states)
    agent_steps = sum(len(x) for x, _, _ in inputs)
    sim = rvo2_simulator(settings, n)
    runs = {"reference_us": [], "compiled_us": [], "act_us": [], "rvo2_us": []}
    for _ in range(repeats):
        runs["reference_us"].append(call_times(orca.orca_velocities, inputs, settings))
        runs["compiled_us"].append(call_times(orca_compiled.orca_velocities, inputs, settings))
        runs["act_us"].append(act_times(env, states, seed))
        if sim is not None:
            times, theirs = rvo2_times(sim, inputs)
            runs["rvo2_us"].append(times)
    row = {k: 1e6 * np.min(t, axis=0).sum() / agent_steps if t else None for k, t in runs.items()}
    dv = None
    if sim is not None:
        ours = [orca_compiled.orca_velocities(*state, **settings) for state in inputs]
        dv = max(float(np.abs(a - b).max()) for a, b in zip(ours, theirs, strict=True))
    ratio = None if sim is None else row["act_us"] / row["rvo2_us"]
    return {"robots": n, "states": len(inputs), "agent_steps": agent_steps, **row,
            "act_over_rvo2": ratio, "max_dv_vs_rvo2": dv}  # fmt: skip


def states_table(seed: int, count: int, repeats: int) -> list[dict]:
    """Print and return Table 1 (circle-swap states, side by side)."""
    print(f"{'robots':>6}{'states':>7}{'reference':>11}{'compiled':>10}{'act()':>9}"
          f"{'RVO2':>8}{'act/RVO2':>10}{'|Δv| RVO2':>11}   (µs per agent-step)")  # fmt: skip
    rows = []
    for n in STATE_SIZES:
        row = states_row(n, seed, count, repeats)
        rows.append(row)
        peer = row["rvo2_us"] is not None
        rvo2 = f"{row['rvo2_us']:>8.2f}" if peer else f"{'–':>8}"
        ratio = f"{row['act_over_rvo2']:>10.2f}" if peer else f"{'–':>10}"
        dv = f"{row['max_dv_vs_rvo2']:>11.1e}" if peer else f"{'–':>11}"
        print(f"{n:>6}{row['states']:>7}{row['reference_us']:>11.2f}{row['compiled_us']:>10.2f}"
              f"{row['act_us']:>9.2f}{rvo2}{ratio}{dv}")  # fmt: skip
    for n, target in CORE_TARGETS_US.items():
        got = next(r for r in rows if r["robots"] == n)["compiled_us"]
        print(f"core at N = {n}: {got:.2f} µs ({'meets' if got <= target else 'misses'} "
              f"the {target:g} µs target)")  # fmt: skip
    if all(r["act_over_rvo2"] is not None for r in rows):
        worst = max(r["act_over_rvo2"] for r in rows)
        verdict = "meets" if worst <= ACT_TARGET_RATIO else "misses"
        print(f"act() / RVO2 at most {worst:.2f} ({verdict} the {ACT_TARGET_RATIO:g}× target)")
    else:
        print("RVO2 column: pyrvo is not installed (pip install pyrvo)")
    return rows


def warm_up() -> None:
    """Load (or compile) the numba kernels once, before anything is timed: a few cycles
    of ``rvo`` on a paper preset (the belief's second update loads code the first does
    not, ~0.1 s) and the compiled core."""
    env = riskenv.parallel_env("paper-3r2o", max_steps=5)
    policy = ORCAPolicy()
    obs, _ = env.reset(seed=0)
    policy.reset(env, 0)
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
    x = np.array([[0.0, 0.0], [1.0, 0.0]])
    orca_compiled.orca_velocities(x, x, x, radius=0.3, max_speed=1.0, neighbor_dist=5.0,
                                  max_neighbors=10, time_horizon=2.0, dt=0.2)  # fmt: skip


def run_episode(name: str, seed: int, cycles: int) -> tuple[object, object, np.ndarray]:
    """One closed-loop episode of ``rvo`` on ``name``: the env, the policy and each
    cycle's (act time, belief-update time) in s, (cycles, 2)."""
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

    times = []
    ObstacleBelief.update = timed  # only for this episode; restored below
    try:
        while env.agents:
            belief_time, start = 0.0, time.perf_counter()
            actions = policy.act(obs)
            times.append((time.perf_counter() - start, belief_time))
            obs, *_ = env.step(actions)
    finally:
        ObstacleBelief.update = update
    return env, policy, np.array(times)


def episode(name: str, seed: int, cycles: int, repeats: int) -> dict:
    """Table 2's row: the same (seeded, deterministic) episode ``repeats`` times, each
    cycle's best act time (a preempted call loses) with its belief-update time."""
    runs = [run_episode(name, seed, cycles) for _ in range(repeats)]
    env, policy, _ = runs[-1]
    times = np.stack([r[2] for r in runs])  # (repeats, cycles, 2): the runs are identical
    best = times[np.argmin(times[:, :, 0], axis=0), np.arange(times.shape[1])]
    cycle_times, total = best[:, 0], best[:, 0].sum()
    metrics = env.episode_metrics()
    robots = len(policy.statistics()["solve_times_s"])  # one per robot and cycle
    return {
        "scenario": name,
        "robots": env.scenario.n_robots,
        "obstacles": env.scenario.n_obstacles,
        "cycles": len(cycle_times),
        "agent_steps": robots,
        "us_per_agent_step": 1e6 * total / robots,
        "ms_per_cycle": 1e3 * total / len(cycle_times),
        "p95_ms_per_cycle": 1e3 * float(np.percentile(cycle_times, 95)),
        "belief_share": best[:, 1].sum() / total,
        "all_arrived": bool(np.isfinite(metrics.arrival_time_s).all()),
        "collisions": metrics.collisions,
        "lp3_fallbacks": policy.statistics()["lp3_fallbacks"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7, help="episode seed (the paper's 7)")
    parser.add_argument("--cycles", type=int, default=0, help="cap on cycles; 0: whole episode")
    parser.add_argument("--states", type=int, default=20, help="circle-swap states per N")
    parser.add_argument("--repeats", type=int, default=50, help="best of this many, table 1")
    parser.add_argument("--episode-repeats", type=int, default=3, help="best of, table 2")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_rvo.json"))
    args = parser.parse_args()
    if args.cycles < 0:
        parser.error(f"--cycles must be >= 0, got {args.cycles}")
    for name in ("states", "repeats", "episode_repeats"):
        if getattr(args, name) < 1:
            flag = name.replace("_", "-")
            parser.error(f"--{flag} must be >= 1, got {getattr(args, name)}")
    warm_up()
    state_rows = states_table(args.seed, args.states, args.repeats)
    print()
    rows = []
    print(
        f"{'scenario':<12}{'robots':>7}{'obst.':>6}{'cycles':>7}{'µs/agent-step':>15}"
        f"{'ms/cycle':>9}{'P95 ms':>8}{'KF upd.':>8}{'arrived':>8}{'coll.':>6}"
    )
    for name in SCENARIOS:
        row = episode(name, args.seed, args.cycles, args.episode_repeats)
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
    meta = machine_meta(seed=args.seed, cycles_cap=args.cycles, states=args.states,
                        repeats=args.repeats, episode_repeats=args.episode_repeats)  # fmt: skip
    payload = {"benchmark": "rvo_agent_step", "target_us_at_100": TARGET_US, "meta": meta}
    targets = {"core_us": CORE_TARGETS_US, "act_over_rvo2": ACT_TARGET_RATIO}
    write_json(args.out, {**payload, "state_targets": targets, "state_rows": state_rows,
                          "rows": rows})  # fmt: skip
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
