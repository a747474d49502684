"""The figures of a results directory: the trajectories of a run's first episode per row,
then the trade-off and comparison figures drawn from the files alone."""

from __future__ import annotations

import os
from pathlib import Path

from riskenv.results.report import draw
from riskenv.results.table import Results


def draw_figures(results: Results, out: str | os.PathLike[str]) -> list[Path]:
    """Every figure of ``results`` in ``out`` (matplotlib, imported here); the paths written."""
    from riskenv.results import plots  # matplotlib, only when drawing

    return [*plots.save_trajectory_figures(results, Path(out)), *draw(out)]
