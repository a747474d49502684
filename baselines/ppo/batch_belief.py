"""Every robot's obstacle belief of a batch of copies at once (:mod:`controllers.belief`).

Robot i of copy c keeps M Kalman filters; here the filters of all robots of all copies
of one scenario are stacked, ``(copies · robots · obstacles, 4)``, and run through the
same batched kernels one :class:`~controllers.belief.ObstacleBelief` uses
(:mod:`controllers.kalman`), with the same parameters (built by
``ObstacleBelief.from_scenario``): the paper's constant-velocity filter, or the
reflecting one with its manoeuvre redo. Each filter's arithmetic is independent of the
others, so stacking changes no number (``tests/test_ppo_batch_features.py`` holds it
to ``controllers.belief`` robot by robot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controllers import kalman
from controllers.belief import BeliefConfig, ObstacleBelief
from riskenv import Scenario


class BatchBelief:
    """Beliefs of every robot of ``scenarios`` (one per copy), padded to (B, N, M)."""

    def __init__(self, scenarios: Sequence[Scenario], config: BeliefConfig) -> None:
        self.n_robots = max(s.n_robots for s in scenarios)
        self.n_obstacles = max(s.n_obstacles for s in scenarios)
        b, n, m = len(scenarios), self.n_robots, self.n_obstacles
        self.mean = np.zeros((b, n, m, 4))
        self.cov = np.zeros((b, n, m, 4, 4))
        self.initialised = np.zeros((b, n), dtype=bool)
        kinds: dict[Scenario, list[int]] = {}
        for c, s in enumerate(scenarios):
            kinds.setdefault(s, []).append(c)
        self._kinds = [
            (ObstacleBelief.from_scenario(s, config), np.array(copies), s.n_robots, s.n_obstacles)
            for s, copies in kinds.items()
        ]

    def reset(self, copies: np.ndarray) -> None:
        """Forget the beliefs of ``copies`` (new episodes)."""
        self.initialised[copies] = False

    def update(self, measurements: np.ndarray, robots: np.ndarray) -> None:
        """Fuse (B, N, M, 2) measurements into the beliefs of the (B, N) ``robots``."""
        for belief, copies, n, m in self._kinds:
            if not m:
                continue
            pick = np.zeros((self.mean.shape[0], self.n_robots), dtype=bool)
            pick[copies, :n] = robots[copies, :n]
            if not pick.any():
                continue
            z = measurements[pick][:, :m].reshape(-1, 2).astype(float)
            x = self.mean[pick][:, :m].reshape(-1, 4)
            P = self.cov[pick][:, :m].reshape(-1, 4, 4)
            first = np.repeat(~self.initialised[pick], m)
            x, P = self._update(belief, x, P, z, first)
            k = int(pick.sum())
            mean, cov = self.mean[pick], self.cov[pick]
            mean[:, :m], cov[:, :m] = x.reshape(k, m, 4), P.reshape(k, m, 4, 4)
            self.mean[pick], self.cov[pick] = mean, cov
        self.initialised |= robots

    @staticmethod
    def _update(belief: ObstacleBelief, x: np.ndarray, P: np.ndarray, z: np.ndarray,
                first: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """ObstacleBelief.update's "batched" step for stacked filters; ``first`` filters
        start from their measurement (x = [z, 0, 0], P = P0)."""
        s2, v2 = belief.sigma_meas**2, belief.initial_speed_std**2
        out_x, out_P = x.copy(), P.copy()
        out_x[first] = np.hstack([z[first], np.zeros_like(z[first])])
        out_P[first] = np.diag([s2, s2, v2, v2])
        go = ~first
        if not go.any():
            return out_x, out_P
        xs, Ps, zs, H, R = x[go], P[go], z[go], belief.H, belief.R
        if belief.world is None:
            out_x[go], out_P[go] = kalman.update(*kalman.predict(xs, Ps, belief.F, belief.Q),
                                                 zs, H, R)[:2]  # fmt: skip
            return out_x, out_P
        w = belief.world
        model = {"dt": belief.dt, "q_pos": belief.position_noise,
                 "workspace": np.asarray(w.workspace, dtype=float), "radius": w.radius,
                 "max_speed": w.max_speed}  # fmt: skip
        prior = kalman.reflected_step(xs, Ps, q_vel=belief.velocity_noise, **model)
        post_x, post_P, nis = kalman.update(*prior, zs, H, R)
        redo = nis > belief.nis_limit
        if redo.any():
            q = math.hypot(belief.velocity_noise, belief.manoeuvre_noise)
            prior = kalman.reflected_step(xs[redo], Ps[redo], q_vel=q, **model)
            post_x[redo], post_P[redo], _ = kalman.update(*prior, zs[redo], H, R)
        out_x[go], out_P[go] = post_x, post_P
        return out_x, out_P
