"""riskenv: multi-robot collision avoidance under perception uncertainty, as a PettingZoo env.

import riskenv
env = riskenv.parallel_env("paper-3r2o")
obs, infos = env.reset(seed=7)
"""

from riskenv import scenarios
from riskenv.envs.navigation import RiskNavEnv, env, parallel_env
from riskenv.envs.observation import Observation, ObservationLayout
from riskenv.envs.rewards import RewardWeights
from riskenv.envs.single_agent import SingleRobotNavEnv, register
from riskenv.envs.vector import VectorRiskNavEnv, vector_env
from riskenv.scenarios.patterns import CirclePlacement, CrossingPlacement, LanesPlacement
from riskenv.scenarios.placement import FixedPlacement, Layout, PlacementError, RandomPlacement
from riskenv.scenarios.scenario import Scenario
from riskenv.sim.metrics import EpisodeMetrics, EpisodeRecorder
from riskenv.sim.overlays import Circle, Polyline
from riskenv.sim.world import CollisionEvent

__version__ = "0.1.0"

register()  # gymnasium.make("riskenv/SingleRobotNav-v0", scenario=...)
del register

__all__ = [
    "Circle",
    "CirclePlacement",
    "CollisionEvent",
    "CrossingPlacement",
    "EpisodeMetrics",
    "EpisodeRecorder",
    "FixedPlacement",
    "LanesPlacement",
    "Layout",
    "Observation",
    "ObservationLayout",
    "PlacementError",
    "Polyline",
    "RandomPlacement",
    "RewardWeights",
    "RiskNavEnv",
    "Scenario",
    "SingleRobotNavEnv",
    "VectorRiskNavEnv",
    "env",
    "parallel_env",
    "scenarios",
    "vector_env",
]
