"""The belief's velocity lag: the along-track speed estimate E[v̂·v] / E[|v|²].

Robots stand at their starts (zero commands) while robot 0's belief
(:class:`controllers.belief.ObstacleBelief`, from the scenario and ``--belief``'s
fields) tracks the obstacles; v is an obstacle's true velocity over the last step, v̂
the belief's velocity now. Sums run over obstacles, seeds and the cycles of each
window; "calm" counts cycles at least 20 after the obstacle's last manoeuvre (wall
reflection, clamp or contact), "recent" the others, both from cycle 30.

Beside the ratio: its bound for an exact belief, 1 − E[tr P_vv] / E[|v|²] (for the
posterior mean v̂ = E[v | z], E[v̂·v] = E[|v̂|²] and E[|v|²] = E[|v̂|²] + E[tr P_vv]),
and the reverse ratio E[v̂·v] / E[|v̂|²], 1 when the truth moves on average as fast as
the belief says.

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
    """Per cycle and obstacle: v̂·v, |v|², |v̂|², tr P_vv, the cycles since the last
    manoeuvre."""
    env = riskenv.parallel_env(scenario, max_steps=steps + 1)
    obs, _ = env.reset(seed=seed)
    sim, layout = env.unwrapped.simulation, env.unwrapped.observation_layout
    tracker = ObstacleBelief.from_scenario(env.unwrapped.scenario, belief_config(belief, "lag"))
    m = env.unwrapped.scenario.n_obstacles
    dots, norms, own, spread, since = (np.full((steps, m), np.nan) for _ in range(5))
    last = np.full(m, -(10**9))
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}
    for t in range(steps):
        obs, *_ = env.step(zero)
        seen = layout.decode(obs["robot_0"])
        tracker.observe(seen)
        flags = env.unwrapped.recorder._manoeuvres[-1]
        last[(flags & MANOEUVRE) > 0] = t
        v, v_hat = sim.obstacle_velocities, tracker.velocity
        dots[t], norms[t], since[t] = np.sum(v * v_hat, axis=1), np.sum(v * v, axis=1), t - last
        own[t] = np.sum(v_hat * v_hat, axis=1)
        spread[t] = np.trace(tracker.state_covariance[:, 2:, 2:], axis1=1, axis2=2)
    env.close()
    return {"dot": dots, "norm": norms, "own": own, "spread": spread, "since": since}


def ratios(runs: list[dict[str, np.ndarray]]) -> dict[str, tuple[float, float, float]]:
    """Per window and for calm / recent cycles from cycle 30: the along-track ratio,
    its bound and the reverse ratio."""
    get = {k: np.stack([r[k] for r in runs]) for k in runs[0]}
    dot, since = get["dot"], get["since"]
    cycle = np.arange(dot.shape[1])[None, :, None] + np.zeros_like(dot)
    ok = np.isfinite(dot)
    masks = {k: (cycle >= a) & (cycle < b) for k, (a, b) in WINDOWS.items()}
    masks["calm"] = (cycle >= 30) & (since >= 20)
    masks["recent"] = (cycle >= 30) & (since < 20)
    out = {}
    for key, mask in masks.items():
        s = {k: float(v[ok & mask].sum()) for k, v in get.items()}
        out[key] = (s["dot"] / s["norm"], 1 - s["spread"] / s["norm"], s["dot"] / s["own"])
    return out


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
    print("| cycles | E[v̂·v]/E[|v|²] | bound 1 − E[tr P_vv]/E[|v|²] | E[v̂·v]/E[|v̂|²] |")
    print("|---|---|---|---|")
    for key, (ratio, bound, reverse) in ratios(runs).items():
        print(f"| {key} | {ratio:.3f} | {bound:.3f} | {reverse:.3f} |")


if __name__ == "__main__":
    main()
