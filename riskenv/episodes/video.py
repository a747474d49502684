"""Video of an episode: the title card before it and the caption on every frame, composed
and drawn here (pygame, imported only when a video is made)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from riskenv.episodes.records import EpisodeTask
from riskenv.sim.render import pygame_module


def title_lines(task: EpisodeTask) -> list[str]:
    """The title card of an episode in a video: the row, then scenario and seed."""
    alpha = "" if task.alpha is None else f", α {task.alpha:g}"
    return [f"{task.name}{alpha}", f"{task.scenario.name}, seed {task.seed}"]


def frame_caption(task: EpisodeTask, time_s: float, collisions: int) -> str:
    """``mpc · α 0.95 · seed 7 · t 3.2 s · 1 collision``: what every video frame says."""
    alpha = "" if task.alpha is None else f" · α {task.alpha:g}"
    plural = "" if collisions == 1 else "s"
    return (
        f"{task.name}{alpha} · seed {task.seed} · t {time_s:.1f} s · {collisions} collision{plural}"
    )


def captioned(image: np.ndarray, task: EpisodeTask, env: Any) -> np.ndarray:
    """``image`` of ``env`` (a :class:`~riskenv.envs.navigation.RiskNavEnv`) with the
    frame's caption: the row, α, seed, time and collisions so far."""
    return draw_caption(
        image, frame_caption(task, env.simulation.world.time, len(env.recorder.events))
    )


CAPTION_PX = 22
"""Height of the caption's letters on a video frame (pixels)."""


_FONTS: dict[int, object] = {}


def _font(pg, size: int):
    """pygame's default font at ``size`` px, made once per size (not once per frame)."""
    if not pg.font.get_init():  # first use, or pygame.quit() since: older fonts are dead
        pg.font.init()
        _FONTS.clear()
    if size not in _FONTS:
        _FONTS[size] = pg.font.Font(None, size)
    return _FONTS[size]


def _text_surface(pg, lines: Sequence[str], size: int, width: int):
    """Each line rendered black, shrunk to ``width`` pixels if longer: never cut off."""
    font = _font(pg, size)
    out = []
    for line in lines:
        rendered = font.render(line, True, (0, 0, 0))
        if rendered.get_width() > width:
            height = max(1, round(rendered.get_height() * width / rendered.get_width()))
            rendered = pg.transform.smoothscale(rendered, (width, height))
        out.append(rendered)
    return out


def draw_caption(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` (H, W, 3) uint8 with ``text`` on a white band along its top edge."""
    pg = pygame_module()
    surface = pg.surfarray.make_surface(np.ascontiguousarray(np.transpose(image, (1, 0, 2))))
    (rendered,) = _text_surface(pg, [text], CAPTION_PX, surface.get_width() - 12)
    band = pg.Rect(0, 0, surface.get_width(), rendered.get_height() + 8)
    surface.fill((255, 255, 255), band)
    pg.draw.line(surface, (0, 0, 0), band.bottomleft, band.bottomright, 1)
    surface.blit(rendered, (6, 4))
    return np.transpose(pg.surfarray.array3d(surface), (1, 0, 2)).copy()


def title_card(shape: tuple[int, ...], task: EpisodeTask) -> np.ndarray:
    """A white (H, W, 3) uint8 frame with the :func:`title_lines` of ``task`` centred:
    the card between episodes."""
    lines = title_lines(task)
    pg = pygame_module()
    height, width = shape[:2]
    surface = pg.Surface((width, height))
    surface.fill((255, 255, 255))
    rendered = _text_surface(pg, lines, 2 * CAPTION_PX, width - 24)
    y = (height - sum(r.get_height() + 10 for r in rendered)) // 2
    for r in rendered:
        surface.blit(r, ((width - r.get_width()) // 2, y))
        y += r.get_height() + 10
    return np.transpose(pg.surfarray.array3d(surface), (1, 0, 2)).copy()
