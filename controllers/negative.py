"""Negative information: what a step without a measurement says about an obstacle.

A track that is not measured is not only predicted. If the sensor would have measured
the obstacle at a point x (within ``max_range`` of the robot, in its line of sight),
the miss is unlikely there: the likelihood of "no detection" is

    ℓ(x) = p_miss  if x is visible,   1  otherwise,

and 0 outside the arena the obstacle's centre cannot leave, [r, W − r] × [r, H − r].
The position belief N(μ, Σ) is multiplied by ℓ and moment-matched back to a Gaussian
(:func:`missed_update`) on a fixed polar quadrature of the standard normal
(:func:`quadrature`), with no random draws; the velocity follows through its
correlation with the position, as in a Kalman update by a likelihood of the position
alone. A miss inside the visible region (ℓ constant over the belief) changes nothing,
so a sensor that sees everything (the default) gives the same belief as before.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from riskenv import Scenario


@lru_cache(maxsize=4)
def quadrature(n_radii: int = 12, n_angles: int = 32) -> np.ndarray:
    """Equal-weight nodes (n_radii · n_angles, 2) of the 2-D standard normal: the
    Rayleigh quantiles at the midpoints of n_radii equal-probability shells, n_angles
    directions each (midway between the axes), scaled to unit covariance exactly."""
    q = (np.arange(n_radii) + 0.5) / n_radii
    r = np.sqrt(-2.0 * np.log1p(-q))
    theta = 2.0 * np.pi * (np.arange(n_angles) + 0.5) / n_angles
    nodes = (r[:, None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)).reshape(-1, 2)
    return nodes / np.sqrt(np.mean(np.sum(nodes**2, axis=1)) / 2.0)


def visible(
    points: np.ndarray,
    observer: np.ndarray,
    max_range: float,
    discs: np.ndarray,
    radii: np.ndarray,
) -> np.ndarray:
    """(...) bool: an obstacle centred at ``points`` (..., 2) would be measured from
    ``observer`` (2,): within ``max_range`` and no disc (K, 2) of ``radii`` (K,) cuts
    the segment strictly (the sensor's rule, :func:`riskenv.sim.sensing.occluded`)."""
    ab = points - observer
    length2 = np.sum(ab * ab, axis=-1)
    seen = length2 <= max_range**2
    if len(discs):
        aq = discs - observer  # (K, 2)
        safe = np.where(length2 > 0, length2, 1.0)[..., None]
        s = np.clip(np.einsum("...i,ki->...k", ab, aq) / safe, 0.0, 1.0)  # (..., K)
        gap = aq - s[..., None] * ab[..., None, :]
        seen &= ~np.any(np.sum(gap * gap, axis=-1) < radii**2, axis=-1)
    return seen


def missed_update(
    x: np.ndarray, P: np.ndarray, likelihood: np.ndarray, nodes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The moment-matched posterior of states x (M, 4), P (M, 4, 4) given likelihoods
    (M, K) of the position at the nodes μ + L u_k (L Lᵀ = Σ, u = ``nodes`` (K, 2)).
    A track whose likelihoods are all equal, or all zero, is returned unchanged."""
    x, P = x.copy(), P.copy()
    top, low = likelihood.max(axis=1), likelihood.min(axis=1)
    change = (top > 0) & (top - low > 1e-12 * top)
    for j in np.flatnonzero(change):
        w = likelihood[j] / likelihood[j].sum()
        mean = w @ nodes
        spread = nodes - mean
        C = (w[:, None] * spread).T @ spread  # whitened posterior covariance
        L = np.linalg.cholesky(P[j, :2, :2])
        m_pos, S_pos = x[j, :2] + L @ mean, L @ C @ L.T
        G = np.linalg.solve(P[j, :2, :2], P[j, :2, 2:]).T  # velocity on position
        dP = S_pos - P[j, :2, :2]
        x[j, 2:] += G @ (m_pos - x[j, :2])
        P[j, 2:, 2:] += G @ dP @ G.T
        P[j, 2:, :2] = G @ S_pos
        P[j, :2, 2:] = P[j, 2:, :2].T
        x[j, :2], P[j, :2, :2] = m_pos, 0.5 * (S_pos + S_pos.T)
    return x, P


def miss_likelihood(
    points: np.ndarray,
    observer: np.ndarray | None,
    *,
    p_miss: float,
    max_range: float,
    discs: np.ndarray,
    radii: np.ndarray,
    arena: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """ℓ at ``points`` (..., 2): ``p_miss`` where visible from ``observer`` (``None``:
    nothing is known visible), 1 elsewhere inside ``arena`` (lower, upper corners of
    the centre's box), 0 outside it."""
    lo, hi = arena
    inside = np.all((points >= lo) & (points <= hi), axis=-1)
    out = inside.astype(float)
    if observer is not None:
        out[inside & visible(points, observer, max_range, discs, radii)] = p_miss
    return out


@dataclass(frozen=True)
class MissModel:
    """What a belief knows to condition a track on a miss: the sensor's range and miss
    probability (``p_miss`` raised to ``floor``), the discs that occlude (robots of
    ``robot_radius``, obstacles of ``obstacle_radius``, ``occlusion`` on) and the box
    the obstacle's centre stays in (``lower``, ``upper``). ``when``: ``"always"``, the
    sensor's view conditions every missed track; ``"mean"``, only those whose mean it
    would have seen (the others are kept to the arena only)."""

    p_miss: float
    max_range: float
    occlusion: bool
    robot_radius: float
    obstacle_radius: float
    lower: tuple[float, float]
    upper: tuple[float, float]
    when: str = "always"

    @classmethod
    def from_scenario(cls, scenario: Scenario, floor: float, when: str = "always") -> MissModel:
        """The scenario's sensor, radii and walls; a miss where visible has likelihood
        max(p_miss, ``floor``)."""
        c, r = scenario.sensor, scenario.obstacle_radius
        w, h = scenario.workspace
        return cls(
            max(c.p_miss, floor), c.max_range, c.occlusion, scenario.robot_radius, r,
            (r, r), (w - r, h - r), when,
        )  # fmt: skip

    def condition(
        self,
        x: np.ndarray,
        P: np.ndarray,
        observer: np.ndarray | None,
        robots: np.ndarray | None,
        obstacles: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """States x (M, 4), P (M, 4, 4) of tracks missed from ``observer`` (2,) (``None``:
        only the arena is used), conditioned on the miss; ``robots`` (K, 2) with the
        observer among them and ``obstacles`` (J, 2) measured this step occlude."""
        return self.condition_with_view(x, P, observer, robots, obstacles)[:2]

    def condition_with_view(
        self,
        x: np.ndarray,
        P: np.ndarray,
        observer: np.ndarray | None,
        robots: np.ndarray | None,
        obstacles: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`condition`, and (M,) f: the part of each track's predicted mass inside
        the arena that the sensor could not see (the quadrature's share of nodes)."""
        nodes = quadrature()
        L = np.linalg.cholesky(P[:, :2, :2])
        points = x[:, None, :2] + np.einsum("mij,kj->mki", L, nodes)  # (M, K, 2)
        discs, radii = self.occluders(observer, robots, obstacles)
        box = (np.asarray(self.lower), np.asarray(self.upper))
        like = miss_likelihood(
            points, observer, p_miss=self.p_miss, max_range=self.max_range, discs=discs,
            radii=radii, arena=box,
        )  # fmt: skip
        inside = like > 0
        hidden = inside & (like == 1.0) if observer is not None else inside
        unseen = hidden.sum(axis=1) / np.maximum(inside.sum(axis=1), 1)
        if self.when == "mean" and observer is not None:  # the sensor's view only for these
            in_view = visible(x[:, :2], observer, self.max_range, discs, radii)
            arena_only = miss_likelihood(points, None, p_miss=self.p_miss,
                                         max_range=self.max_range, discs=discs, radii=radii,
                                         arena=box)  # fmt: skip
            like = np.where(in_view[:, None], like, arena_only)
        return (*missed_update(x, P, like, nodes), unseen)

    def occluders(
        self, observer: np.ndarray | None, robots: np.ndarray | None, obstacles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The discs (K, 2) and radii (K,) that cut the sensor's view from ``observer``:
        the other ``robots`` and the ``obstacles`` measured (none without occlusion)."""
        return self._occluders(observer, robots, obstacles)

    def _occluders(
        self, observer: np.ndarray | None, robots: np.ndarray | None, obstacles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if not self.occlusion or observer is None:
            return np.empty((0, 2)), np.empty(0)
        others = np.empty((0, 2)) if robots is None else robots[np.any(robots != observer, axis=1)]
        discs = np.concatenate([others, obstacles])
        radii = np.concatenate(
            [np.full(len(others), self.robot_radius), np.full(len(obstacles), self.obstacle_radius)]
        )
        return discs, radii
