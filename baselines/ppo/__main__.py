"""``python -m baselines.ppo train``: train the shared PPO policy and write a checkpoint."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from riskenv import scenarios


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m baselines.ppo``."""
    from baselines.ppo.training import TrainConfig

    d = TrainConfig()
    p = argparse.ArgumentParser(prog="python -m baselines.ppo", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train PPO and write a checkpoint directory")
    t.add_argument(
        "--scenario",
        nargs="+",
        default=list(d.scenarios),
        metavar="NAME",
        help=f"scenarios to train on, {d.copies} copies each (presets: "
        f"{', '.join(scenarios.names())}; families: {', '.join(scenarios.families())}); "
        f"default {' '.join(d.scenarios)}",
    )
    t.add_argument(
        "--eval-scenario",
        metavar="NAME",
        help="where the periodic evaluation runs; default the first --scenario",
    )
    t.add_argument(
        "--timesteps",
        type=int,
        default=d.timesteps,
        metavar="T",
        help=f"robot-steps to train for; default {d.timesteps}",
    )
    t.add_argument("--seed", type=int, default=d.seed, metavar="S", help=f"default {d.seed}")
    t.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="checkpoint directory (best by validation success; DIR/last the newest)",
    )
    t.add_argument(
        "--copies",
        type=int,
        default=d.copies,
        metavar="K",
        help=f"copies of each scenario stepped side by side; default {d.copies}",
    )
    t.add_argument(
        "--eval-every",
        type=int,
        default=d.eval_every,
        metavar="N",
        help=f"steps between evaluations and checkpoints; default {d.eval_every}",
    )
    t.add_argument(
        "--eval-episodes",
        type=int,
        default=d.eval_episodes,
        metavar="K",
        help=f"validation episodes per evaluation; default {d.eval_episodes}",
    )
    t.add_argument(
        "--normalize",
        action="store_true",
        help="VecNormalize the observations (statistics saved with the model)",
    )
    t.add_argument(
        "--single-agent",
        action="store_true",
        help="train one ego robot on riskenv/SingleRobotNav-v0, the others driven by --others",
    )
    t.add_argument(
        "--others",
        default=d.others,
        metavar="POLICY",
        help=f"with --single-agent: the policy of the other robots; default {d.others}",
    )
    t.add_argument("--tensorboard", metavar="DIR", help="also write TensorBoard logs to DIR")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; 2 on bad arguments."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    from baselines.ppo.training import TrainConfig, train

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        parser.error(f"--out {args.out!r} exists and is not a directory")
    try:
        config = TrainConfig(
            scenarios=tuple(args.scenario), eval_scenario=args.eval_scenario,
            timesteps=args.timesteps, seed=args.seed, copies=args.copies,
            eval_every=args.eval_every, eval_episodes=args.eval_episodes,
            normalize=args.normalize, single_agent=args.single_agent, others=args.others,
        )  # fmt: skip
    except ValueError as err:
        parser.error(str(err))
    command = shlex.join(["python -m baselines.ppo", *argv])
    try:
        train(config, out, command, progress=not args.quiet, tensorboard=args.tensorboard)
    except KeyboardInterrupt:
        print(f"interrupted; {out} holds the best checkpoint so far", file=sys.stderr)
        return 130
    print(f"wrote the checkpoint to {out} (curve: {out / 'curve.png'})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
