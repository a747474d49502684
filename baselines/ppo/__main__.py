"""``python -m baselines.ppo train``: train the shared PPO policy and write a checkpoint."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from riskenv.scenarios import presets as scenarios


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m baselines.ppo``."""
    from baselines.ppo.training import TrainConfig

    d, s = TrainConfig(), TrainConfig().shaping
    p = argparse.ArgumentParser(prog="python -m baselines.ppo", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train PPO and write a checkpoint directory")
    known = f"presets: {', '.join(scenarios.names())}; families: {', '.join(scenarios.families())}"
    t.add_argument(
        "--scenario",
        nargs="+",
        default=list(d.scenarios),
        metavar="NAME",
        help=f"scenarios to train on ({known}); default {' '.join(d.scenarios)}",
    )
    t.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="checkpoint directory (best by validation success; DIR/last the newest)",
    )
    t.add_argument(
        "--eval-scenario",
        metavar="NAME",
        help="where the periodic evaluation runs; default the first --scenario",
    )
    valued = [  # flag, type, default, metavar, help
        ("--timesteps", int, d.timesteps, "T", "robot-steps to train for"),
        ("--seed", int, d.seed, "S", "seeds PPO and every copy's episodes"),
        ("--copies", int, d.copies, "K", "copies of each scenario stepped side by side"),
        ("--eval-every", int, d.eval_every, "N", "steps between evaluations and checkpoints"),
        ("--eval-episodes", int, d.eval_episodes, "K", "validation episodes per evaluation"),
        ("--n-steps", int, d.n_steps, "N", "PPO's rollout length per robot slot"),
        ("--batch-size", int, d.batch_size, "B", "PPO's minibatch, at most the rollout"),
        ("--learning-rate", float, d.learning_rate, "LR", "PPO's step size"),
        ("--collision-weight", float, d.collision_weight, "C", "reward per step of contact"),
        ("--proximity-weight", float, s.weight, "W", "training-only penalty near others (0: off)"),
        ("--obstacle-margin", float, s.obstacle_margin, "M", "margin (m) around obstacles"),
        ("--robot-margin", float, s.robot_margin, "M", "margin (m) around robots"),
        ("--others", str, d.others, "POLICY", "with --single-agent: the others' policy"),
    ]  # fmt: skip
    for flag, kind, default, metavar, text in valued:
        t.add_argument(flag, type=kind, default=default, metavar=metavar,
                       help=f"{text}; default {default}")  # fmt: skip
    switches = [
        ("--normalize", "VecNormalize the observations (statistics saved with the model)"),
        ("--single-agent", "train one ego robot on riskenv/SingleRobotNav-v0, the others "
                           "driven by --others"),
        ("--quiet", "no progress bar"),
    ]  # fmt: skip
    for flag, text in switches:
        t.add_argument(flag, action="store_true", help=text)
    t.add_argument("--anneal", action=argparse.BooleanOptionalAction, default=d.anneal,
                   help="decay the learning rate linearly to 0 over the run")  # fmt: skip
    t.add_argument("--tensorboard", metavar="DIR", help="also write TensorBoard logs to DIR")
    t.add_argument("--init", metavar="CHECKPOINT",
                   help="start from this checkpoint's network (fine-tuning) instead of "
                        "random weights")  # fmt: skip
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; 2 on bad arguments."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    from baselines.ppo.shaping import Shaping
    from baselines.ppo.training import InitError, TrainConfig, train
    from riskenv.results.lock import check_directory

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        parser.error(f"--out {args.out!r} exists and is not a directory")
    try:  # before training, not at its first save
        check_directory(out)
    except ValueError as err:
        parser.error(str(err))
    try:
        config = TrainConfig(
            scenarios=tuple(args.scenario), eval_scenario=args.eval_scenario,
            timesteps=args.timesteps, seed=args.seed, copies=args.copies,
            eval_every=args.eval_every, eval_episodes=args.eval_episodes,
            n_steps=args.n_steps, batch_size=args.batch_size, learning_rate=args.learning_rate,
            anneal=args.anneal, collision_weight=args.collision_weight,
            shaping=Shaping(args.proximity_weight, args.obstacle_margin, args.robot_margin),
            normalize=args.normalize, single_agent=args.single_agent, others=args.others,
            init=args.init,
        )  # fmt: skip
    except ValueError as err:
        parser.error(str(err))
    command = f"python -m baselines.ppo {shlex.join(argv)}"
    try:
        train(config, out, command, progress=not args.quiet, tensorboard=args.tensorboard)
    except InitError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted; {out} holds the best checkpoint so far", file=sys.stderr)
        return 130
    print(f"wrote the checkpoint to {out} (curve: {out / 'curve.png'})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
