"""Named scenarios: the paper presets, a circle swap, crossing streams, and families.

``get(name)`` returns a :class:`~riskenv.scenarios.scenario.Scenario`. Presets are fixed names;
families are patterns with a size in the name (``circle-50``, ``random-20r20o``).
``register`` adds a preset, so a third-party package can ship its own scenarios.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Mapping
from typing import Any

from riskenv.checks import plain_numbers
from riskenv.scenarios.patterns import CirclePlacement, CrossingPlacement, LanesPlacement
from riskenv.scenarios.placement import RandomPlacement
from riskenv.scenarios.scenario import Scenario, field_names
from riskenv.scenarios.sensor import SensorConfig

_PRESETS: dict[str, Callable[[], Scenario]] = {}
_FAMILIES: dict[str, tuple[re.Pattern[str], Callable[..., Scenario]]] = {}
_EXAMPLES: dict[str, str] = {}


def register(
    name: str, scenario: Scenario | Callable[[], Scenario], *, overwrite: bool = False
) -> None:
    """Make ``get(name)`` return ``scenario``, or ``scenario()`` for a factory (called at
    each ``get``); anything else raises ``TypeError`` at once, naming it."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a scenario name must be a non-empty string, got {name!r}")
    if name in _PRESETS and not overwrite:
        raise ValueError(f"scenario {name!r} is already registered (pass overwrite=True)")
    if isinstance(scenario, Scenario):
        _PRESETS[name] = lambda: scenario  # frozen: sharing it is safe
    elif callable(scenario):
        _PRESETS[name] = scenario
    else:
        raise TypeError(
            f"register({name!r}, …) needs a Scenario or a function returning one, "
            f"got {type(scenario).__name__} {scenario!r}"
        )


def names() -> list[str]:
    """The preset names, sorted."""
    return sorted(_PRESETS)


def families() -> list[str]:
    """The family patterns, e.g. ``circle-N``."""
    return sorted(_FAMILIES)


def example(family: str) -> str:
    """A name of the family ``family`` (``circle-N``: ``circle-20``)."""
    if family not in _FAMILIES:
        raise ValueError(f"unknown family {family!r}; families: {', '.join(families())}")
    return _EXAMPLES[family]


def get(name: str) -> Scenario:
    """The scenario called ``name``; an unknown name raises ``ValueError`` listing the known."""
    if name in _PRESETS:
        made = _PRESETS[name]()
        if not isinstance(made, Scenario):
            raise ValueError(
                f"the factory registered as {name!r} returned {made!r}, not a Scenario"
            )
        return made
    for pattern, factory in _FAMILIES.values():
        match = pattern.fullmatch(name)
        if match:
            return factory(*(int(g) for g in match.groups()))
    raise ValueError(
        f"unknown scenario {name!r}; known scenarios: {', '.join(names())}; "
        f"families: {', '.join(families())}"
    )


UNNAMED_FIELDS = ("name", "seed")
"""Fields left out of an overridden scenario's name: the name itself, and the default
seed (each episode's seed is in its own key)."""


