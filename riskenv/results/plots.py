"""Figures of an evaluation: the trajectory figure (paper Fig. 2), and per scenario the
α trade-off and the comparison of policies (also drawn from files, :mod:`riskenv.report`).

matplotlib draws on its Agg canvas directly (no pyplot, so no global backend switch and
no window); reads results, changes nothing. Files are PNGs written atomically.

Made to scale: legends sit outside the axes, one colour per robot that is never the
obstacles' grey, the comparison's rows run down the page (one line of label each, any
count), intervals stop at the edge of a quantity's domain, the clearance axes start at
the contact distance, and a panel with nothing to draw says why.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle as DiscPatch
from matplotlib.patches import Rectangle

from riskenv.episodes.columns import Column, figure_columns
from riskenv.episodes.records import EpisodeOutcome, EpisodeRecord
from riskenv.results.files import atomic_write, episode_stem, slug
from riskenv.results.table import Results
from riskenv.sim.metrics import COLLISION_KINDS
from riskenv.sim.overlays import OBSTACLE_COLOR, Circle, Polyline, Shape

if TYPE_CHECKING:
    from riskenv.scenarios.scenario import Scenario

TRADEOFF_PANELS: tuple[tuple[str, str], ...] = tuple((c.key, c.header) for c in figure_columns())
"""(key, label) of each panel: the columns of the metric spec marked ``figure``."""
CONTACT_COLOR = "red"
COLLISION_MARKERS = {"robot": "X", "obstacle": "D", "wall": "s"}
LEGEND_ROWS = 18
"""Entries per legend column before another column is added."""


def _rgb(color: Sequence[int]) -> tuple[float, float, float]:
    r, g, b = (c / 255 for c in color)
    return (r, g, b)


def _greyish(color: Sequence[float]) -> bool:
    return max(color[:3]) - min(color[:3]) < 0.12


def colors(n: int) -> list[tuple[float, ...]]:
    """``n`` colours for robots or policies: tab10's (tab20's strong ones), then tab20's
    light ones, then tab20b's, never a grey (the obstacles' colour); repeated past 38."""
    tab20, tab20b = colormaps["tab20"].colors, colormaps["tab20b"].colors
    order = [*tab20[0::2], *tab20[1::2], *(c for k in range(4) for c in tab20b[k::4])]
    pool = [c for c in order if not _greyish(c)]
    return [tuple(pool[i % len(pool)]) for i in range(n)]


def contact_distance(key: str, scenario: Scenario | None) -> float | None:
    """The centre distance at which a clearance column means contact, else ``None``."""
    if scenario is None:
        return None
    return {
        "min_d_rr_m": 2 * scenario.robot_radius,
        "min_d_ro_m": scenario.robot_radius + scenario.obstacle_radius,
    }.get(key)


def say_empty(ax: Any, why: str) -> None:
    """Write in an empty panel why it is empty, and hide its meaningless ticks."""
    ax.text(0.5, 0.5, f"nothing to draw:\n{why}", ha="center", va="center",
            transform=ax.transAxes, color="0.3", wrap=True)  # fmt: skip
    ax.set_xticks([])
    ax.set_yticks([])


def _legend(fig: Figure) -> None:
    """One legend of every panel's labelled artists (each label once), outside every
    panel on the right, in columns of at most :data:`LEGEND_ROWS` entries."""
    found: dict[str, Any] = {}
    for ax in fig.axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            found.setdefault(label, handle)
    handles, labels = list(found.values()), list(found)
    if handles:
        ncols = 1 + (len(handles) - 1) // LEGEND_ROWS
        fig.legend(handles, labels, loc="outside right upper", fontsize="small", ncols=ncols)


# ----------------------------------------------------------------- trajectory figure


def trajectory_figure(
    outcome: EpisodeOutcome, scenario: Scenario, title: str | None = None
) -> Figure:
    """Robots' paths (coloured, start discs, goals as crosses), obstacles' paths (grey),
    each collision where it happened (a marker per kind, at the robot's centre), and the
    shapes the policy offered at the start, e.g. inflated safety discs (dashed). The
    title gives the run, then its success, time to finish and collisions."""
    traj = outcome.trajectory
    if traj is None:
        raise ValueError(f"episode seed {outcome.record.seed} has no trajectory to plot")
    n = traj["robots"].shape[1]
    ncols = 1 + (n + 4) // LEGEND_ROWS
    fig = Figure(figsize=(6.6 + 2.0 * ncols, 6.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax, key = fig.subplots(1, 2, width_ratios=(6.6, 2.0 * ncols))  # the room, its legend
    width, height = scenario.workspace
    ax.add_patch(Rectangle((0, 0), width, height, fill=False, edgecolor="black"))
    grey = _rgb(OBSTACLE_COLOR)
    for j in range(traj["obstacles"].shape[1]):
        path = traj["obstacles"][:, j]
        ax.plot(*path.T, color=grey, lw=1.5, label="obstacle paths" if j == 0 else None)
        ax.add_patch(DiscPatch(path[0], scenario.obstacle_radius, color=grey, alpha=0.5))
    for i, color in enumerate(colors(n)):
        path = traj["robots"][:, i]
        ax.plot(*path.T, color=color, lw=2, label=f"robot_{i}")
        ax.add_patch(DiscPatch(path[0], scenario.robot_radius, color=color, alpha=0.4))
        ax.plot(*traj["goals"][i], marker="x", ms=10, mew=2.5, color=color, ls="none")
    _draw_collisions(ax, traj)
    _draw_overlays(ax, outcome.start_overlays)
    ax.set(xlim=(0, width), ylim=(0, height), xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax.set_title(title or f"{_label(outcome)}\n{outcome_line(outcome.record)}", fontsize="medium")
    key.axis("off")  # a panel of its own, so the legend never covers the room
    key.legend(*ax.get_legend_handles_labels(), loc="upper left", fontsize="small",
               ncols=ncols, borderaxespad=0.0)  # fmt: skip
    return fig


def _draw_collisions(ax: Any, traj: Mapping[str, np.ndarray]) -> None:
    """A marker per contact at the robot's centre when it began (interpolated in time)."""
    events = traj.get("collisions", np.zeros((0, 4)))
    time, robots = traj["time"], traj["robots"]
    for code, kind in enumerate(COLLISION_KINDS):
        mine = events[events[:, 2] == code]
        if not len(mine):
            continue
        who = mine[:, 1].astype(int)
        x = np.interp(mine[:, 0], time, np.arange(len(time)))  # fractional step
        lo = np.floor(x).astype(int)
        hi = np.minimum(lo + 1, len(time) - 1)
        f = (x - lo)[:, None]
        at = (1 - f) * robots[lo, who] + f * robots[hi, who]
        ax.plot(*at.T, ls="none", marker=COLLISION_MARKERS[kind], ms=9, mfc="none",
                mec=CONTACT_COLOR, mew=1.8, label=f"contact with {kind} ({len(mine)})")  # fmt: skip


def outcome_line(r: EpisodeRecord) -> str:
    """``success · finished in 9.2 s · 1 collision (robot 1, obstacle 0, wall 0)``."""
    if r.error:
        return f"failed: {r.error[:60]}"
    done = "success" if r.success else "no success"
    finished = r.time_to_finish_s
    time = f"finished in {finished:.1f} s" if math.isfinite(finished) else "not every robot arrived"
    kinds = ", ".join(f"{k} {_count(getattr(r, f'collisions_{k}'))}" for k in COLLISION_KINDS)
    count = _count(r.collisions)
    return f"{done} · {time} · {count} collision{'' if count == '1' else 's'} ({kinds})"


def _count(value: float) -> str:
    return f"{value:.0f}" if math.isfinite(value) else "?"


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


# ---------------------------------------------------------------- summary figures


def tradeoff_figure(rows: Sequence[dict[str, Any]], scenario: Scenario | None = None) -> Figure:
    """Min clearances and time to finish against α, one line per policy (mean ± CI, the
    interval clipped to the quantity's domain). A policy without α is a dashed
    horizontal line at its value. With ``scenario``, the clearance axes start at the
    contact distance (dotted red)."""
    panels = figure_columns()
    fig = Figure(figsize=(4.2 * len(panels) + 2.4, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    for ax, column in zip(axes, panels, strict=True):
        drawn = [_tradeoff_policy(ax, column, [r for r in rows if r["policy"] == p], color)
                 for p, color in zip(policies, colors(len(policies)), strict=True)]  # fmt: skip
        spans = [s for s in drawn if s is not None]
        if not spans:
            say_empty(ax, column.empty)
            ax.set_title(column.header, fontsize="medium")
            continue
        _clearance_axis(ax, column, scenario, spans, vertical=True)
        ax.set(xlabel="α", ylabel=column.header)
        ax.grid(alpha=0.3)
    _legend(fig)
    scenarios = ", ".join(dict.fromkeys(r["scenario"] for r in rows))
    fig.suptitle(f"Trade-off against α on {scenarios}")
    return fig


def _tradeoff_policy(
    ax: Any, column: Column, mine: list[dict[str, Any]], color: Any
) -> tuple[float, float] | None:
    """Draw one policy's rows in ``ax``; the (low, high) it spans, ``None`` if nothing."""
    key, policy = column.key, mine[0]["policy"]
    swept = sorted((r for r in mine if r["alpha"] is not None), key=lambda r: r["alpha"])
    values = np.array([_float(r[key]) for r in swept])
    ci = np.nan_to_num(np.array([_float(r.get(f"{key}_ci95")) for r in swept]))
    lows, highs = [], []
    if np.isfinite(values).any():
        below = np.minimum(ci, np.maximum(values - column.low, 0.0))  # clipped to the domain
        ax.errorbar([r["alpha"] for r in swept], values, yerr=[below, ci], marker="o",
                    capsize=3, color=color, label=policy)  # fmt: skip
        lows.append(np.nanmin(values - below))
        highs.append(np.nanmax(values + ci))
    for r in mine:
        if r["alpha"] is None and math.isfinite(_float(r[key])):
            ax.axhline(_float(r[key]), color=color, ls="--", label=f"{policy} (no α)")
            lows.append(_float(r[key]))
            highs.append(_float(r[key]))
    return (min(lows), max(highs)) if lows else None


def _clearance_axis(
    ax: Any, column: Column, scenario: Scenario | None, spans: list[tuple[float, float]],
    vertical: bool,
) -> None:  # fmt: skip
    """For a clearance column: the contact line, and the value axis from the contact
    distance (or lower data) to the data's top."""
    contact = contact_distance(column.key, scenario)
    if contact is None:
        return
    low = min(contact, *(s[0] for s in spans))
    high = max(contact, *(s[1] for s in spans))
    pad = 0.05 * (high - low or 1.0)
    line = ax.axhline if vertical else ax.axvline
    line(contact, color=CONTACT_COLOR, ls=":", lw=1.2, label="contact distance")
    (ax.set_ylim if vertical else ax.set_xlim)(low - pad, high + pad)


def comparison_figure(
    episodes: Sequence[EpisodeOutcome | EpisodeRecord], scenario: Scenario
) -> Figure:
    """Per (policy, α), one row each down the page: the distribution over episodes
    (outcomes or records) of the clearances and the time to finish, as horizontal box
    plots with every episode a dot; the contact distances dotted red."""
    records = [e.record if isinstance(e, EpisodeOutcome) else e for e in episodes]
    groups: dict[str, list[Any]] = {}
    for r in records:
        label = r.policy if r.alpha is None else f"{r.policy}, α {r.alpha:g}"
        groups.setdefault(label, []).append(r)
    panels = figure_columns()
    fig = Figure(figsize=(3.6 * len(panels) + 2.6, 1.8 + 0.36 * len(groups)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), sharey=True)
    rows = np.arange(len(groups))[::-1]  # the first row at the top
    for ax, column in zip(axes, panels, strict=True):
        data = [np.array([v for v in (getattr(r, column.key) for r in rs) if np.isfinite(v)])
                for rs in groups.values()]  # fmt: skip
        if not any(len(d) for d in data):
            say_empty(ax, column.empty)
        else:
            _boxes(ax, data, rows, column, scenario)
        ax.set_title(column.header, fontsize="medium")
    axes[0].set_yticks(rows, list(groups))
    axes[0].set_ylim(-0.7, len(groups) - 0.3)
    _legend(fig)
    scenarios = ", ".join(dict.fromkeys(r.scenario for r in records))
    fig.suptitle(f"Comparison on {scenarios} ({len(records)} episodes)")
    return fig


def _boxes(
    ax: Any, data: list[np.ndarray], rows: np.ndarray, column: Column, scenario: Scenario
) -> None:
    """Horizontal boxes of the non-empty rows, each episode a dot, "–" for an empty row."""
    full = [i for i, d in enumerate(data) if len(d)]
    ax.boxplot([data[i] for i in full], positions=rows[full], orientation="horizontal",
               widths=0.6, showfliers=False)  # fmt: skip
    jitter = np.random.default_rng(0)  # fixed: the same file every time
    for i in full:
        y = rows[i] + jitter.uniform(-0.15, 0.15, len(data[i]))
        ax.plot(data[i], y, ".", color="0.35", ms=3, alpha=0.6)
    for i in set(range(len(data))) - set(full):
        ax.text(0.02, rows[i], "–", transform=ax.get_yaxis_transform(), va="center")
    spans = [(float(data[i].min()), float(data[i].max())) for i in full]
    _clearance_axis(ax, column, scenario, spans, vertical=False)
    ax.grid(alpha=0.3, axis="x")


def _float(value: Any) -> float:
    return np.nan if value is None else float(value)


# ------------------------------------------------------------------------- files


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
            figure = tradeoff_figure(mine, scenarios.get(name))
            written.append(save_png(figure, out / f"tradeoff_{slug(name)}.png"))
        if len({r["policy"] for r in mine}) > 1:
            figure = comparison_figure([r for r in records if r.scenario == name], scenarios[name])
            written.append(save_png(figure, out / f"comparison_{slug(name)}.png"))
    return written
