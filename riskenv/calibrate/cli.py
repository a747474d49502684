"""The command line of calibration, ``python -m riskenv.calibrate``
(:func:`riskenv.calibrate.calibration.run`).

Exit codes, as the harness's: 0; 1 when an episode failed (each is named on stderr
with its error, and left out of the coverage) or a write failed; 2 on bad arguments
(also a bad ``--out``, refused before any episode runs, or a directory another run
holds); 130 on Ctrl-C and 143 on SIGTERM, ``DIR`` keeping every finished episode's
samples for ``--resume``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from riskenv.backends.run import BACKENDS, DEFAULT_EPISODE_TIMEOUT_S, BackendUnavailable
from riskenv.calibrate.calibration import Calibration, run
from riskenv.evaluate.arguments import (
    alpha_arg,
    count_arg,
    scenario_settings,
    setting_arg,
    settings,
    timeout_arg,
)
from riskenv.evaluate.cli import guarded
from riskenv.results.dataset import DatasetError
from riskenv.results.lock import check_directory, check_fresh
from riskenv.results.report import print_failures


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m riskenv.calibrate``."""
    p = argparse.ArgumentParser(
        prog="python -m riskenv.calibrate",
        description="Measure the coverage of the policies' obstacle predictions: is α calibrated?",
    )
    p.add_argument("--policy", nargs="+", default=["mpc"], metavar="NAME",
                   help="policies exposing obstacle predictions (mpc, dmpc, rvo, rvo-risk); "
                   "default mpc")  # fmt: skip
    p.add_argument("--alpha", nargs="+", type=alpha_arg, default=[0.90, 0.95, 0.99],
                   metavar="A", help="levels in (0, 1); default 0.90 0.95 0.99")  # fmt: skip
    p.add_argument("--scenario", default="paper-3r2o", metavar="NAME", help="default paper-3r2o")
    p.add_argument("--seed", type=count_arg("seed", 0), metavar="S",
                   help="first seed; default the scenario's")  # fmt: skip
    p.add_argument("--episodes", type=count_arg("episodes"), default=100, metavar="K",
                   help="default 100")  # fmt: skip
    p.add_argument("--option", action="append", type=setting_arg("--option"),
                   metavar="KEY=VALUE", dest="policy_options",
                   help="a policy option (repeatable), for the policies that take it, e.g. "
                   "--option 'belief={model=\"cv\"}' for the paper's filter")  # fmt: skip
    p.add_argument("--set", action="append", type=setting_arg("--set"), metavar="FIELD=VALUE",
                   dest="settings", help="set a Scenario field (repeatable), as in "
                   "riskenv.evaluate, e.g. --set 'sensor={model=\"range_bearing\"}'")  # fmt: skip
    p.add_argument("--workers", type=count_arg("workers"), metavar="N")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--address", metavar="ADDR")
    p.add_argument("--episode-timeout", type=timeout_arg, metavar="SECONDS",
                   default=DEFAULT_EPISODE_TIMEOUT_S, help="an episode running longer is "
                   "stopped and left out as failed (EpisodeTimeout); default "
                   f"{DEFAULT_EPISODE_TIMEOUT_S:g}, 0 for no limit")  # fmt: skip
    p.add_argument("--out", metavar="DIR", help="stream each episode's samples to DIR as it "
                   "ends, then write calibration.json, .csv and .png there")  # fmt: skip
    p.add_argument("--resume", action="store_true", help="continue the run in --out DIR")
    p.add_argument("--overwrite", action="store_true", help="start --out DIR afresh")
    p.add_argument("--force-resume", action="store_true", help="--resume, even where DIR's "
                   "rows were made by other policy code, checkpoints or settings")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; returns the exit code (2 on bad arguments)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    options = settings(parser, "--option", args.policy_options)
    overrides = scenario_settings(parser, args.settings)
    args.resume = args.resume or args.force_resume
    for flag in ("resume", "overwrite"):
        if getattr(args, flag) and args.out is None:
            parser.error(f"--{flag} needs --out DIR, the directory of the run")
    if args.out is not None:
        try:  # up front: a bad --out fails before any episode, not after all of them
            check_directory(args.out)
            check_fresh(args.out, args.resume, args.overwrite)
        except ValueError as err:
            parser.error(str(err))

    def body() -> int:
        try:
            result = run(
                args.policy, args.alpha, args.scenario, args.seed, args.episodes,
                options=options, overrides=overrides, workers=args.workers, backend=args.backend,
                address=args.address, out=args.out, progress=not args.quiet,
                resume=args.resume, overwrite=args.overwrite, force_resume=args.force_resume,
                episode_timeout=args.episode_timeout,
            )  # fmt: skip
        except (ValueError, TypeError, ImportError, DatasetError, BackendUnavailable) as err:
            parser.error(str(err))
        return _report(result)

    return guarded(body, args.out)


def _report(result: Calibration) -> int:
    """Print the table, then each failed episode with its error; the exit code."""
    print(result.table(), flush=True)
    first = {}  # one row per policy run: its α rows share the samples
    for r in result.rows:
        first.setdefault(r["policy"], r["unscored_samples"])
    unscored = sum(first.values())
    if unscored:
        print(f"{unscored} predictions were not finite (an obstacle not tracked yet, or a "
              "policy's bad number) or had no valid covariance, and were not scored; see "
              "unscored_samples", file=sys.stderr)  # fmt: skip
    failed = [r for r in result.episodes if r.error]
    if failed:
        print_failures(failed)
        print(f"{len(failed)} episode(s) failed and were left out of the coverage",
              file=sys.stderr)  # fmt: skip
    return 1 if failed else 0
