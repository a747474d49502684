"""Drawing a frame of the world with pygame: reads state, changes nothing.

Shows the workspace, robots (parked ones as rings) with their goals (crosses), the
obstacles' true positions (grey), every robot's last measurement of each obstacle
(dots in the robot's colour) and the overlays a policy offered. pygame is imported
only when a renderer is made, so the simulation never needs it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from riskenv.sim.overlays import OBSTACLE_COLOR, PALETTE, Circle, Polyline, Shape


def display_problem(environ: Mapping[str, str] | None = None) -> str:
    """Why a ``"human"`` window would show nowhere, or ``""``: SDL's dummy or offscreen
    driver, or (on Linux and BSD) neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set."""
    env = os.environ if environ is None else environ
    driver = env.get("SDL_VIDEODRIVER", "")
    if driver in ("dummy", "offscreen"):
        return f"SDL_VIDEODRIVER={driver} draws to no screen"
    unix = not sys.platform.startswith(("win", "darwin", "cygwin"))
    if unix and not driver and not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        return "there is no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"
    return ""


@dataclass(frozen=True)
class Frame:
    """Everything one picture shows; positions in m, world frame."""

    workspace: tuple[float, float]
    robot_radius: float
    obstacle_radius: float
    robots: np.ndarray  # (n, 2)
    goals: np.ndarray  # (n, 2)
    parked: np.ndarray  # (n,) bool
    obstacles: np.ndarray  # (m, 2) true positions
    measurements: np.ndarray  # (n, m, 2) last measurement of each obstacle by each robot
    time: float
    overlays: Sequence[Shape] = field(default_factory=tuple)


def pygame_module():
    """pygame, imported on first use, or an ImportError that names the extra to install."""
    try:
        import pygame
    except ImportError as err:  # pragma: no cover - depends on the installed extras
        raise ImportError(
            "rendering needs pygame; install it with: pip install 'riskenv[render]'"
        ) from err
    return pygame


class Renderer:
    """Draws frames: ``"rgb_array"`` returns (H, W, 3) uint8, ``"human"`` shows a window."""

    def __init__(self, mode: str, workspace: tuple[float, float], fps: float, width_px: int = 640):
        if mode not in ("human", "rgb_array"):
            raise ValueError(f"render_mode must be 'human' or 'rgb_array', got {mode!r}")
        self.pygame = pygame_module()
        self.mode, self.fps = mode, fps
        w, h = workspace
        self.scale = width_px / w
        self.size = (width_px, max(1, round(h * self.scale)))
        self.height_m = h
        self.window = None
        self.clock = None
        self.surface = self.pygame.Surface(self.size)

    def _px(self, point: Sequence[float]) -> tuple[int, int]:
        return round(point[0] * self.scale), round((self.height_m - point[1]) * self.scale)

    def _radius(self, metres: float) -> int:
        return max(1, round(metres * self.scale))

    def draw(self, frame: Frame) -> np.ndarray | None:
        """Draw ``frame``; return the image in ``rgb_array`` mode, ``None`` in ``human`` mode."""
        pg, surf = self.pygame, self.surface
        surf.fill((255, 255, 255))
        pg.draw.rect(surf, (0, 0, 0), surf.get_rect(), 2)
        for i, goal in enumerate(frame.goals):
            x, y = self._px(goal)
            c, d = PALETTE[i % len(PALETTE)], self._radius(frame.robot_radius * 0.6)
            pg.draw.line(surf, c, (x - d, y - d), (x + d, y + d), 2)
            pg.draw.line(surf, c, (x - d, y + d), (x + d, y - d), 2)
        for centre in frame.obstacles:
            pg.draw.circle(
                surf, OBSTACLE_COLOR, self._px(centre), self._radius(frame.obstacle_radius)
            )
        for i, per_robot in enumerate(frame.measurements):
            for z in per_robot:
                pg.draw.circle(surf, PALETTE[i % len(PALETTE)], self._px(z), 2)
        for shape in frame.overlays:
            self._draw_shape(shape)
        for i, centre in enumerate(frame.robots):
            width = 3 if frame.parked[i] else 0
            r = self._radius(frame.robot_radius)
            pg.draw.circle(surf, PALETTE[i % len(PALETTE)], self._px(centre), r, width)
        return self._present()

    def _draw_shape(self, shape: Shape) -> None:
        pg = self.pygame
        if isinstance(shape, Circle):
            pg.draw.circle(
                self.surface,
                shape.color,
                self._px(shape.centre),
                self._radius(shape.radius),
                shape.width,
            )
        elif isinstance(shape, Polyline) and len(shape.points) >= 2:
            pg.draw.lines(
                self.surface, shape.color, False, [self._px(p) for p in shape.points], shape.width
            )
        elif not isinstance(shape, Polyline):
            raise TypeError(f"cannot draw overlay {shape!r}; expected Circle or Polyline")

    def _present(self) -> np.ndarray | None:
        pg = self.pygame
        if self.mode == "rgb_array":
            return np.transpose(pg.surfarray.array3d(self.surface), (1, 0, 2)).copy()
        if self.window is None:
            pg.display.init()
            pg.display.set_caption("riskenv")
            self.window = pg.display.set_mode(self.size)
            self.clock = pg.time.Clock()
        pg.event.pump()
        self.window.blit(self.surface, (0, 0))
        pg.display.flip()
        self.clock.tick(self.fps)
        return None

    def close(self) -> None:
        """Close the window, if one is open."""
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None
