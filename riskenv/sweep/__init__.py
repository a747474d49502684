"""Which episodes a run holds: a grid of policies, α values, scenarios and seeds
(:mod:`riskenv.sweep.grid`), read from a TOML sweep file (:mod:`riskenv.sweep.file`)."""

from riskenv.sweep.file import SweepError, load, parse
from riskenv.sweep.grid import (
    DEFAULT_ALPHAS,
    SEEDS_LISTED,
    PolicyEntry,
    Sweep,
    scenario_fields,
    seed_list,
)

__all__ = [
    "DEFAULT_ALPHAS",
    "SEEDS_LISTED",
    "PolicyEntry",
    "Sweep",
    "SweepError",
    "load",
    "parse",
    "scenario_fields",
    "seed_list",
]
