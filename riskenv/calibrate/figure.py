"""The reliability figure of :mod:`riskenv.calibrate`: nominal α against coverage after
warm-up and after manoeuvres, and coverage against the horizon step k. Reads rows,
draws, changes nothing: like :mod:`riskenv.results.plots`, on matplotlib's Agg canvas, without
pyplot (no global backend switch, no figure kept alive)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["reliability_figure"]

PANELS = (
    ("coverage_after_warmup", "after warm-up (cycle ≥ 5)"),
    ("coverage_after_manoeuvre", "within 10 cycles of a manoeuvre"),
)


def _groups(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["scenario"]), []).append(r)
    return groups


def _reliability(ax: Axes, rows: Sequence[dict[str, Any]], key: str, lo: float) -> None:
    """α against the disc's (●) and the ellipse's (○) coverage, with 95% intervals."""
    ax.plot([lo, 1.0], [lo, 1.0], color="0.6", lw=1, ls="--", label="calibrated")
    for g, ((policy, scenario), group) in enumerate(_groups(rows).items()):
        color = f"C{g % 10}"
        a = [r["alpha"] for r in group]
        for name, prefix, fill in (("disc", "", color), ("ellipse", "mahalanobis_", "none")):
            y = [r[prefix + key] for r in group]
            ci = [r[f"{prefix}{key}_ci95"] for r in group]
            err = [[max(0.0, v - c[0]) for v, c in zip(y, ci, strict=True)],
                   [max(0.0, c[1] - v) for v, c in zip(y, ci, strict=True)]]  # fmt: skip
            ax.errorbar(
                a, y, yerr=err, marker="o", mfc=fill, color=color, capsize=3,
                ls="-" if fill == color else ":", label=f"{policy}, {scenario} ({name})",
            )  # fmt: skip
    values = [r[p + key] for r in rows for p in ("", "mahalanobis_") if r[p + key] == r[p + key]]
    floor = min([lo - 0.25, *(v - 0.05 for v in values)])
    ax.set(xlabel="nominal α", ylabel="coverage of the true position", xlim=(lo, 1.0),
           ylim=(floor, 1.0))  # fmt: skip


def reliability_figure(rows: Sequence[dict[str, Any]]) -> Figure:
    """Two reliability panels (after warm-up, after manoeuvres) and the disc's coverage
    against k, one line per row (the nominal α dotted); the legend below."""
    fig = Figure(figsize=(15, 5.2))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    alphas = sorted({r["alpha"] for r in rows}) or [0.9, 0.99]
    lo = min(alphas) - 0.05
    for ax, (key, title) in zip(axes, PANELS, strict=False):
        _reliability(ax, rows, key, lo)
        ax.set_title(f"Coverage {title}")
    right = axes[2]
    for g, group in enumerate(_groups(rows).values()):
        for r in group:
            k = range(1, len(r["by_step"]) + 1)
            right.plot(k, r["by_step"], marker=".", color=f"C{g % 10}")
            right.axhline(r["alpha"], color="0.6", lw=0.6, ls=":")
    right.set(xlabel="horizon step k", ylabel="disc coverage, all cycles", ylim=(lo - 0.25, 1.0),
              title="Coverage against k (dotted: α)")  # fmt: skip
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.035 * ((len(labels) + 2) // 3), 1, 1))
    return fig
