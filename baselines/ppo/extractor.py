"""A features extractor that does not depend on team size: one encoder per neighbour kind.

The flat MLP of the shipped checkpoint reads neighbour slot k as its own input, so a
network trained with 2 neighbours never learns what a 5th one means. Here every
obstacle row is encoded by one shared network φ_obs and every robot row by φ_robot
(each row joined with the robot's own entries, as SARL's pairwise embedding
e_i = φ(s, w_i)), absent rows (``PRESENT`` 0) are masked out, and the embeddings are
pooled in an order-free way:

* ``"deepsets"`` (Zaheer et al. 2017): the masked mean and the masked max of the
  embeddings;
* ``"attention"`` (SARL, Chen et al. 2019): a score α_i = ψ(e_i, mean e) per
  neighbour, softmax over the present ones, and Σ softmax(α)_i · h_i of the
  embeddings h_i.

The output is [own embedding, obstacle pool, robot pool], on which SB3's policy and
value heads (``net_arch``) sit. An absent row is zeroed before it is encoded, so it
cannot change the output whatever it holds; a kind with no neighbour present pools
to zeros. Use as ``policy_kwargs={"features_extractor_class": NeighbourExtractor,
"features_extractor_kwargs": {...}}`` (:func:`policy_kwargs`).
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F

from baselines.ppo.features import NEIGHBOUR, OWN, PRESENT, FeatureConfig
from riskenv.checks import is_integer

POOLINGS = ("deepsets", "attention")
EXTRACTORS = ("flat", *POOLINGS)
"""``flat``: SB3's default (the shipped checkpoint's MLP); the others: this module's."""


def _mlp(inputs: int, width: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU())


def _check_slots(name: str, value: Any) -> int:
    if not (is_integer(value) and value >= 1):
        raise ValueError(
            f"{name} must be an integer >= 1 for the neighbour extractor (one slot at "
            f"least, absent neighbours are masked), got {value!r}"
        )
    return int(value)


class NeighbourPool(nn.Module):
    """One neighbour kind: the shared encoder of its rows and the order-free pooling."""

    def __init__(self, width: int, pooling: str) -> None:
        super().__init__()
        self.pooling = pooling
        self.encode = _mlp(NEIGHBOUR + OWN, width)
        if pooling == "attention":
            self.score = nn.Sequential(nn.Linear(2 * width, width), nn.ReLU(), nn.Linear(width, 1))
            self.value = nn.Sequential(nn.Linear(width, width), nn.ReLU())
        self.size = 2 * width if pooling == "deepsets" else width

    def forward(self, own: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """(B, size) pool of ``rows`` (B, K, NEIGHBOUR) seen from ``own`` (B, OWN)."""
        present = rows[..., PRESENT] > 0.5  # (B, K)
        mask = present[..., None].to(rows.dtype)
        rows = torch.where(present[..., None], rows, torch.zeros_like(rows))
        # the first layer on [own, row] split in two: its own part once per robot, not
        # once per row (the same weights, so checkpoints load unchanged)
        first, second = self.encode[0], self.encode[2]
        hidden = F.linear(rows, first.weight[:, OWN:])
        hidden = torch.relu(hidden + F.linear(own, first.weight[:, :OWN], first.bias)[:, None])
        e = torch.relu(second(hidden)) * mask  # (B, K, width), absent rows 0
        count = mask.sum(dim=1).clamp(min=1.0)  # (B, 1)
        mean = e.sum(dim=1) / count
        if self.pooling == "deepsets":
            # e >= 0 (a ReLU's) and absent rows are 0: the plain max is the max over the
            # present rows, and both pools are 0 when none is present
            return torch.cat([mean, e.max(dim=1).values], -1)
        score = self.score(torch.cat([e, mean[:, None, :].expand_as(e)], dim=-1))[..., 0]
        score = torch.where(present, score, torch.full_like(score, -1e9))
        weight = torch.softmax(score, dim=1) * mask[..., 0]  # all absent: 0
        return (weight[..., None] * self.value(e)).sum(dim=1)


class NeighbourExtractor(BaseFeaturesExtractor):
    """SB3 features extractor over the :mod:`features <baselines.ppo.features>` vector.

    Args:
        observation_space: the features' ``Box`` of ``nearest_obstacles`` and
            ``nearest_robots`` slots (:meth:`FeatureConfig.space`).
        nearest_obstacles / nearest_robots: the slot counts (each >= 1).
        pooling: ``"deepsets"`` or ``"attention"`` (module doc).
        width: the embeddings' width.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        nearest_obstacles: int = 6,
        nearest_robots: int = 7,
        pooling: str = "deepsets",
        width: int = 64,
    ) -> None:
        k_obs = _check_slots("nearest_obstacles", nearest_obstacles)
        k_rob = _check_slots("nearest_robots", nearest_robots)
        if pooling not in POOLINGS:
            raise ValueError(f"pooling must be one of {POOLINGS}, got {pooling!r}")
        if not (is_integer(width) and width >= 1):
            raise ValueError(f"width must be an integer >= 1, got {width!r}")
        size = OWN + NEIGHBOUR * (k_obs + k_rob)
        if observation_space.shape != (size,):
            raise ValueError(
                f"observations of shape {observation_space.shape} do not hold {k_obs} obstacle "
                f"and {k_rob} robot slots (size {size})"
            )
        obstacles, robots = NeighbourPool(width, pooling), NeighbourPool(width, pooling)
        super().__init__(observation_space, width + obstacles.size + robots.size)
        self.slots = (k_obs, k_rob)
        self.own = nn.Sequential(nn.Linear(OWN, width), nn.ReLU())
        self.obstacles, self.robots = obstacles, robots

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        k_obs, k_rob = self.slots
        own = observations[:, :OWN]
        split = OWN + NEIGHBOUR * k_obs
        obstacle_rows = observations[:, OWN:split].reshape(-1, k_obs, NEIGHBOUR)
        robot_rows = observations[:, split:].reshape(-1, k_rob, NEIGHBOUR)
        return torch.cat(
            [self.own(own), self.obstacles(own, obstacle_rows), self.robots(own, robot_rows)],
            dim=-1,
        )


def policy_kwargs(extractor: str, features: FeatureConfig, width: int = 64) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` entries of ``extractor`` (:data:`EXTRACTORS`) on ``features``;
    ``{}`` for ``"flat"``."""
    if extractor not in EXTRACTORS:
        raise ValueError(f"extractor must be one of {EXTRACTORS}, got {extractor!r}")
    if extractor == "flat":
        return {}
    kwargs = {
        "nearest_obstacles": features.nearest_obstacles,
        "nearest_robots": features.nearest_robots,
        "pooling": extractor,
        "width": width,
    }
    return {"features_extractor_class": NeighbourExtractor, "features_extractor_kwargs": kwargs}


def extractor_of(policy: Any) -> str:
    """The :data:`EXTRACTORS` name of an SB3 policy's features extractor."""
    found = policy.features_extractor
    return found.obstacles.pooling if isinstance(found, NeighbourExtractor) else "flat"
