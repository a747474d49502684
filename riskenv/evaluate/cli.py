"""The command line of the harness, ``python -m riskenv.evaluate`` (``riskenv-evaluate``).

Parses and checks the options (``parser.error``, exit 2, naming a bad value), then
runs :func:`riskenv.evaluate.execute`; see :mod:`riskenv.evaluate` for the exit codes.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shlex
import signal
import sys
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import replace
from typing import Any

from riskenv.backends.run import (
    BACKENDS,
    DEFAULT_EPISODE_TIMEOUT_S,
    VIDEO_HINT,
    BackendUnavailable,
    require_imageio,
)
from riskenv.envs import registry
from riskenv.evaluate.arguments import (
    alpha_arg,
    count_arg,
    scenario_settings,
    setting_arg,
    settings,
    timeout_arg,
)
from riskenv.evaluate.evaluation import Evaluation
from riskenv.evaluate.execution import execute, save
from riskenv.results.dataset import DatasetError
from riskenv.results.lock import check_directory, check_fresh, locked
from riskenv.results.report import print_failures
from riskenv.results.table import COLUMNS_OPTION, check_columns
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.scenario import MAX_STEPS_CEILING
from riskenv.sim.render import display_problem
from riskenv.sweep import file as sweeps


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the harness runs so that it stops as on Ctrl-C."""


def _terminate(signum: int, frame: object) -> None:
    _TERMINATED.append(signum)
    raise Terminated


_TERMINATED: list[int] = []
"""The SIGTERMs received, as Ray's waits turn :class:`Terminated` into a plain
``KeyboardInterrupt``."""


TEXT_FLAGS = ("policy", "scenario", "checkpoint", "sweep", "address", "out", "video")
"""Options whose values must not be empty (nor only spaces)."""