def overridden(scenario: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """``scenario`` with ``overrides`` applied (validated), named by what differs from
    the scenario it was derived from: ``paper-3r2o`` with ``sigma_meas=0.5`` is
    ``paper-3r2o[sigma_meas=0.5]`` in every table and file. Overriding an overridden
    preset names all its differences from the preset (``paper-3r2o[max_steps=30,
    sigma_meas=0.5]``); an explicit ``name`` is kept as given."""
    if not overrides:
        return scenario
    overrides = plain_numbers(dict(overrides))  # np.float64(0.5) names the row as 0.5 does
    changed = scenario.replace(**overrides)
    if "name" in overrides:
        return changed
    base, reference = _origin(scenario)
    shown = [
        f"{key}={_shown(getattr(changed, key))}"
        for key in field_names()
        if key not in UNNAMED_FIELDS and getattr(changed, key) != getattr(reference, key)
    ]
    name = f"{base}[{','.join(shown)}]" if shown else base
    return dataclasses.replace(changed, name=name)


def _origin(scenario: Scenario) -> tuple[str, Scenario]:
    """(base name, the scenario to compare with): the registered one for a name such
    as ``paper-3r2o[max_steps=30]``, else ``scenario`` itself."""
    base, bracket, _ = scenario.name.partition("[")
    if bracket and scenario.name.endswith("]"):
        try:
            return base, get(base)
        except ValueError:
            pass
    return scenario.name, scenario


def _shown(value: Any) -> str:
    if isinstance(value, SensorConfig):
        return value.label()
    if isinstance(value, tuple):
        return "(" + ",".join(_shown(v) for v in value) + ")"
    return value if isinstance(value, str) else repr(value)


def _family(
    label: str, regex: str, example: str
) -> Callable[[Callable[..., Scenario]], Callable[..., Scenario]]:
    def decorate(factory: Callable[..., Scenario]) -> Callable[..., Scenario]:
        _FAMILIES[label] = (re.compile(regex), factory)
        _EXAMPLES[label] = example
        return factory

    return decorate


# ----------------------------------------------------------------------------- presets
# The paper gives no geometry (SPEC.md). Ours: a 10 x 10 m room; robots start 1.5 m from
# the left wall at evenly spaced heights and cross to the right wall in reversed order,
# so that every path passes the centre. A lone robot needs 7 m / v_max = 7 s (±0.6 s of
# jitter), the paper's 3-robot run took 8.2 s. Obstacles start in the central box
# x in [3.5, 6.5] m, y in [2.5, 7.5] m, where the lanes cross, and move up or down across
# them at 0.2-0.4 m/s, so robots must deal with them and with each other.


def _paper(n_robots: int, n_obstacles: int) -> Callable[[], Scenario]:
    def build() -> Scenario:
        return Scenario(
            name=f"paper-{n_robots}r{n_obstacles}o",
            n_robots=n_robots,
            n_obstacles=n_obstacles,
            workspace=(10.0, 10.0),
            placement=LanesPlacement(),
            max_steps=300 if n_robots <= 3 else 400,
        )

    return build


register("paper-3r2o", _paper(3, 2))
register("paper-5r2o", _paper(5, 2))
register("paper-5r4o", _paper(5, 4))

RANGE_BEARING = SensorConfig(
    model="range_bearing", sigma_range=0.1, sigma_range_per_m=0.05, sigma_bearing=0.05
)
"""The range–bearing sensor of the ``-rb`` and ``-lidar`` presets (docs/sensing.md)."""
LIDAR = dataclasses.replace(
    RANGE_BEARING, max_range=4.0, occlusion=True, p_miss=0.1, latency_steps=1
)
"""A lidar-like sensor: range–bearing noise, 4 m range, occlusion, 10% misses, 1 step late."""
register(
    "paper-5r4o-rb",
    lambda: dataclasses.replace(_paper(5, 4)(), name="paper-5r4o-rb", sensor=RANGE_BEARING),
)
register(
    "paper-5r4o-lidar",
    lambda: dataclasses.replace(_paper(5, 4)(), name="paper-5r4o-lidar", sensor=LIDAR),
)
register(
    "circle-8",
    lambda: Scenario(
        name="circle-8",
        n_robots=8,
        n_obstacles=0,
        workspace=(10.0, 10.0),
        placement=CirclePlacement(radius=4.0, jitter=0.05),
    ),
)
register(
    "crossing",
    lambda: Scenario(
        name="crossing",
        n_robots=6,
        n_obstacles=2,
        workspace=(12.0, 12.0),
        placement=CrossingPlacement(),
    ),
)


# ---------------------------------------------------------------------------- families


def _steps_for(distance: float, v_max: float = 1.0, dt: float = 0.2) -> int:
    """An episode limit of three times a lone robot's travel time, at least 300 steps."""
    return max(300, math.ceil(3 * distance / (v_max * dt)))


@_family("circle-N", r"circle-(\d+)", "circle-20")
def circle(n: int) -> Scenario:
    """``n`` robots swap antipodal points on a circle, 0.9 m of arc apart (at least 4 m).

    Starts and goals get ±5 cm of seeded jitter, so that seeds differ; the swap stays
    nearly symmetric, the hard case for reciprocal methods.
    """
    if n < 1:
        raise ValueError(f"circle-N needs N >= 1, got {n}")
    radius = max(4.0, 0.9 * n / (2 * math.pi))
    side = 2 * radius + 2.0
    return Scenario(
        name=f"circle-{n}",
        n_robots=n,
        n_obstacles=0,
        workspace=(side, side),
        placement=CirclePlacement(radius=radius, jitter=0.05),
        max_steps=_steps_for(2 * radius),
    )


@_family("random-NrMo", r"random-(\d+)r(\d+)o", "random-8r6o")
def random_scenario(n_robots: int, n_obstacles: int) -> Scenario:
    """Uniformly random starts, goals and obstacles in a square of 10 m² per disc."""
    side = max(10.0, math.sqrt(10.0 * (n_robots + n_obstacles)))
    return Scenario(
        name=f"random-{n_robots}r{n_obstacles}o",
        n_robots=n_robots,
        n_obstacles=n_obstacles,
        workspace=(side, side),
        placement=RandomPlacement(),
        max_steps=_steps_for(side * math.sqrt(2)),
    )
