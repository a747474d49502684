"""Controllers built on riskenv's public API: the risk-bounded MPC and its Kalman belief."""

from controllers.belief import BeliefConfig, ObstacleBelief
from controllers.cost import CostWeights, PlanningProblem, cost, cost_and_gradient, rollout
from controllers.mpc import SOLVERS, MPCConfig, RiskBoundedMPC, SolveResult, solve
from controllers.risk import B_OBS, B_RR, kappa, r_rr, r_safe, sigma_max

__all__ = [
    "B_OBS",
    "B_RR",
    "SOLVERS",
    "BeliefConfig",
    "CostWeights",
    "MPCConfig",
    "ObstacleBelief",
    "PlanningProblem",
    "RiskBoundedMPC",
    "SolveResult",
    "cost",
    "cost_and_gradient",
    "kappa",
    "r_rr",
    "r_safe",
    "rollout",
    "sigma_max",
    "solve",
]
