"""``python -m baselines.ppo train``: train the shared PPO policy and write a checkpoint;
``python -m baselines.ppo imitate``: clone the ``mpc`` policy into a checkpoint that
``train --init`` fine-tunes."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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
    t.add_argument(
        "--validate",
        nargs="+",
        default=[],
        metavar="NAME",
        help="model selection over these scenes: every evaluation runs on each, and the "
        "best checkpoint is the one whose worst success is highest",
    )
    valued = [  # flag, type, default, metavar, help
        ("--timesteps", int, d.timesteps, "T", "robot-steps to train for"),
        ("--seed", int, d.seed, "S", "seeds PPO and every copy's episodes"),
        ("--copies", int, d.copies, "K", "copies of each scenario stepped side by side"),
        ("--eval-every", int, d.eval_every, "N", "steps between evaluations and checkpoints"),
        ("--eval-episodes", int, d.eval_episodes, "K", "validation episodes per evaluation"),
        ("--n-steps", int, d.n_steps, "N", "PPO's rollout length per robot slot"),
        ("--batch-size", int, d.batch_size, "B", "PPO's minibatch, at most the rollout"),
        ("--n-epochs", int, d.n_epochs, "E", "PPO's passes over each rollout"),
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
                        "random weights; the network flags default to its")  # fmt: skip
    t.add_argument("--curriculum", action="store_true",
                   help="train on the curriculum's levels (2-3 robots with 0-2 obstacles, "
                   "then 2-5 with 0-4, then 2-8 with 0-6), widened when the worst success "
                   "over the --validate scenes a level admits reaches --pass-rate; "
                   "not with --scenario")  # fmt: skip
    t.add_argument(
        "--pass-rate",
        type=float,
        default=None,
        metavar="P",
        help="with --curriculum: the success that widens a level; default 0.8",
    )
    network_flags(t, None)
    add_imitate(sub)
    return p


def network_flags(p: argparse.ArgumentParser, d: Any) -> None:
    """The flags of the network's shape; defaults from ``d`` (an ``ImitateConfig``), or
    ``None``: train's (the --init checkpoint's, else TrainConfig's)."""
    from baselines.ppo.extractor import EXTRACTORS

    def default(key: str) -> Any:
        if d is None:
            return None
        value = getattr(d.features, key) if key.startswith("nearest") else getattr(d, key)
        return list(value) if isinstance(value, tuple) else value

    def shown(key: str) -> str:
        return f"; default {default(key)}" if d is not None else ""

    p.add_argument(
        "--extractor",
        choices=EXTRACTORS,
        default=default("extractor"),
        help=f"features extractor (flat: the shipped MLP){shown('extractor')}",
    )
    p.add_argument(
        "--width",
        type=int,
        default=default("width"),
        metavar="W",
        help=f"embedding width of deepsets / attention{shown('width')}",
    )
    p.add_argument(
        "--nearest-robots",
        type=int,
        default=default("nearest_robots"),
        metavar="K",
        help=f"robot slots of the features{shown('nearest_robots')}",
    )
    p.add_argument(
        "--nearest-obstacles",
        type=int,
        default=default("nearest_obstacles"),
        metavar="K",
        help=f"obstacle slots of the features{shown('nearest_obstacles')}",
    )
    p.add_argument(
        "--net-arch",
        type=int,
        nargs="+",
        default=default("net_arch"),
        metavar="N",
        help=f"hidden layer widths of the policy and value heads{shown('net_arch')}",
    )


def add_imitate(sub: Any) -> None:
    """The ``imitate`` subcommand's flags."""
    from baselines.ppo.cloning import ImitateConfig

    d = ImitateConfig()
    i = sub.add_parser("imitate", help="clone mpc's commands into a checkpoint (a warm start)")
    i.add_argument("--out", required=True, metavar="DIR", help="checkpoint directory")
    i.add_argument("--scenario", nargs="+", default=[], metavar="NAME",
                   help="scenarios to record on, in turn; default the mix: random-NrMo "
                        "(N 2-8, M 0-6), circle-N (N 2-8), crossing")  # fmt: skip
    i.add_argument(
        "--dataset", metavar="NPZ", help="fit on this recorded dataset instead of recording one"
    )
    i.add_argument(
        "--save-dataset",
        metavar="NPZ",
        help="where the recorded dataset goes; default DIR/dataset.npz",
    )
    valued = [
        ("--steps", int, d.steps, "N", "labelled robot-steps to record"),
        ("--workers", int, d.workers, "K", "recording processes"),
        ("--expert", str, d.expert, "POLICY", "the policy imitated"),
        ("--seed", int, d.seed, "S", "seeds the episodes, the weights and the batches"),
        ("--epochs", int, d.epochs, "E", "passes over the dataset"),
        ("--batch-size", int, d.batch_size, "B", "regression minibatch"),
        ("--learning-rate", float, d.learning_rate, "LR", "Adam's step size"),
        ("--validation", float, d.validation, "F", "fraction of episodes held out"),
        ("--eval-scenario", str, d.eval_scenario, "NAME", "where the result is evaluated"),
        ("--eval-episodes", int, d.eval_episodes, "K", "harness episodes of that (0: none)"),
    ]  # fmt: skip
    for flag, kind, default, metavar, text in valued:
        i.add_argument(flag, type=kind, default=default, metavar=metavar,
                       help=f"{text}; default {default}")  # fmt: skip
    i.add_argument("--quiet", action="store_true", help="no progress lines")
    network_flags(i, d)


