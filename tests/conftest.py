"""Shared test setup: headless pygame, and small helpers to build envs, worlds and planning problems."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np
import pytest

import riskenv
from controllers.cost import PlanningProblem
from riskenv.sim.world import World

PRESETS = riskenv.scenarios.names()

DT = 0.2
FAR = 100.0  # walls this far away never act


def problem(
    position=(0.0, 0.0),
    goal=(0.0, 0.0),
    *,
    horizon=1,
    last_command=(0.0, 0.0),
    obstacles=(),
    r_safe=1.0,
    others=(),
    r_rr=0.6,
    lower=(-FAR, -FAR),
    upper=(FAR, FAR),
) -> PlanningProblem:
    """A problem with still obstacles and still robots at the given centres."""
    means = np.asarray(obstacles, dtype=float).reshape(1, -1, 2).repeat(horizon, axis=0)
    robots = np.asarray(others, dtype=float).reshape(-1, 1, 2).repeat(horizon, axis=1)
    return PlanningProblem(
        position=np.asarray(position, dtype=float),
        goal=np.asarray(goal, dtype=float),
        last_command=np.asarray(last_command, dtype=float),
        dt=DT,
        obstacle_means=means,
        r_safe=np.full(means.shape[:2], r_safe),
        others=robots,
        r_rr=r_rr,
        lower=np.asarray(lower, dtype=float),
        upper=np.asarray(upper, dtype=float),
    )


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
