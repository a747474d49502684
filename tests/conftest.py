"""Shared test setup: headless pygame, and small helpers to build envs and worlds."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np
import pytest

import riskenv
from riskenv.sim.world import World

PRESETS = riskenv.scenarios.names()


def make_world(robots, obstacles=(), workspace=(10.0, 10.0), substeps=8, **options) -> World:
    """A world with robots (R 0.25) and obstacles (R 0.35) at the given centres;
    ``options``: World's keyword options (``direct_step``)."""
    sc = riskenv.Scenario()
    return World(
        workspace,
        sc.robot_radius,
        sc.obstacle_radius,
        np.asarray(robots, dtype=float).reshape(-1, 2),
        np.asarray(obstacles, dtype=float).reshape(-1, 2),
        sc.dt,
        substeps,
        max_speed_change=sc.max_relative_speed,
        **options,
    )


def fixed_env(starts, goals, obstacles=(), velocities=None, **overrides):
    """An env whose every episode starts from the given layout."""
    obstacles = tuple(map(tuple, obstacles))
    velocities = velocities if velocities is not None else [(0.0, 0.0)] * len(obstacles)
    placement = riskenv.FixedPlacement(
        tuple(map(tuple, starts)),
        tuple(map(tuple, goals)),
        obstacles,
        tuple(map(tuple, velocities)),
    )
    fields = {"obstacle_velocity_noise": 0.0, **overrides}
    scenario = riskenv.Scenario(
        name="fixed",
        n_robots=len(starts),
        n_obstacles=len(obstacles),
        placement=placement,
        **fields,
    )
    return riskenv.parallel_env(scenario)


@pytest.fixture(params=PRESETS)
def preset(request) -> str:
    """Every named preset scenario."""
    return request.param
