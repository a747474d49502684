"""The belief's velocity lag: the along-track speed estimate E[v̂·v] / E[|v|²].

Robots stand at their starts (zero commands) while robot 0's belief
(:class:`controllers.belief.ObstacleBelief`, from the scenario and ``--option``'s
belief fields) tracks the obstacles; v is an obstacle's true velocity over the last
step, v̂ the belief's velocity now. Sums run over obstacles, seeds and the cycles of
each window; "calm" counts cycles at least 20 after the obstacle's last manoeuvre
(wall reflection, clamp or contact), "recent" the others, both after cycle 30.

    python benchmarks/velocity_lag.py --scenario paper-5r4o --seeds 37000 37009 --steps 200
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import riskenv
from controllers.belief import ObstacleBelief, belief_config
from riskenv.sim.obstacles import OBSTACLE_CONTACT, REFLECTION, ROBOT_CONTACT, SPEED_CLAMP

WINDOWS = {"30-60": (30, 60), "100-200": (100, 200)}
MANOEUVRE = REFLECTION | SPEED_CLAMP | ROBOT_CONTACT | OBSTACLE_CONTACT


def episode(scenario: str, seed: int, steps: int, belief: dict) -> dict[str, np.ndarray]:
    """Per cycle and obstacle: v̂·v, |v|², the cycles since the last manoeuvre."""
    env = riskenv.parallel_env(scenario, max_steps=steps + 1)
    obs, _ = env.reset(seed=seed)
    sim, layout = env.unwrapped.simulation, env.unwrapped.observation_layout
    tracker = ObstacleBelief.from_scenario(env.unwrapped.scenario, belief_config(belief, "lag"))
    m = env.unwrapped.scenario.n_obstacles
    dots, norms, since = (np.full((steps, m), np.nan) for _ in range(3))
    last = np.full(m, -(10**9))
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}
    for t in range(steps):
        obs, *_ = env.step(zero)
        seen = layout.decode(obs["robot_0"])
        robots = np.vstack([seen.position[None], seen.other_positions])
        tracker.update(seen.obstacle_measurements, seen.measured, seen.position, robots)
        flags = env.unwrapped.recorder._manoeuvres[-1]
        last[(flags & MANOEUVRE) > 0] = t
        v, v_hat = sim.obstacle_velocities, tracker.velocity
        dots[t], norms[t], since[t] = np.sum(v * v_hat, axis=1), np.sum(v * v, axis=1), t - last
    env.close()
    return {"dot": dots, "norm": norms, "since": since}


def ratios(runs: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """The along-track ratio per window and for calm / recent cycles after cycle 30."""
    dot = np.stack([r["dot"] for r in runs])
    norm = np.stack([r["norm"] for r in runs])
    since = np.stack([r["since"] for r in runs])
    cycle = np.arange(dot.shape[1])[None, :, None] + np.zeros_like(dot)
    ok = np.isfinite(dot)
    masks = {k: (cycle >= a) & (cycle < b) for k, (a, b) in WINDOWS.items()}
    masks["calm"] = (cycle >= 30) & (since >= 20)
    masks["recent"] = (cycle >= 30) & (since < 20)
    return {k: float(dot[ok & v].sum() / norm[ok & v].sum()) for k, v in masks.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-5r4o")
    parser.add_argument("--seeds", type=int, nargs=2, default=(37000, 37009))
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--belief", default="{}", help="belief fields as JSON")
    args = parser.parse_args()
    belief = json.loads(args.belief)
    seeds = range(args.seeds[0], args.seeds[1] + 1)
    runs = [episode(args.scenario, s, args.steps, belief) for s in seeds]
    print("| window | E[v̂·v]/E[|v|²] |\n|---|---|")
    for key, value in ratios(runs).items():
        print(f"| {key} | {value:.3f} |")


if __name__ == "__main__":
    main()
