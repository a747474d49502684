"""Baseline controllers on riskenv's public API: deterministic MPC, ORCA and PPO
(:mod:`baselines.ppo`, which needs the ``learn`` extra and is not imported here)."""

from baselines.dmpc import DeterministicMPC
from baselines.orca import orca_velocities
from baselines.rvo import ORCAConfig, ORCAPolicy, RiskAwareORCA

__all__ = ["DeterministicMPC", "ORCAConfig", "ORCAPolicy", "RiskAwareORCA", "orca_velocities"]
