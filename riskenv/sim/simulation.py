"""One episode of the world, with no RL API: physics, obstacle motion, sensing, goals.

:class:`Simulation` is what the PettingZoo adapter (and any other front end, e.g. a
harness that does not want dicts) drives: ``reset(layout, seeds)`` then
``step(commands)`` with an (N, 2) array of velocity commands. It owns the pymunk
:class:`~riskenv.sim.world.World`, the hidden obstacle motion, every robot's noisy
measurements, arrival and parking, and feeds the ground-truth
:class:`~riskenv.sim.metrics.EpisodeRecorder`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from riskenv.scenarios.placement import Layout
from riskenv.scenarios.scenario import Scenario
from riskenv.sim.metrics import EpisodeRecorder
from riskenv.sim.obstacles import FLOAT_PATH_MAX, obstacle_motion, obstacle_step_floats
from riskenv.sim.render import Frame
from riskenv.sim.sensing import Sensor
from riskenv.sim.world import CollisionEvent, World


class StepResult(NamedTuple):
    """What one Δt changed, per robot ``(N, …)``: arrivals, contacts and distances."""

    arrived: np.ndarray  # (N,) bool: reached the goal in this step (and is now parked)
    touched: np.ndarray  # (N,) bool: touched anything during this step
    distance_before: np.ndarray  # (N,) m to the goal before the step
    distance: np.ndarray  # (N,) m to the goal after it
    events: list[CollisionEvent]


class Simulation:
    """The scenario's world for one episode at a time; all state is ground truth."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.recorder = EpisodeRecorder(scenario.dt)
        self.world: World | None = None
        self.sensor = Sensor(
            scenario.sensor, scenario.sigma_meas, scenario.robot_radius, scenario.obstacle_radius
        )
        self._motion_model = {
            "noise_std": scenario.obstacle_velocity_noise, "max_speed": scenario.obstacle_max_speed,
            "radius": scenario.obstacle_radius, "workspace": scenario.workspace, "dt": scenario.dt,
        }  # fmt: skip

    def close(self) -> None:
        """Release the physics of the last episode, if any (:meth:`World.close`): its
        state and metrics can still be read, but it cannot step until ``reset``."""
        if self.world is not None:
            self.world.close()

    def reset(
        self, layout: Layout, motion: np.random.Generator, sensing: np.random.Generator
    ) -> None:
        """Start from ``layout``; ``motion`` drives obstacle noise, ``sensing`` measurements."""
        sc = self.scenario
        self._motion, self._sensing = motion, sensing
        self.close()  # the last episode's space, released
        self.world = World(
            sc.workspace, sc.robot_radius, sc.obstacle_radius, layout.starts,
            layout.obstacle_positions, sc.dt, sc.physics_substeps,
            max_speed_change=sc.max_relative_speed,
        )  # fmt: skip
        self.goals = np.array(layout.goals, dtype=float)
        self._obstacle_velocities = np.array(layout.obstacle_velocities, dtype=float)
        self.positions = self.world.robot_positions()
        self.velocities = np.zeros_like(self.positions)
        self.distance = _distances(self.positions, self.goals)
        self.active = np.ones(sc.n_robots, dtype=bool)
        self._truth = truth = self.world.obstacle_positions()  # read-only from here
        self.sensor.reset(self.positions, truth, self._sensing)
        self.recorder.reset(self.positions, truth, self.goals)

    @property
    def measurements(self) -> np.ndarray:
        """(N, M, 2) each robot's last delivered measurement of each obstacle (m)."""
        return self.sensor.measurements

    @property
    def measured(self) -> np.ndarray:
        """(N, M) bool: which of :attr:`measurements` were delivered this step."""
        return self.sensor.measured

    @property
    def obstacle_velocities(self) -> np.ndarray:
        """(M, 2) the obstacles' true velocities this step (m/s), from their motion model."""
        return self._obstacle_velocities.copy()

    @property
    def steps(self) -> int:
        """Control steps since reset."""
        return self.world.steps

    def step(self, commands: np.ndarray) -> StepResult:
        """Advance Δt with (N, 2) velocity commands (m/s, already in the box).

        Commands of robots that have arrived are ignored; a robot that arrives is parked.
        """
        sc, world = self.scenario, self.world
        model = self._motion_model
        if sc.n_obstacles <= FLOAT_PATH_MAX:  # the same doubles, fewer numpy calls
            velocities, manoeuvres = obstacle_step_floats(
                self._obstacle_velocities, self._truth, self._motion, **model
            )
        else:
            motion = obstacle_motion(self._obstacle_velocities, self._truth, self._motion, **model)
            velocities, manoeuvres = motion.velocities, motion.manoeuvres
        self._obstacle_velocities = velocities
        events = world.step(commands, velocities)
        manoeuvres = manoeuvres | world.obstacle_contacts()
        positions = world.robot_positions()
        self.velocities = (positions - self.positions) / sc.dt
        self.positions = positions
        before, self.distance = self.distance, _distances(positions, self.goals)
        arrived = self.active & (self.distance <= sc.goal_tolerance)
        if True in arrived.tolist():  # arrived.any(), without its reduction's cost
            for i in np.flatnonzero(arrived):
                world.park(int(i))
            self.active &= ~arrived
        if False in self.active.tolist():
            self.velocities[~self.active] = 0.0  # a parked robot is a still disc from now on
        self._truth = truth = world.obstacle_positions()
        self.sensor.observe(positions, truth)
        self.recorder.record(positions, truth, arrived, events, manoeuvres)
        return StepResult(arrived, world.touched(), before, self.distance.copy(), events)

    def frame(self, overlays: tuple = ()) -> Frame:
        """A snapshot for the renderer."""
        sc = self.scenario
        return Frame(
            workspace=sc.workspace,
            robot_radius=sc.robot_radius,
            obstacle_radius=sc.obstacle_radius,
            robots=self.positions,
            goals=self.goals,
            parked=~self.active,
            obstacles=self.world.obstacle_positions(),
            measurements=self.measurements,
            time=self.world.time,
            overlays=overlays,
        )


def _distances(positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N,) distance of each robot to its goal (m)."""
    offset = positions - goals
    return np.hypot(offset[:, 0], offset[:, 1])