def _check_text(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``parser.error`` (exit 2) for an empty value of a :data:`TEXT_FLAGS` option."""
    for name in TEXT_FLAGS:
        value = getattr(args, name)
        for text in value if isinstance(value, list) else [value]:
            if text is not None and not text.strip():
                parser.error(f"--{name} must not be empty, got {text!r}")


def _families_help() -> str:
    """The scenario families with an example each, for ``--help``."""
    shown = ", ".join(f"{f} (e.g. {scenarios.example(f)})" for f in scenarios.families())
    return f"families: {shown}"


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m riskenv.evaluate``."""
    script = os.path.basename(sys.argv[0]) if sys.argv else ""
    p = argparse.ArgumentParser(
        prog=script if script == "riskenv-evaluate" else "python -m riskenv.evaluate",
        description="Evaluate policies on riskenv scenarios and print the paper's table.",
        epilog=(
            f"Scenarios: presets {', '.join(scenarios.names())}; {_families_help()}. "
            "Example: --scenario random-8r6o --set sigma_meas=0.5 --policy mpc "
            "--option horizon=12 --episodes 20"
        ),
    )
    registered = ", ".join(registry.known()) or "none"
    options: list[tuple[str, dict[str, Any]]] = [
        ("--policy", dict(nargs="+", metavar="NAME",
            help=f"registered names ({registered}) or package.module:ClassName; default mpc")),
        ("--alpha", dict(nargs="+", type=alpha_arg, metavar="A",
            help="risk coefficients in (0, 1), one row each; default 0.95")),
        ("--scenario", dict(metavar="NAME",
            help=f"presets: {', '.join(scenarios.names())}; {_families_help()}; "
            "default paper-3r2o")),
        ("--set", dict(action="append", type=setting_arg("--set"), metavar="FIELD=VALUE",
            dest="settings", help="set a Scenario field (repeatable), e.g. --set "
            "sigma_meas=0.5; the scenario is then named by it, paper-3r2o[sigma_meas=0.5]")),
        ("--option", dict(action="append", type=setting_arg("--option"), metavar="KEY=VALUE",
            dest="policy_options", help="a keyword option of the policies that take it "
            "(repeatable), e.g. --option horizon=12; the row is then mpc[horizon=12]")),
        ("--seed", dict(type=count_arg("seed", 0), metavar="S",
            help="first seed; default the scenario's (7 for the paper presets)")),
        ("--episodes", dict(type=count_arg("episodes"), metavar="K",
            help="episodes per row, seeds S … S+K−1; default 1")),
        ("--checkpoint", dict(metavar="PATH", help="for the policies that load one (ppo): "
            "the checkpoint directory; default the checkpoint shipped in the package")),
        ("--sweep", dict(metavar="FILE", help="a TOML grid of policies (with options), "
            "alphas, scenarios and seeds, instead of the five options above; see "
            "examples/sweep.toml")),
        ("--max-steps", dict(type=count_arg("max-steps", 1, MAX_STEPS_CEILING), metavar="N",
            help="override the scenario's episode limit (control steps), e.g. for a smoke "
            f"test; at most {MAX_STEPS_CEILING:,}")),
        ("--episode-timeout", dict(type=timeout_arg, metavar="SECONDS",
            default=DEFAULT_EPISODE_TIMEOUT_S, help="an episode running longer is stopped and "
            f"recorded with the error EpisodeTimeout; default {DEFAULT_EPISODE_TIMEOUT_S:g}, "
            "0 for no limit; with one worker a call that never returns cannot be stopped "
            "(use --workers 2)")),
        ("--workers", dict(type=count_arg("workers"), metavar="N",
            help="processes (local; default 1) or CPUs of a Ray started for the run "
            "(default all)")),
        ("--backend", dict(choices=BACKENDS, default="local", help="processes or Ray tasks")),
        ("--address", dict(metavar="ADDR", help="with --backend ray: an existing Ray cluster, "
                           "host:port or ray://host:port; none or 'local': a new local Ray "
                           "for the run (RAY_ADDRESS is ignored, with a notice)")),
        ("--out", dict(metavar="DIR", help="append each episode to DIR/episodes.csv (and "
            "DIR/trajectories/*.npz) as it finishes; then summary.csv and results.json")),
        ("--resume", dict(action="store_true", help="skip the episodes DIR/episodes.csv holds")),
        ("--overwrite", dict(action="store_true", help="replace an existing DIR/episodes.csv")),
        ("--force-resume", dict(action="store_true", help="--resume, even where DIR's rows "
            "were made by other policy code, checkpoints or settings (refused otherwise)")),
        ("--plot", dict(action="store_true", help="also write the figures (PNG) to --out DIR")),
        ("--render", dict(choices=["human"], help="show the run in a window")),
        ("--video", dict(metavar="FILE", help=f"record the run to FILE ({VIDEO_HINT})")),
        ("--quiet", dict(action="store_true", help="no progress bar")),
        ("--columns", COLUMNS_OPTION),
    ]  # fmt: skip
    for flag, kwargs in options:
        p.add_argument(flag, **kwargs)
    return p


def _check_files(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``parser.error`` (exit 2) for --plot or --resume without a usable --out DIR."""
    args.resume = args.resume or args.force_resume
    for flag in ("plot", "resume", "overwrite"):
        if getattr(args, flag) and args.out is None:
            parser.error(f"--{flag} needs --out DIR, the directory of the results")
    if args.resume and args.overwrite:
        parser.error("--resume and --overwrite contradict each other: continue the run "
                     "in --out DIR, or start it afresh, not both")  # fmt: skip
    if args.out is None:
        return
    try:
        check_directory(args.out)
        check_fresh(args.out, args.resume, args.overwrite)
    except ValueError as err:
        parser.error(str(err))


def _config(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Evaluation:
    """The run's settings from ``args``; ``parser.error`` (exit 2) naming a bad value."""
    flags = {"--policy": args.policy, "--alpha": args.alpha, "--scenario": args.scenario,
             "--seed": args.seed, "--episodes": args.episodes,
             "--checkpoint": args.checkpoint, "--option": args.policy_options}  # fmt: skip
    given = [flag for flag, value in flags.items() if value is not None]
    if args.sweep is not None and given:
        parser.error(f"--sweep FILE gives the grid; leave out {', '.join(given)}")
    overrides = _overrides(parser, args)
    policy_options = settings(parser, "--option", args.policy_options)
    try:
        if args.sweep is not None:
            grid: dict[str, Any] = {"sweep": sweeps.load(args.sweep)}
        else:
            options = {} if args.checkpoint is None else {"checkpoint": args.checkpoint}
            if "checkpoint" in policy_options and options:
                parser.error("give the checkpoint once: --checkpoint or --option checkpoint=")
            options.update(policy_options)
            grid = dict(policies=tuple(args.policy or ["mpc"]), alphas=tuple(args.alpha or [0.95]),
                        scenario=args.scenario or "paper-3r2o", seed=args.seed,
                        episodes=args.episodes or 1, options=options)  # fmt: skip
        config = Evaluation(
            **grid, overrides=overrides,
            workers=args.workers, render=args.render, video=args.video,
            backend=args.backend, address=args.address, episode_timeout=args.episode_timeout,
        )  # fmt: skip
        if args.video is not None:
            require_imageio()
    except (ValueError, TypeError, ImportError) as err:  # a policy's own type check too
        parser.error(str(err))
    return config


def _overrides(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """The Scenario fields of ``--set`` and ``--max-steps``; exit 2 naming an unknown or
    contradictory field."""
    overrides = scenario_settings(parser, args.settings)
    if args.max_steps is not None:
        if "max_steps" in overrides and overrides["max_steps"] != args.max_steps:
            parser.error(
                f"--max-steps {args.max_steps} and --set max_steps={overrides['max_steps']} "
                "disagree; give one"
            )
        overrides["max_steps"] = args.max_steps
    return overrides  # values are checked by the scenario itself, in _config


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (2 on bad arguments, via ``parser.error``).

    The current directory is importable for ``module:Class`` policies, as under
    ``python -m`` (so the installed ``riskenv-evaluate`` script finds them too).
    SIGTERM stops the run as Ctrl-C does (exit 143, 130 for Ctrl-C), keeping every
    finished episode. An operating-system error while writing (a full disk, a
    directory made read-only) is a message naming it, exit 1.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_text(parser, args)
    _check_files(parser, args)
    check_columns(parser, args)
    if args.render == "human" and importlib.util.find_spec("pygame") is None:
        parser.error("--render human needs pygame: pip install 'riskenv[render]'")
    config = _config(parser, args)
    if args.render == "human" and (problem := display_problem()):
        parser.error(f"--render human needs a screen, but {problem}; record the run with "
                     "--video FILE instead")  # fmt: skip
    command = f"{parser.prog} {shlex.join(argv)}".rstrip()
    return guarded(lambda: _run(parser, args, config, command), args.out)


def guarded(body: Callable[[], int], out: str | None) -> int:
    """``body()``'s exit code, with SIGTERM stopping it as Ctrl-C does: 130 interrupted,
    143 terminated (a line on stderr saying that ``out``/episodes.csv keeps the
    finished episodes); an operating-system error (a full disk) a message naming it,
    exit 1. The handlers are restored after."""
    _TERMINATED.clear()
    previous = signal.signal(signal.SIGTERM, _terminate)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)  # even if ignored
    try:
        return body()
    except KeyboardInterrupt as err:
        kept = f"; {out}/episodes.csv keeps the finished episodes (--resume)"
        terminated = isinstance(err, Terminated) or bool(_TERMINATED)
        what = "terminated" if terminated else "interrupted"
        print(f"{what}{kept if out else ''}", file=sys.stderr)
        return 143 if terminated else 130
    except OSError as err:
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        kept = f"{out}/episodes.csv keeps the finished episodes (--resume continues)"
        print(f"error: {err.strerror or err}{where}; {kept if out else 'no --out'}",
              file=sys.stderr)  # fmt: skip
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def _run(
    parser: argparse.ArgumentParser, args: argparse.Namespace, config: Evaluation, command: str
) -> int:
    """Run, print and save; the exit code. Holds the --out lock from start to end."""
    try:
        with locked(args.out) if args.out is not None else nullcontext():
            results = execute(config, args.out, not args.quiet, command, resume=args.resume,
                              overwrite=args.overwrite, force_resume=args.force_resume)  # fmt: skip
            print(
                results.table(args.columns), flush=True
            )  # first, so that a failing save loses nothing
            if args.out is not None:
                files = save(results, args.out, args.plot)
                results = replace(results, files=tuple(files))
    except (DatasetError, BackendUnavailable) as err:  # another run's DIR; a DIR it cannot
        parser.error(str(err))  # continue; a Ray address that does not answer
    print_failures(results.episodes)
    if args.out is not None:
        print(f"ran {len(results.outcomes)} episodes; wrote to {args.out}", file=sys.stderr)
    return 1 if any(r.error for r in results.episodes) else 0
