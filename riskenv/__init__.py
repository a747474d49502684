"""riskenv: multi-robot collision avoidance under perception uncertainty, as a PettingZoo env.

import riskenv
env = riskenv.parallel_env("paper-3r2o")
obs, infos = env.reset(seed=7)
"""

from riskenv import scenarios
from riskenv.env import RiskNavEnv, env, parallel_env
from riskenv.metrics import EpisodeMetrics, EpisodeRecorder
from riskenv.observation import Observation, ObservationLayout
from riskenv.overlays import Circle, Polyline
from riskenv.patterns import CirclePlacement, CrossingPlacement, LanesPlacement
from riskenv.placement import FixedPlacement, Layout, PlacementError, RandomPlacement
from riskenv.rewards import RewardWeights
from riskenv.scenario import Scenario
from riskenv.single_agent import SingleRobotNavEnv, register
from riskenv.vector import VectorRiskNavEnv, vector_env
from riskenv.world import CollisionEvent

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
