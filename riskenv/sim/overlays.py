"""Shapes a policy offers for drawing (the MPC's inflated safety discs, planned paths), and
the colours every drawing uses (the pygame renderer, the matplotlib figures, the MPC's plans).

Plain data in world coordinates (m); the renderers draw them, nothing else reads them.
"""

from __future__ import annotations

from dataclasses import dataclass

Color = tuple[int, int, int]

PALETTE: tuple[Color, ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (0, 0, 128), (188, 189, 34), (23, 190, 207),
)  # fmt: skip
"""The robots' colours (matplotlib's tab10 with its grey, the obstacles', made navy)."""
OBSTACLE_COLOR: Color = (150, 150, 150)
"""The obstacles' grey."""


@dataclass(frozen=True)
class Circle:
    """A circle outline (``width`` px; 0 fills it), e.g. an R_safe disc (paper Fig. 2)."""

    centre: tuple[float, float]
    radius: float
    color: Color = (0, 0, 0)
    width: int = 1


@dataclass(frozen=True)
class Polyline:
    """An open polyline through ``points``, e.g. a planned trajectory."""

    points: tuple[tuple[float, float], ...]
    color: Color = (0, 0, 0)
    width: int = 1


Shape = Circle | Polyline
