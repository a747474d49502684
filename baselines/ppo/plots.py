"""The training curve of a PPO run as a PNG (matplotlib's Agg canvas, no screen needed)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from baselines.ppo.checkpoint import read_curve
from riskenv.results.files import atomic_write


def plot_curve(curve_csv: str | Path, png: str | Path) -> Path:
    """Success and collision rate of the periodic evaluations against training steps."""
    if not Path(curve_csv).is_file():
        raise FileNotFoundError(f"no training curve at {curve_csv}")
    rows = read_curve(Path(curve_csv))
    if not rows:
        raise ValueError(f"{curve_csv} holds no evaluation yet")
    steps = [r["timesteps"] / 1e6 for r in rows]
    fig = Figure(figsize=(6, 3.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(steps, [r["success_rate"] for r in rows], "o-", label="success rate")
    collided = [r["collision_rate"] for r in rows]
    ax.plot(steps, collided, "s--", label="episodes with a collision")
    stages = [r["stage"] for r in rows]
    for i in range(1, len(rows)):
        if stages[i] != stages[i - 1]:  # a fine-tuning stage (--init) starts here
            ax.axvline(steps[i - 1], color="grey", linestyle=":", label=None)
            ax.annotate(f"stage {stages[i]}", (steps[i - 1], 0.02), rotation=90,
                        ha="right", va="bottom", color="grey", fontsize=8)  # fmt: skip
    minutes = rows[-1]["wall_time_s"] / 60
    ax.set(xlabel="robot-steps (millions)", ylabel="fraction of validation episodes",
           ylim=(-0.02, 1.02), title=f"PPO training ({minutes:.0f} min)")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(loc="center right")
    return atomic_write(Path(png), lambda f: fig.savefig(f, format="png", dpi=120), mode="wb")
