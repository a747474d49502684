"""A third-party controller in ~30 lines, evaluated by riskenv's own harness.

    python examples/custom_policy.py [--episodes 5]    # compares it with rvo and random
    python -m riskenv.evaluate --policy examples/custom_policy.py:MyPolicy   # from anywhere

A policy is any class with ``reset(env, seed)`` and ``act(observations)``. This one
drives at its goal and sidesteps: it steers away from any obstacle measurement or
robot closer than ``keep_away`` metres. Another package registers its own policy by
name with an entry point in its pyproject.toml::

    [project.entry-points."riskenv.policies"]
    mine = "my_package.module:MyPolicy"
"""

import numpy as np

import riskenv


class MyPolicy:
    """Goal seeking plus a repulsion from whatever is within ``keep_away`` metres."""

    def __init__(self, keep_away: float = 1.2) -> None:
        self.keep_away = keep_away

    def reset(self, env: "riskenv.RiskNavEnv", seed: int | None = None) -> None:
        self.layout = env.unwrapped.observation_layout  # decodes observations by name
        self.v_max, self.dt = env.unwrapped.scenario.v_max, env.unwrapped.scenario.dt

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        actions = {}
        for agent, vector in observations.items():
            seen = self.layout.decode(vector)
            to_goal = seen.goal - seen.position  # full speed, slowing in the last step
            command = self.v_max * to_goal / max(np.hypot(*to_goal), self.v_max * self.dt)
            for other in np.vstack([seen.obstacle_measurements, seen.other_positions]):
                away = seen.position - other
                distance = np.hypot(*away)
                if 1e-9 < distance < self.keep_away:
                    push = 3.0 * self.v_max * (self.keep_away - distance) / self.keep_away
                    command += push * away / distance
            actions[agent] = np.clip(command, -self.v_max, self.v_max).astype(np.float32)
        return actions


if __name__ == "__main__":
    import argparse

    from riskenv.evaluate import run
    from riskenv.sweep import PolicyEntry, Sweep

    parser = argparse.ArgumentParser(description="Compare MyPolicy with rvo and random.")
    parser.add_argument("--episodes", type=int, default=5, help="seeds 7 … 7+K−1; default 5")
    parser.add_argument("--scenario", default="paper-3r2o", help="a name from riskenv.scenarios")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be an integer >= 1, got {args.episodes}")
    mine = PolicyEntry(f"{__file__}:MyPolicy", label="MyPolicy")  # loaded from this file
    policies = (mine, PolicyEntry("rvo"), PolicyEntry("random"))
    seeds = tuple(range(7, 7 + args.episodes))
    try:
        scenario = riskenv.scenarios.get(args.scenario)
    except ValueError as err:
        parser.error(str(err))
    grid = Sweep(policies, (scenario,), seeds)
    print(run(sweep=grid).table())
