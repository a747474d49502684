"""Figures of an evaluation: the trajectory figure (paper Fig. 2), and per scenario the
α trade-off and the comparison of policies (also drawn from files, :mod:`riskenv.report`).

matplotlib draws on its Agg canvas directly (no pyplot, so no global backend switch and
no window); reads results, changes nothing. Files are PNGs written atomically.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle as DiscPatch
from matplotlib.patches import Rectangle

from riskenv.columns import figure_columns
from riskenv.episodes import EpisodeOutcome, EpisodeRecord
from riskenv.overlays import Circle, Polyline, Shape
from riskenv.render import OBSTACLE_COLOR, PALETTE
from riskenv.results import Results, atomic_write, episode_stem, slug

if TYPE_CHECKING:
    from riskenv.scenario import Scenario

TRADEOFF_PANELS: tuple[tuple[str, str], ...] = tuple((c.key, c.header) for c in figure_columns())
"""(key, label) of each panel: the columns of the metric spec marked ``figure``."""


def _rgb(color: Sequence[int]) -> tuple[float, float, float]:
    r, g, b = (c / 255 for c in color)
    return (r, g, b)


def trajectory_figure(
    outcome: EpisodeOutcome, scenario: Scenario, title: str | None = None
) -> Figure:
    """Robots' paths (coloured, start discs, goals as crosses), obstacles' paths (grey)
    and the shapes the policy offered at the start, e.g. inflated safety discs (dashed).
    """
    traj = outcome.trajectory
    if traj is None:
        raise ValueError(f"episode seed {outcome.record.seed} has no trajectory to plot")
    fig = Figure(figsize=(6.4, 6.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    width, height = scenario.workspace
    ax.add_patch(Rectangle((0, 0), width, height, fill=False, edgecolor="black"))
    grey = _rgb(OBSTACLE_COLOR)
    for j in range(traj["obstacles"].shape[1]):
        path = traj["obstacles"][:, j]
        ax.plot(*path.T, color=grey, lw=1.5, label="obstacle paths" if j == 0 else None)
        ax.add_patch(DiscPatch(path[0], scenario.obstacle_radius, color=grey, alpha=0.5))
    for i in range(traj["robots"].shape[1]):
        color = _rgb(PALETTE[i % len(PALETTE)])
        path = traj["robots"][:, i]
        ax.plot(*path.T, color=color, lw=2, label=f"robot_{i}")
        ax.add_patch(DiscPatch(path[0], scenario.robot_radius, color=color, alpha=0.4))
        ax.plot(*traj["goals"][i], marker="x", ms=10, mew=2.5, color=color, ls="none")
    _draw_overlays(ax, outcome.start_overlays)
    ax.set(xlim=(0, width), ylim=(0, height), xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax.set_title(title or _label(outcome))
    ax.legend(loc="upper right", fontsize="small")
    return fig


def _draw_overlays(ax: Any, shapes: Sequence[Shape]) -> None:
    labelled = False
    for shape in shapes:
        if isinstance(shape, Circle):
            label = None if labelled else "inflated discs at start"
            labelled = True
            patch = DiscPatch(shape.centre, shape.radius, fill=False, ls="--", lw=1.2, label=label)
            patch.set_edgecolor(_rgb(shape.color))
            ax.add_patch(patch)
        elif isinstance(shape, Polyline) and len(shape.points) >= 2:
            ax.plot(*np.asarray(shape.points).T, color=_rgb(shape.color), lw=0.8, ls=":")


def _label(outcome: EpisodeOutcome) -> str:
    r = outcome.record
    alpha = "" if r.alpha is None else f", α = {r.alpha:g}"
    return f"{r.policy}{alpha}, {r.scenario}, seed {r.seed}"


def tradeoff_figure(rows: Sequence[dict[str, Any]]) -> Figure:
    """Min clearances and time to finish against α, one line per policy (mean ± CI).

    A policy without α is a dashed horizontal line at its value.
    """
    fig = Figure(figsize=(12, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(TRADEOFF_PANELS))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    for k, policy in enumerate(policies):
        color = _rgb(PALETTE[k % len(PALETTE)])
        mine = [r for r in rows if r["policy"] == policy]
        swept = sorted((r for r in mine if r["alpha"] is not None), key=lambda r: r["alpha"])
        for ax, (key, label) in zip(axes, TRADEOFF_PANELS, strict=True):
            if swept:
                alphas = [r["alpha"] for r in swept]
                values = [_float(r[key]) for r in swept]
                errors = [_float(r.get(f"{key}_ci95", 0.0)) for r in swept]
                errors = np.nan_to_num(errors)
                ax.errorbar(alphas, values, yerr=errors, marker="o", capsize=3, color=color,
                            label=policy)  # fmt: skip
            for r in mine:
                if r["alpha"] is None:
                    ax.axhline(_float(r[key]), color=color, ls="--", label=f"{policy} (no α)")
            ax.set(xlabel="α", ylabel=label)
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    scenarios = ", ".join(dict.fromkeys(r["scenario"] for r in rows))
    fig.suptitle(f"Trade-off against α on {scenarios}")
    return fig


def comparison_figure(
    episodes: Sequence[EpisodeOutcome | EpisodeRecord], scenario: Scenario
) -> Figure:
    """Per (policy, α): the distribution over episodes (outcomes or records) of the
    clearances (box plots of min d(R,R) and min d(R,O), the collision thresholds dotted)
    and of the time to finish."""
    records = [e.record if isinstance(e, EpisodeOutcome) else e for e in episodes]
    groups: dict[str, list[Any]] = {}
    for r in records:
        label = r.policy if r.alpha is None else f"{r.policy}\nα {r.alpha:g}"
        groups.setdefault(label, []).append(r)
    fig = Figure(figsize=(4.2 * len(TRADEOFF_PANELS), 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(TRADEOFF_PANELS))
    for ax, (key, label) in zip(axes, TRADEOFF_PANELS, strict=True):
        data = [
            [v for v in (getattr(r, key) for r in rs) if np.isfinite(v)] for rs in groups.values()
        ]
        ax.boxplot([d or [np.nan] for d in data], tick_labels=list(groups))
        threshold = {
            "min_d_rr_m": 2 * scenario.robot_radius,
            "min_d_ro_m": scenario.robot_radius + scenario.obstacle_radius,
        }.get(key)
        if threshold is not None:
            ax.axhline(threshold, color="red", ls=":", lw=1, label="collision")
            ax.legend(fontsize="small")
        ax.set(ylabel=label)
        ax.grid(alpha=0.3, axis="y")
    scenarios = ", ".join(dict.fromkeys(r.scenario for r in records))
    fig.suptitle(f"Comparison on {scenarios} ({len(records)} episodes)")
    return fig


def _float(value: Any) -> float:
    return np.nan if value is None else float(value)


def save_png(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG, atomically (rendered in memory, then renamed into place)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    return atomic_write(path, lambda f: f.write(buffer.getvalue()), mode="wb")


def save_figures(results: Results, out: str | os.PathLike[str]) -> list[Path]:
    """:func:`save_trajectory_figures` and :func:`save_summary_figures` of ``results``."""
    scenarios = results.scenarios or {results.scenario.name: results.scenario}
    return [
        *save_trajectory_figures(results, out),
        *save_summary_figures(results.rows, results.episodes, scenarios, out),
    ]


def save_trajectory_figures(results: Results, out: str | os.PathLike[str]) -> list[Path]:
    """``trajectory_<policy>_a<alpha>_<scenario>_s<seed>.png``: the first episode of
    each row that has a trajectory. Returns the paths written."""
    out = Path(out)
    written = []
    seen: set[tuple[Any, ...]] = set()
    for outcome in results.outcomes:
        r = outcome.record
        key = (r.policy, r.alpha, r.scenario)
        if key in seen or outcome.trajectory is None:
            continue
        seen.add(key)
        scenario = results.scenarios.get(r.scenario, results.scenario)
        fig = trajectory_figure(outcome, scenario)
        written.append(save_png(fig, out / f"trajectory_{episode_stem(r)}.png"))
    return written


def save_summary_figures(
    rows: Sequence[dict[str, Any]],
    records: Sequence[EpisodeRecord],
    scenarios: Mapping[str, Scenario],
    out: str | os.PathLike[str],
) -> list[Path]:
    """Per scenario of ``rows``: ``tradeoff_<scenario>.png`` when its rows span more
    than one α, ``comparison_<scenario>.png`` (of ``records``, thresholds from
    ``scenarios[name]``) when they span more than one policy. Returns the paths."""
    out = Path(out)
    written = []
    for name in dict.fromkeys(r["scenario"] for r in rows):
        mine = [r for r in rows if r["scenario"] == name]
        if len({r["alpha"] for r in mine if r["alpha"] is not None}) > 1:
            written.append(save_png(tradeoff_figure(mine), out / f"tradeoff_{slug(name)}.png"))
        if len({r["policy"] for r in mine}) > 1:
            figure = comparison_figure([r for r in records if r.scenario == name], scenarios[name])
            written.append(save_png(figure, out / f"comparison_{slug(name)}.png"))
    return written
