"""``python -m riskenv.report DIR``: summarise and re-draw an evaluation directory
(:mod:`riskenv.results.report`)."""

from riskenv.results.report import draw, main, print_failures, scenario_geometry, summarise

__all__ = ["draw", "main", "print_failures", "scenario_geometry", "summarise"]

if __name__ == "__main__":
    raise SystemExit(main())