def network(args: argparse.Namespace) -> dict[str, Any]:
    """TrainConfig's network fields from the flags; those not given from --init's
    checkpoint (so that ``train --init DIR`` fine-tunes DIR's network as it is)."""
    from baselines.ppo import checkpoint as checkpoints
    from baselines.ppo.extractor import extractor_of
    from baselines.ppo.features import FeatureConfig

    given = {"extractor": args.extractor, "width": args.width, "net_arch": args.net_arch,
             "nearest_robots": args.nearest_robots,
             "nearest_obstacles": args.nearest_obstacles}  # fmt: skip
    base, found = FeatureConfig(), {}
    if args.command == "train" and args.init is not None:
        try:
            start = checkpoints.load(args.init)
        except ValueError as err:  # "PPO checkpoint '…' does not exist", …
            from baselines.ppo.training import InitError

            raise InitError(f"--init: {err}") from err
        policy = start.model.policy
        base = start.features
        found = {"extractor": extractor_of(policy), "net_arch": list(policy.net_arch),
                 "width": policy.features_extractor_kwargs.get("width", 64)}  # fmt: skip
    value = {k: v if v is not None else found.get(k) for k, v in given.items()}
    slots = {k: value[k] for k in ("nearest_robots", "nearest_obstacles") if value[k] is not None}
    fields = {k: value[k] for k in ("extractor", "width", "net_arch") if value[k] is not None}
    return {"features": dataclasses.replace(base, **slots), **fields}


def curriculum_of(args: argparse.Namespace) -> Any:
    """The ``Curriculum`` of ``--curriculum`` / ``--pass-rate`` (``None`` without)."""
    from baselines.ppo.curriculum import Curriculum

    if not args.curriculum:
        return None
    return Curriculum() if args.pass_rate is None else Curriculum(pass_rate=args.pass_rate)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; 2 on bad arguments."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "imitate":
        return imitate_main(parser, args, argv)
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
    if args.curriculum and "--scenario" in argv:
        parser.error("--curriculum trains on its own levels: leave out --scenario")
    if args.pass_rate is not None and not args.curriculum:
        parser.error("--pass-rate is the curriculum's: give it with --curriculum")
    try:
        shape = network(args)
        config = TrainConfig(
            curriculum=curriculum_of(args),
            scenarios=tuple(args.scenario), eval_scenario=args.eval_scenario,
            validate=tuple(args.validate),
            timesteps=args.timesteps, seed=args.seed, copies=args.copies,
            eval_every=args.eval_every, eval_episodes=args.eval_episodes,
            n_steps=args.n_steps, n_epochs=args.n_epochs, batch_size=args.batch_size,
            learning_rate=args.learning_rate,
            anneal=args.anneal, collision_weight=args.collision_weight,
            shaping=Shaping(args.proximity_weight, args.obstacle_margin, args.robot_margin),
            normalize=args.normalize, single_agent=args.single_agent, others=args.others,
            init=args.init, **shape,
        )  # fmt: skip
    except InitError as err:  # as when training starts: exit 2 without the usage
        print(f"error: {err}", file=sys.stderr)
        return 2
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


def imitate_main(parser: argparse.ArgumentParser, args: argparse.Namespace,
                 argv: Sequence[str]) -> int:  # fmt: skip
    """``imitate``: record, fit, write the checkpoint; 2 on bad arguments."""
    from baselines.ppo.cloning import ImitateConfig, imitate
    from riskenv.results.lock import check_directory

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        parser.error(f"--out {args.out!r} exists and is not a directory")
    try:
        check_directory(out)
        config = ImitateConfig(
            steps=args.steps, scenarios=tuple(args.scenario), expert=args.expert,
            workers=args.workers, dataset=args.dataset, seed=args.seed, epochs=args.epochs,
            batch_size=args.batch_size, learning_rate=args.learning_rate,
            validation=args.validation, eval_scenario=args.eval_scenario,
            eval_episodes=args.eval_episodes, **network(args),
        )  # fmt: skip
    except ValueError as err:
        parser.error(str(err))
    command = f"python -m baselines.ppo {shlex.join(argv)}"
    log = None if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    try:
        imitate(config, out, command, args.save_dataset, log)
    except KeyboardInterrupt:
        print("interrupted; no checkpoint written", file=sys.stderr)
        return 130
    print(f"wrote the checkpoint to {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
