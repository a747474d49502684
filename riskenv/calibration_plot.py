"""The reliability figure of :mod:`riskenv.calibrate`: nominal α against coverage, and
coverage against the horizon step k. Reads rows, draws, changes nothing."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from riskenv.plots import save_png

__all__ = ["reliability_figure", "save_png"]


def reliability_figure(rows: Sequence[dict[str, Any]]) -> Figure:
    """Left: α against coverage after warm-up (disc ●, ellipse ○, 95% intervals) with the
    diagonal; right: the disc's coverage against k, one line per row."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.6))
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["scenario"]), []).append(r)
    alphas = sorted({r["alpha"] for r in rows}) or [0.9, 0.99]
    lo, hi = min(alphas) - 0.05, 1.0
    left.plot([lo, hi], [lo, hi], color="0.6", lw=1, ls="--", label="calibrated")
    for g, ((policy, scenario), group) in enumerate(groups.items()):
        color = f"C{g % 10}"
        a = [r["alpha"] for r in group]
        for key, marker, fill in (
            ("coverage_after_warmup", "o", color),
            ("mahalanobis_coverage_after_warmup", "o", "none"),
        ):
            y = [r[key] for r in group]
            err = [
                [max(0.0, v - r[f"{key}_ci95"][0]) for v, r in zip(y, group, strict=True)],
                [max(0.0, r[f"{key}_ci95"][1] - v) for v, r in zip(y, group, strict=True)],
            ]
            name = "disc" if fill == color else "ellipse"
            left.errorbar(
                a,
                y,
                yerr=err,
                marker=marker,
                mfc=fill,
                color=color,
                capsize=3,
                ls="-" if fill == color else ":",
                label=f"{policy}, {scenario} ({name})",
            )
        for r in group:
            k = range(1, len(r["by_step"]) + 1)
            right.plot(
                k,
                r["by_step"],
                marker=".",
                color=color,
                alpha=0.4 + 0.6 * (r["alpha"] - lo) / (hi - lo),
            )
            right.axhline(r["alpha"], color=color, lw=0.6, ls=":")
    left.set(
        xlabel="nominal α",
        ylabel="coverage after warm-up",
        xlim=(lo, hi),
        ylim=(lo - 0.1, 1.0),
        title="Reliability: coverage of the true position",
    )
    right.set(
        xlabel="horizon step k",
        ylabel="disc coverage (all cycles)",
        ylim=(0.0, 1.0),
        title="Coverage against k (dotted: α)",
    )
    left.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig
