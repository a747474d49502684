"""Training speed of the shipped checkpoint's last stage: robot-steps per second of
``PPO.learn`` with its settings, and of its VecEnv stepped alone.

    taskset -c 1 python benchmarks/bench_train.py [--rollouts 2] [--out FILE.json]

The settings (scenes, copies, network, batch, epochs) are read from the shipped
``checkpoint.json``, and the run starts from its network, as ``train --init`` does;
the periodic evaluation is left out. One torch thread, as training uses.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecNormalize

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.training import TrainConfig, make_model, make_vec_env, warm_start
from riskenv.results.files import machine_meta, write_json


def shipped_config() -> TrainConfig:
    """The shipped checkpoint's last training stage, to fine-tune it."""
    start = checkpoints.load(checkpoints.shipped())
    c = start.meta["training"]["config"]
    return TrainConfig(
        scenarios=tuple(c["scenarios"]), copies=c["copies"], n_steps=c["n_steps"],
        batch_size=c["batch_size"], n_epochs=c["n_epochs"], learning_rate=c["learning_rate"],
        features=start.features, extractor=c["extractor"], width=c["width"],
        net_arch=tuple(c["net_arch"]), seed=c["seed"], init=str(checkpoints.shipped()),
    )  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rollouts", type=int, default=2, help="PPO rollouts (and updates) timed")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_train.json"))
    args = p.parse_args()
    torch.set_num_threads(1)
    config = shipped_config()
    env = VecNormalize(make_vec_env(config), norm_obs=False, norm_reward=True, gamma=config.gamma)
    model = make_model(config, env)
    warm_start(model, env, config)
    steps = args.rollouts * config.n_steps * env.num_envs
    start = time.perf_counter()
    model.learn(steps)
    learn = steps / (time.perf_counter() - start)
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (config.n_steps, env.num_envs, 2)).astype(np.float32)
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    alone = config.n_steps * env.num_envs / (time.perf_counter() - start)
    env.close()
    print(f"{'what':<44}{'robot-steps/s':>14}")
    print(f"{f'PPO.learn, {env.num_envs} slots, {steps} steps':<44}{learn:>14,.0f}")
    print(f"{'the same VecEnv, random actions':<44}{alone:>14,.0f}")
    print(f"share spent in PPO's passes: {1 - learn / alone:.0%}")
    payload = {"slots": env.num_envs, "steps": steps, "learn_steps_per_s": learn,
               "env_steps_per_s": alone, **machine_meta()}  # fmt: skip
    print(f"wrote {write_json(args.out, payload)}")


if __name__ == "__main__":
    main()
