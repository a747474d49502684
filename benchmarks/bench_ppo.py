"""PPO speed: robot-steps per second while training, and acting time per robot per step.

    python benchmarks/bench_ppo.py [--steps 30000] [--max-steps 0] [--out FILE.json]

Training: ``PPO.learn`` for ``--steps`` robot-steps on the training VecEnv of each
setting (one slot per robot, 4 copies per scenario, the shipped checkpoint's
hyperparameters, one torch thread), without the periodic evaluation; ``env only`` is
the same VecEnv stepped with random actions, so ``update share`` is the part of the
time PPO's rollouts and gradient steps add. Acting: the shipped checkpoint through
:class:`~baselines.ppo.policy.PPOPolicy` for one closed-loop episode per preset (seed
7); each ``act`` call (features, belief updates, the network, the frame turn) is
timed and divided by the robots it served; ``net only`` is the network alone on a
batch of that many feature vectors.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import riskenv
from baselines.ppo.policy import PPOPolicy
from baselines.ppo.vec_env import RobotSlotsVecEnv, SlotMonitor
from riskenv.results.files import machine_meta, write_json

TRAINING = {"paper-3r2o": ("paper-3r2o",), "3 presets": ("paper-3r2o", "paper-5r2o", "paper-5r4o")}
ACTING = ("paper-3r2o", "paper-5r2o", "paper-5r4o", "circle-8")
COPIES = 4


def env_steps_per_s(names: tuple[str, ...], steps: int) -> float:
    """Robot-steps per second of the bare VecEnv under random actions."""
    venv = RobotSlotsVecEnv([riskenv.scenarios.get(n) for n in names for _ in range(COPIES)])
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    cycles = max(1, steps // venv.num_envs)
    start = time.perf_counter()
    for _ in range(cycles):
        venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)).astype(np.float32))
    return cycles * venv.num_envs / (time.perf_counter() - start)


def training_steps_per_s(names: tuple[str, ...], steps: int) -> tuple[float, int]:
    """Robot-steps per second of ``PPO.learn`` (the shipped settings) and the slot count."""
    venv = SlotMonitor(
        RobotSlotsVecEnv([riskenv.scenarios.get(n) for n in names for _ in range(COPIES)])
    )
    venv = VecNormalize(venv, norm_obs=False, norm_reward=True)
    config = PPOPolicy().checkpoint.meta["training"]["config"]
    model = PPO(
        "MlpPolicy", venv, seed=0, device="cpu", n_steps=config["n_steps"],
        batch_size=min(config["batch_size"], config["n_steps"] * venv.num_envs),
        n_epochs=config["n_epochs"], policy_kwargs={"net_arch": list(config["net_arch"])},
    )  # fmt: skip
    start = time.perf_counter()
    model.learn(steps)
    return model.num_timesteps / (time.perf_counter() - start), venv.num_envs


def acting(name: str, policy: PPOPolicy, max_steps: int) -> dict:
    """One closed-loop episode of the shipped policy on ``name``: µs per robot and step."""
    env = riskenv.parallel_env(name, **({"max_steps": max_steps} if max_steps else {}))
    obs, _ = env.reset(seed=7)
    policy.reset(env, 7)
    while env.agents:
        obs, *_ = env.step(policy.act(obs))
    times = np.array(policy.statistics()["solve_times_s"])
    n = env.scenario.n_robots
    batch = np.zeros((n, policy.checkpoint.features.size), np.float32)
    policy.actions(batch)  # warm
    start = time.perf_counter()
    for _ in range(200):
        policy.actions(batch)
    net = (time.perf_counter() - start) / 200 / n
    return {
        "scenario": name,
        "robots": n,
        "cycles": len(times),
        "us_per_robot_step": 1e6 * float(times.mean()),
        "p95_us_per_robot_step": 1e6 * float(np.percentile(times, 95)),
        "net_only_us_per_robot": 1e6 * net,
        "success": bool(env.episode_metrics().success),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30_000, help="robot-steps per training row")
    parser.add_argument("--max-steps", type=int, default=0, help="cap on acting cycles; 0: whole")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/bench_ppo.json"))
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    if args.max_steps < 0:
        parser.error(f"--max-steps must be >= 0, got {args.max_steps}")
    torch.set_num_threads(1)
    training = []
    print(f"{'training on':<12}{'slots':>6}{'steps/s':>9}{'env only':>10}{'update share':>14}")
    for label, names in TRAINING.items():
        rate, slots = training_steps_per_s(names, args.steps)
        env_rate = env_steps_per_s(names, args.steps)
        share = 1.0 - rate / env_rate
        training.append({"setting": label, "scenarios": list(names), "slots": slots,
                         "steps_per_s": rate, "env_only_steps_per_s": env_rate,
                         "update_share": share})  # fmt: skip
        print(f"{label:<12}{slots:>6}{rate:>9.0f}{env_rate:>10.0f}{share:>14.0%}")
    policy = PPOPolicy()
    rows = []
    print(f"\n{'acting on':<12}{'robots':>7}{'cycles':>7}{'µs/robot-step':>15}{'P95 µs':>8}"
          f"{'net only':>9}{'success':>8}")  # fmt: skip
    for name in ACTING:
        row = acting(name, policy, args.max_steps)
        rows.append(row)
        print(f"{name:<12}{row['robots']:>7}{row['cycles']:>7}{row['us_per_robot_step']:>15.1f}"
              f"{row['p95_us_per_robot_step']:>8.1f}{row['net_only_us_per_robot']:>9.1f}"
              f"{'yes' if row['success'] else 'no':>8}")  # fmt: skip
    meta = machine_meta(
        steps=args.steps,
        max_steps=args.max_steps,
        copies=COPIES,
        torch=torch.__version__,
        torch_threads=1,
    )
    write_json(args.out, {"benchmark": "ppo", "meta": meta, "training": training, "acting": rows})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
