"""A curriculum over team size and density for ``python -m baselines.ppo train --curriculum``.

Each :class:`Level` admits scenes of at most ``robots`` robots and ``obstacles``
obstacles: every ``random-NrMo`` with 2 ≤ N ≤ robots and 0 ≤ M ≤ obstacles, the circle
swaps ``circle-N`` (3 ≤ N ≤ robots) and, from 6 robots and 2 obstacles on, the
``crossing`` streams. Training starts on the first level; after each evaluation, when
the worst success over the validation scenes the level admits reaches ``pass_rate``,
the next evaluation's rollout trains on the next, wider level. The number of robot
slots stays the same at every level (SB3's rollout buffer has a fixed width):
:func:`fill_slots` repeats the level's scenes, and tops up with 2- and 3-robot
rooms, until the slots are filled exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from riskenv import Scenario
from riskenv.checks import is_integer, is_number
from riskenv.scenarios import presets as scenarios

TOP_UP = ("random-2r0o", "random-3r1o")
"""The rooms that fill the last few slots of a level (every level admits them)."""


@dataclass(frozen=True)
class Level:
    """Scenes of at most ``robots`` robots (2-…) and ``obstacles`` obstacles (0-…)."""

    robots: int
    obstacles: int

    def __post_init__(self) -> None:
        if not (is_integer(self.robots) and self.robots >= 3):
            raise ValueError(f"a level's robots must be an integer >= 3, got {self.robots!r}")
        if not (is_integer(self.obstacles) and self.obstacles >= 1):
            raise ValueError(f"a level's obstacles must be an integer >= 1, got {self.obstacles!r}")

    def admits(self, scenario: Scenario) -> bool:
        """Whether ``scenario`` is within this level's team size and density."""
        return scenario.n_robots <= self.robots and scenario.n_obstacles <= self.obstacles

    def scenes(self) -> tuple[str, ...]:
        """The level's training scenes, in a fixed order."""
        rooms = [f"random-{n}r{m}o" for n in range(2, self.robots + 1)
                 for m in range(self.obstacles + 1)]  # fmt: skip
        circles = [f"circle-{n}" for n in range(3, self.robots + 1)]
        crossing = ["crossing"] if self.admits(scenarios.get("crossing")) else []
        return (*rooms, *circles, *crossing)

    def label(self) -> str:
        """``2-5 robots, 0-4 obstacles``."""
        return f"2-{self.robots} robots, 0-{self.obstacles} obstacles"


@dataclass(frozen=True)
class Curriculum:
    """The levels, narrowest first, and the success that widens them.

    levels: 2-3 robots with 0-2 obstacles, then 2-5 with 0-4, then 2-8 with 0-6 (the
        issue's range; circle-8 and random-8r6o belong to the last).
    pass_rate: the worst validation success, over the scenes a level admits, that
        moves training on to the next level.
    """

    levels: tuple[Level, ...] = (Level(3, 2), Level(5, 4), Level(8, 6))
    pass_rate: float = 0.8

    def __post_init__(self) -> None:
        if not self.levels or not all(isinstance(level, Level) for level in self.levels):
            raise ValueError(f"a curriculum needs at least one Level, got {self.levels!r}")
        if not (is_number(self.pass_rate) and 0 < self.pass_rate <= 1):
            raise ValueError(f"pass_rate must be a number in (0, 1], got {self.pass_rate!r}")

    def check(self, validate: Sequence[str]) -> None:
        """Refuse validation scenes that leave a level without a gate."""
        for level in self.levels:
            if not gate_scenes(level, validate):
                raise ValueError(
                    f"curriculum level ({level.label()}) admits none of the validation "
                    f"scenes {list(validate)}; add one (e.g. paper-3r2o) to --validate"
                )

    def slots(self, copies: int) -> int:
        """Robot slots at every level: ``copies`` of each scene of the widest level."""
        return copies * sum(scenarios.get(n).n_robots for n in self.levels[-1].scenes())


def gate_scenes(level: Level, validate: Sequence[str]) -> list[str]:
    """The validation scenes whose success decides whether ``level`` is passed."""
    return [name for name in validate if level.admits(scenarios.get(name))]


def passed(level: Level, per_scene: dict[str, dict[str, float]], pass_rate: float) -> bool:
    """Whether the worst success over the scenes ``level`` admits reaches ``pass_rate``."""
    gate = gate_scenes(level, list(per_scene))
    return bool(gate) and min(per_scene[n]["success_rate"] for n in gate) >= pass_rate


def fill_slots(names: Sequence[str], slots: int) -> list[str]:
    """Scenes, ``names`` repeated in turn, with exactly ``slots`` robots in all.

    The last few slots (at most four) are topped up with 2- and 3-robot rooms; a scene
    that would leave a single slot over is skipped on that turn.
    """
    if not (is_integer(slots) and slots >= 2):
        raise ValueError(f"slots must be an integer >= 2, got {slots!r}")
    sizes = [scenarios.get(n).n_robots for n in names]
    if not sizes:
        raise ValueError("fill_slots needs at least one scene")
    chosen: list[str] = []
    left, turn = slots, 0
    while left > 4 and turn < len(names) * (slots + 1):
        name, size = names[turn % len(names)], sizes[turn % len(names)]
        if size == left or size <= left - 2:
            chosen.append(name)
            left -= size
        turn += 1
    if left == 1 or left > 4:  # only when every scene is larger than the slots
        raise ValueError(f"cannot fill {slots} slots with scenes {list(names)}")
    two, three = TOP_UP
    return chosen + {0: [], 2: [two], 3: [three], 4: [two, two]}[left]
