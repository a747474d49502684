"""The env loop in a dozen lines: every robot drives straight at its goal, blind to others.

    python examples/go_to_goal.py [--scenario paper-3r2o] [--seed 7] [--render]

A naive reference, not a controller: it ignores obstacles and other robots, so the
metrics it prints usually show collisions. Read it top to bottom.
"""

import argparse

import numpy as np

import riskenv

parser = argparse.ArgumentParser(description="Drive every robot straight at its goal.")
parser.add_argument("--scenario", default="paper-3r2o", help="a name from riskenv.scenarios")
parser.add_argument("--seed", type=int, default=None, help="default: the scenario's seed (7)")
parser.add_argument("--render", action="store_true", help="show the run in a window")
args = parser.parse_args()
if args.render:
    try:
        import pygame  # noqa: F401  (the window is drawn with it)
    except ImportError:
        parser.error("--render needs pygame: pip install 'riskenv[render]'")

env = riskenv.parallel_env(args.scenario, render_mode="human" if args.render else None)
v_max, dt = env.scenario.v_max, env.scenario.dt
seed = args.seed if args.seed is not None else env.scenario.seed
obs, infos = env.reset(seed=seed)
while env.agents:
    actions = {}
    for agent in env.agents:  # obs also holds the robots that just finished
        seen = env.observation_layout.decode(obs[agent])  # named arrays, no raw offsets
        actions[agent] = np.clip((seen.goal - seen.position) / dt, -v_max, v_max)
    obs, rewards, terminations, truncations, infos = env.step(actions)
env.close()

metrics = env.episode_metrics()
print(f"scenario {env.scenario.name}, seed {seed}")
for key, value in metrics.as_dict().items():
    shown = np.round(value, 3).tolist() if isinstance(value, list | float) else value
    print(f"  {key:<20} {shown}")
