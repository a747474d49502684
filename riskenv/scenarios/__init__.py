"""What a world is made of: :class:`~riskenv.scenarios.scenario.Scenario`, the placement
rules of its starts and goals, and the named presets and families
(:mod:`riskenv.scenarios.presets`), re-exported here: ``riskenv.scenarios.get("paper-3r2o")``."""

from riskenv.scenarios.presets import _FAMILIES as _FAMILIES
from riskenv.scenarios.presets import _PRESETS as _PRESETS
from riskenv.scenarios.presets import (
    UNNAMED_FIELDS,
    circle,
    example,
    families,
    get,
    names,
    overridden,
    random_scenario,
    register,
)

__all__ = [
    "UNNAMED_FIELDS",
    "circle",
    "example",
    "families",
    "get",
    "names",
    "overridden",
    "random_scenario",
    "register",
]
