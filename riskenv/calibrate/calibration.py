"""Is α calibrated? Coverage of every policy's obstacle predictions, against ground truth.

    python -m riskenv.calibrate --policy mpc dmpc --alpha 0.90 0.95 0.99 \\
        --scenario paper-5r4o --episodes 100 --seed 2000 --workers 2 --out DIR

runs the closed loop of each policy (with each α, for policies that take one; once,
scored at every α, for the others) on the seeds S … S+K−1 and, at every control cycle,
robot, obstacle and horizon step k, checks whether the true position at t + kΔt lies
inside κ(α)·σ_max,k of the predicted mean (the paper's disc, §3.4) and inside the
α-ellipse of the full covariance (Mahalanobis). The maths and the categories are in
:mod:`riskenv.calibrate.coverage`; predictions come through the protocol of
:func:`riskenv.policy.obstacle_predictions`; ground truth, manoeuvres included, from
the episode record. Writes ``DIR/calibration.json``, ``DIR/calibration.csv`` and
``DIR/calibration.png`` (reliability diagram and coverage against k). ``--set
FIELD=VALUE`` (repeatable) sets a Scenario field as in ``riskenv.evaluate``, e.g.
``--set 'sensor={model="range_bearing"}'``; the scenario is then named by it.

``calibration.json``: ``{"schema": 1, "rows": [...], "meta": {...}}``. Each row:
``policy``, ``scenario``, ``alpha``, ``episodes``, ``samples``, ``coverage`` and
``coverage_ci95`` ([low, high]), the same for ``coverage_first_cycles``,
``coverage_after_warmup``, ``coverage_after_manoeuvre`` and
``coverage_undisturbed`` (each with ``samples_<category>``), ``by_step`` (coverage per
k = 1 … N), all of these again prefixed ``mahalanobis_`` for the ellipse,
``manoeuvres`` (events per kind over the episodes), ``episodes_with_collision`` and
``failed_episodes``. ``calibration.csv`` holds the scalar columns.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from riskenv.backends.run import BACKENDS, make_backend, run_tasks
from riskenv.calibrate import coverage
from riskenv.checks import check_alpha, check_count
from riskenv.envs import registry
from riskenv.episodes.records import EpisodeOutcome, EpisodeTask
from riskenv.evaluate.arguments import alpha_arg, count_arg, setting_arg, settings
from riskenv.results.files import atomic_write, csv_line, machine_meta, write_json
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.scenario import Scenario, unknown_fields
from riskenv.sim.obstacles import MANOEUVRES
from riskenv.sweep.file import PolicyEntry

RESAMPLES = 1000
"""Bootstrap resamples of the episodes for each 95% interval."""

SUMMARY = coverage.CATEGORIES
NAMES = {"all": "coverage", **{c: f"coverage_{c}" for c in SUMMARY[1:]}}


@dataclass(frozen=True)
class Calibration:
    """The rows of a calibration run (see the module docstring) and where they went."""

    rows: list[dict[str, Any]]
    files: tuple[Path, ...] = ()

    def table(self) -> str:
        """A Markdown table of the disc coverage (and the ellipse's, after warm-up)."""
        head = (
            "Policy", "Scenario", "α", "Samples", "Coverage", "First 5 cycles",
            "After warm-up", "After manoeuvre", "Undisturbed", "Ellipse after warm-up",
        )  # fmt: skip
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in self.rows:
            cells = [r["policy"], r["scenario"], f"{r['alpha']:.2f}", str(r["samples"])]
            for key in (
                "coverage",
                *(NAMES[c] for c in SUMMARY[1:]),
                "mahalanobis_coverage_after_warmup",
            ):
                lo, hi = r[f"{key}_ci95"]
                cells.append(f"{r[key]:.3f} [{lo:.3f}, {hi:.3f}]" if r[key] == r[key] else "—")
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


def _check(policies: Sequence[str], alphas: Sequence[float], scenario: Scenario) -> None:
    """Fail before running anything: α, the scenario's obstacles, the protocol."""
    for a in alphas:
        check_alpha(a)
    if not alphas:
        raise ValueError("give at least one alpha")
    if not policies:
        raise ValueError("give at least one policy")
    if scenario.n_obstacles < 1:
        raise ValueError(
            f"scenario {scenario.name!r} has no obstacles: calibration needs n_obstacles >= 1"
        )
    for spec in policies:
        factory = registry.load(spec)  # "unknown policy 'x'; known policies: …"
        if not callable(getattr(factory, "obstacle_predictions", None)):
            raise ValueError(
                f"policy {spec!r} does not expose obstacle predictions (it needs a method "
                "obstacle_predictions(), see riskenv.policy.obstacle_predictions); "
                "policies that do: " + ", ".join(_predicting())
            )


def _predicting() -> list[str]:
    out = []
    for name in registry.known():
        try:
            if callable(getattr(registry.load(name), "obstacle_predictions", None)):
                out.append(name)
        except Exception:  # a policy whose extra is not installed
            continue
    return out


def run(
    policies: Sequence[str] | str = ("mpc",),
    alphas: Sequence[float] | float = (0.90, 0.95, 0.99),
    scenario: str | Scenario = "paper-3r2o",
    seed: int | None = None,
    episodes: int = 100,
    *,
    options: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    out: str | Path | None = None,
    progress: bool = False,
) -> Calibration:
    """Measure the coverage of ``policies`` on ``scenario``; see the module docstring.

    ``options`` go to every policy that takes them, e.g. ``{"belief": {"model": "cv"}}``
    for the paper's filter; an option that none of them takes is an error.
    Rows are ordered by policy, then α.
    """
    policies = (policies,) if isinstance(policies, str) else tuple(policies)
    alphas = (alphas,) if isinstance(alphas, int | float) else tuple(alphas)
    sc = scenarios.get(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(sc, Scenario):
        raise ValueError(f"scenario must be a name or a Scenario, got {scenario!r}")
    if overrides:
        unknown = unknown_fields(overrides, "--set field")
        if unknown:
            raise ValueError(unknown)
        if "name" in overrides:
            raise ValueError("--set name: a scenario's name follows from its settings")
        sc = scenarios.overridden(sc, overrides)
    _check(policies, alphas, sc)
    for key in options or {}:
        if key == "alpha":
            raise ValueError("alpha is set by alphas (--alpha), not by options")
        if not any(registry.accepts(spec, key) for spec in policies):
            raise ValueError(f"none of the policies {', '.join(policies)} takes option {key!r}")
    check_count("episodes", episodes)
    first = sc.seed if seed is None else check_count("seed", seed, low=0)
    seeds = range(first, first + episodes)
    groups: list[tuple[PolicyEntry, float | None]] = []
    tasks: list[EpisodeTask] = []
    for spec in policies:
        given = {k: v for k, v in (options or {}).items() if registry.accepts(spec, k)}
        entry = PolicyEntry(spec, given)  # named mpc[belief={model="cv"}] with options
        runs: list[float | None] = list(alphas) if registry.accepts(spec, "alpha") else [None]
        for a in runs:
            groups.append((entry, a))
            tasks += [
                EpisodeTask(spec, a, sc, s, options=entry.options, label=entry.label,
                            predictions=True)
                for s in seeds
            ]  # fmt: skip
    backend = make_backend(backend, workers, address)
    outcomes = run_tasks(backend, tasks, lambda o: None, progress=progress)
    rows = []
    for g, (entry, a) in enumerate(groups):
        chunk = outcomes[g * episodes : (g + 1) * episodes]
        rows += summarise(entry.label, sc.name, chunk, [a] if a is not None else list(alphas))
    files = save(rows, Path(out)) if out is not None else ()
    return Calibration(rows, tuple(files))


def summarise(
    policy: str, scenario: str, outcomes: Sequence[EpisodeOutcome], alphas: Sequence[float]
) -> list[dict[str, Any]]:
    """One row per α of ``outcomes``, the episodes of one policy run."""
    good = [o for o in outcomes if not o.record.error and o.trajectory is not None]
    samples = [
        coverage.episode_samples(
            o.predictions, o.trajectory["obstacles"], o.trajectory["manoeuvres"]
        )
        for o in good
    ]
    horizon = max((int(s.step.max()) for s in samples if s.size), default=1)
    counts = coverage.CoverageCounts.of(samples, [coverage.radius(a) for a in alphas], horizon)
    weights = coverage.bootstrap_weights(len(good), RESAMPLES) if good else np.zeros((0, 0))
    kinds: Counter[str] = Counter()
    for o in good:
        flags = o.trajectory["manoeuvres"]
        for bit, name in MANOEUVRES.items():
            kinds[name] += int(np.count_nonzero(flags & bit))
    measures = (("disc", ""), ("mahalanobis", "mahalanobis_"))
    n_alphas = len(alphas)
    # per measure and category, the coverage (A,) and its interval (A, 2), once for all α
    summary = {
        (measure, category): (
            counts.coverage(measure, category) if good else np.full(n_alphas, np.nan),
            coverage.interval(counts, measure, category, weights)
            if good
            else np.full((n_alphas, 2), np.nan),
        )
        for measure, _ in measures
        for category in SUMMARY
    }
    by_step = {measure: counts.by_step(measure) for measure, _ in measures}
    rows = []
    for a_index, alpha in enumerate(alphas):
        row: dict[str, Any] = {
            "policy": policy,
            "scenario": scenario,
            "alpha": float(alpha),
            "episodes": len(outcomes),
            "samples": counts.samples("all"),
        }
        for measure, prefix in measures:
            for category in SUMMARY:
                key = prefix + NAMES[category]
                value, ci = summary[measure, category]
                row[key] = float(value[a_index])
                row[f"{key}_ci95"] = [float(ci[a_index, 0]), float(ci[a_index, 1])]
                if not prefix:
                    row[f"samples_{category}"] = counts.samples(category)
            row[f"{prefix}by_step"] = [float(v) for v in by_step[measure][:, a_index]]
        row["manoeuvres"] = dict(kinds)
        row["episodes_with_collision"] = sum(o.record.collisions > 0 for o in good)
        row["failed_episodes"] = len(outcomes) - len(good)
        rows.append(row)
    return rows


def csv_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The scalar columns of the rows (intervals as ``_low``/``_high``), in row order."""
    columns: list[str] = []
    for key, value in rows[0].items() if rows else ():
        if isinstance(value, list) and key.endswith("_ci95"):
            columns += [f"{key}_low", f"{key}_high"]
        elif not isinstance(value, list | dict):
            columns.append(key)
    return columns


def save(rows: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """calibration.json, calibration.csv and calibration.png in ``out``, each atomically."""
    out.mkdir(parents=True, exist_ok=True)
    meta = machine_meta(
        command=" ".join(sys.orig_argv),
        resamples=RESAMPLES,
        warmup_cycles=coverage.WARMUP,
        manoeuvre_window=coverage.MANOEUVRE_WINDOW,
    )
    files = [write_json(out / "calibration.json", {"schema": 1, "rows": list(rows), "meta": meta})]
    columns = csv_columns(rows)

    def cells(row: dict[str, Any]) -> list[Any]:
        flat = dict(row)
        for key, value in row.items():
            if isinstance(value, list) and key.endswith("_ci95"):
                flat[f"{key}_low"], flat[f"{key}_high"] = value
        return [flat[c] for c in columns]

    text = csv_line(columns) + "".join(csv_line(cells(r)) for r in rows)
    files.append(atomic_write(out / "calibration.csv", lambda f: f.write(text)))
    from riskenv.calibrate.figure import reliability_figure
    from riskenv.results.plots import save_png

    files.append(save_png(reliability_figure(rows), out / "calibration.png"))
    return files


# ---------------------------------------------------------------------------- command line


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m riskenv.calibrate``."""
    p = argparse.ArgumentParser(
        prog="python -m riskenv.calibrate",
        description="Measure the coverage of the policies' obstacle predictions: is α calibrated?",
    )
    p.add_argument(
        "--policy",
        nargs="+",
        default=["mpc"],
        metavar="NAME",
        help="policies exposing obstacle predictions (mpc, dmpc, rvo, rvo-risk); default mpc",
    )
    p.add_argument(
        "--alpha",
        nargs="+",
        type=alpha_arg,
        default=[0.90, 0.95, 0.99],
        metavar="A",
        help="levels in (0, 1); default 0.90 0.95 0.99",
    )
    p.add_argument("--scenario", default="paper-3r2o", metavar="NAME", help="default paper-3r2o")
    p.add_argument(
        "--seed", type=count_arg("seed", 0), metavar="S", help="first seed; default the scenario's"
    )
    p.add_argument(
        "--episodes", type=count_arg("episodes"), default=100, metavar="K", help="default 100"
    )
    p.add_argument(
        "--option",
        action="append",
        type=setting_arg("--option"),
        metavar="KEY=VALUE",
        dest="policy_options",
        help="a policy option (repeatable), for the policies "
        "that take it, e.g. --option 'belief={model=\"cv\"}' for the paper's filter",
    )
    p.add_argument(
        "--set",
        action="append",
        type=setting_arg("--set"),
        metavar="FIELD=VALUE",
        dest="settings",
        help="set a Scenario field (repeatable), as in riskenv.evaluate, e.g. "
        "--set 'sensor={model=\"range_bearing\", p_miss=0.1}'",
    )
    p.add_argument("--workers", type=count_arg("workers"), metavar="N")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--address", metavar="ADDR")
    p.add_argument("--out", metavar="DIR", help="write calibration.json, .csv and .png there")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; returns the exit code (2 on bad arguments)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    options = settings(parser, "--option", args.policy_options)
    overrides = settings(parser, "--set", args.settings)
    try:
        result = run(
            args.policy,
            args.alpha,
            args.scenario,
            args.seed,
            args.episodes,
            options=options,
            overrides=overrides,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            out=args.out,
            progress=not args.quiet,
        )
    except (ValueError, ImportError) as err:
        parser.error(str(err))
    print(result.table())
    failed = sum(r["failed_episodes"] for r in result.rows)
    if failed:
        print(f"{failed} episode(s) failed and were left out", file=sys.stderr)
    return 1 if failed else 0
