"""Where a belief's coverage is lost: its α-ellipse coverage split by what the obstacle did.

Robots stand at their starts (zero commands) while robot 0's belief predicts the
obstacles N = 8 steps ahead every cycle from ``--warm-up`` on. Each prediction (cycle t,
obstacle j, step k) is put in one class by the truth around it:

- *during a contact* with another obstacle or with a robot, or *during a reflection*:
  the event happens in the predicted window t … t + k (a contact: true centres within
  the contact distance + 0.05 m, robots where they are at that step, as obstacles push
  them; a reflection: the ground truth's wall-reflection flag,
  :data:`riskenv.sim.obstacles.REFLECTION`);
- *after* one of them: none in the window, the latest within the 20 cycles before it;
- *calm*: none in the window or the 20 cycles before.

Prints the share of true positions inside the α-ellipse per class, for α = 0.90, 0.95
and 0.99, with the sample counts. A calibrated belief covers α in every class; a class
below it names what the motion model gets wrong. Then the standard deviation per axis
of the true velocity's change per step (from the true positions) away from every event
(none of the above, and no speed clamp, in the step or the two around it): the motion
model's velocity noise, if the truth away from events is what the model says.

    python benchmarks/coverage_by_event.py --set 'obstacle_speed=[0.8, 1.2]' \
        --set obstacle_max_speed=1.2 --belief '{"contacts": "push"}'
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import riskenv
from controllers.belief import ObstacleBelief, belief_config
from riskenv.calibrate.coverage import normalised_radii, radius
from riskenv.evaluate.arguments import scenario_settings, setting_arg
from riskenv.sim.obstacles import REFLECTION

ALPHAS = (0.90, 0.95, 0.99)
HORIZON = 8
MEMORY = 20
"""Cycles after an event in which a prediction counts as *after* it."""
CLASSES = ("calm", "after reflection", "after obstacle contact", "after robot contact",
           "during reflection", "during obstacle contact", "during robot contact")  # fmt: skip


def _events(
    record: dict[str, np.ndarray], radius_obs: float, radius_robot: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, M) bool arrays of the ground-truth record: reflection, obstacle contact and
    robot contact per step."""
    truth, robots = record["obstacles"], record["robots"]
    reflect = (record["manoeuvres"] & REFLECTION) > 0
    gaps = np.linalg.norm(truth[:, :, None] - truth[:, None], axis=-1)
    gaps[:, np.arange(truth.shape[1]), np.arange(truth.shape[1])] = np.inf
    obstacle = gaps.min(axis=2) < 2 * radius_obs + 0.05
    to_robots = np.linalg.norm(truth[:, :, None] - robots[:, None], axis=-1)
    robot = to_robots.min(axis=2) < radius_obs + radius_robot + 0.05
    return reflect, obstacle, robot


def free_changes(record: dict[str, np.ndarray], kinds: tuple, dt: float) -> np.ndarray:
    """(K, 2) true velocity changes per step (m/s) with no event in the step or the two
    around it."""
    events = kinds[0] | kinds[1] | kinds[2] | (record["manoeuvres"] > 0)
    v = np.diff(record["obstacles"], axis=0) / dt
    change = np.diff(v, axis=0)  # from positions t … t + 2
    calm = ~(events[:-2] | events[1:-1] | events[2:])
    return change[calm]


def samples(
    scenario: str, seed: int, steps: int, warm_up: int, belief: dict, fields: dict
) -> tuple[list[tuple[int, float]], np.ndarray]:
    """(class index, normalised ellipse radius) of every prediction of one episode, and
    its true velocity changes away from events (:func:`free_changes`)."""
    env = riskenv.parallel_env(scenario, max_steps=steps + HORIZON + 1, **fields)
    obs, _ = env.reset(seed=seed)
    sc, layout = env.unwrapped.scenario, env.unwrapped.observation_layout
    simulation = env.unwrapped.simulation
    model = ObstacleBelief.from_scenario(sc, belief_config(belief, "coverage_by_event"))
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}
    made = []
    for t in range(steps + HORIZON):
        seen = layout.decode(obs["robot_0"])
        model.observe(seen)
        if warm_up <= t < steps:
            made.append((t, *model.predict(HORIZON)))
        obs, *_ = env.step(zero)
    record = simulation.recorder.trajectory()  # the true positions, (T + 1, M, 2)
    env.close()
    truth = record["obstacles"]
    kinds = _events(record, sc.obstacle_radius, sc.robot_radius)
    out = []
    for t, means, covs in made:
        _, maha = normalised_radii(truth[t + 1 : t + 1 + HORIZON], means, covs)
        before = slice(max(t - MEMORY, 0), t + 1)
        for k in range(HORIZON):
            window = slice(t, t + k + 2)
            for j in np.flatnonzero(np.isfinite(maha[k])):
                during = [e[window, j].any() for e in kinds]
                after = [e[before, j].any() for e in kinds]
                if any(during):
                    c = 4 + during.index(True)
                elif any(after):
                    last = [np.flatnonzero(e[before, j]).max(initial=-1) for e in kinds]
                    c = 1 + int(np.argmax(last))
                else:
                    c = 0
                out.append((c, maha[k, j]))
    return out, free_changes(record, kinds, sc.dt)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-5r4o")
    parser.add_argument("--seeds", type=int, nargs=2, default=(900, 909))
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--warm-up", type=int, default=30)
    parser.add_argument("--belief", default="{}", help="belief fields as JSON")
    parser.add_argument("--set", action="append", type=setting_arg("--set"), metavar="FIELD=VALUE",
                        help="a Scenario field, as riskenv.evaluate's (repeatable)")  # fmt: skip
    args = parser.parse_args()
    fields = scenario_settings(parser, args.set)
    rows, changes = [], []
    for seed in range(args.seeds[0], args.seeds[1] + 1):
        got, free = samples(
            args.scenario, seed, args.steps, args.warm_up, json.loads(args.belief), fields
        )
        rows += got
        changes.append(free)
    kind = np.array([c for c, _ in rows])
    maha = np.array([m for _, m in rows])
    print("| class | samples | " + " | ".join(f"α = {a:.2f}" for a in ALPHAS) + " |")
    print("|---|---|" + "---|" * len(ALPHAS))
    for c, name in [(-1, "all"), *enumerate(CLASSES)]:
        pick = np.ones_like(kind, dtype=bool) if c < 0 else kind == c
        if not pick.any():
            continue
        cells = [f"{np.mean(maha[pick] <= radius(a)):.3f}" for a in ALPHAS]
        print(f"| {name} | {int(pick.sum())} | " + " | ".join(cells) + " |")
    free = np.concatenate(changes)
    sd = free.std(axis=0)
    print(f"\ntrue velocity change per step away from events: std {sd[0]:.4f} / {sd[1]:.4f}"
          f" m/s (x / y), {len(free)} steps")  # fmt: skip


if __name__ == "__main__":
    main()
