"""One evaluation episode: its task and record, the closed loop, the metric columns,
and its video."""
