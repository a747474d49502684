"""The training curve of a PPO run as a PNG (matplotlib's Agg canvas, no screen needed)."""

from __future__ import annotations

import csv
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from riskenv.results import atomic_write


def plot_curve(curve_csv: str | Path, png: str | Path) -> Path:
    """Success and collision rate of the periodic evaluations against training steps."""
    with open(curve_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{curve_csv} holds no evaluation yet")
    steps = [int(r["timesteps"]) / 1e6 for r in rows]
    fig = Figure(figsize=(6, 3.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(steps, [float(r["success_rate"]) for r in rows], "o-", label="success rate")
    collided = [float(r["collision_rate"]) for r in rows]
    ax.plot(steps, collided, "s--", label="episodes with a collision")
    stages = [int(float(r.get("stage") or 0)) for r in rows]
    for i in range(1, len(rows)):
        if stages[i] != stages[i - 1]:  # a fine-tuning stage (--init) starts here
            ax.axvline(steps[i - 1], color="grey", linestyle=":", label=None)
            ax.annotate(f"stage {stages[i]}", (steps[i - 1], 0.02), rotation=90,
                        ha="right", va="bottom", color="grey", fontsize=8)  # fmt: skip
    minutes = float(rows[-1]["wall_time_s"]) / 60
    ax.set(xlabel="robot-steps (millions)", ylabel="fraction of validation episodes",
           ylim=(-0.02, 1.02), title=f"PPO training ({minutes:.0f} min)")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(loc="center right")
    return atomic_write(Path(png), lambda f: fig.savefig(f, format="png", dpi=120), mode="wb")
