"""Training speed of a checkpoint's last stage (default the shipped one): robot-steps
per second of ``PPO.learn`` with its settings, and of its VecEnv stepped alone.

    taskset -c 1 python benchmarks/bench_train.py [--checkpoint DIR ...] [--rollouts 2]
        [--out FILE.json]

The settings (scenes, copies, network, batch, epochs) are read from each
``checkpoint.json``, and the run starts from its network, as ``train --init`` does;
the periodic evaluation is left out. One torch thread, as training uses. Several
checkpoints are timed in turn in one run (compare recipes side by side).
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


def stage_config(directory: Path) -> TrainConfig:
    """The last training stage of the checkpoint in ``directory``, to fine-tune it."""
    start = checkpoints.load(directory)
    c = start.meta["training"]["config"]
    return TrainConfig(
        scenarios=tuple(c["scenarios"]), copies=c["copies"], n_steps=c["n_steps"],
        batch_size=c["batch_size"], n_epochs=c["n_epochs"], learning_rate=c["learning_rate"],
        features=start.features, extractor=c["extractor"], width=c["width"],
        net_arch=tuple(c["net_arch"]), seed=c["seed"], init=str(directory),
    )  # fmt: skip


def measure(directory: Path, rollouts: int) -> dict[str, float]:
    """Robot-steps/s of ``PPO.learn`` over ``rollouts`` rollouts, and of its VecEnv alone."""
    config = stage_config(directory)
    env = VecNormalize(make_vec_env(config), norm_obs=False, norm_reward=True, gamma=config.gamma)
    model = make_model(config, env)
    warm_start(model, env, config)
    steps = rollouts * config.n_steps * env.num_envs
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
    return {"checkpoint": str(directory), "slots": env.num_envs, "steps": steps,
            "n_epochs": config.n_epochs, "batch_size": config.batch_size, "width": config.width,
            "net_arch": list(config.net_arch), "learn_steps_per_s": learn,
            "env_steps_per_s": alone}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", type=Path, nargs="+", default=[checkpoints.shipped()],
                   metavar="DIR", help="checkpoints timed; default the shipped")  # fmt: skip
    p.add_argument("--rollouts", type=int, default=2, help="PPO rollouts (and updates) timed")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_train.json"))
    args = p.parse_args()
    if args.rollouts < 1:
        p.error(f"--rollouts must be >= 1, got {args.rollouts}")
    torch.set_num_threads(1)
    rows = [measure(directory, args.rollouts) for directory in args.checkpoint]
    print(f"{'checkpoint':<32}{'slots':>6}{'epochs':>7}{'batch':>7}{'PPO.learn':>11}"
          f"{'VecEnv':>9}{'in PPO':>8}  (robot-steps/s)")  # fmt: skip
    for r in rows:
        share = 1 - r["learn_steps_per_s"] / r["env_steps_per_s"]
        print(f"{Path(r['checkpoint']).name:<32}{r['slots']:>6}{r['n_epochs']:>7}"
              f"{r['batch_size']:>7}{r['learn_steps_per_s']:>11,.0f}{r['env_steps_per_s']:>9,.0f}"
              f"{share:>8.0%}")  # fmt: skip
    print(f"wrote {write_json(args.out, {'rows': rows, **machine_meta()})}")


if __name__ == "__main__":
    main()
