"""The belief's reference path: one filterpy ``KalmanFilter`` per obstacle
(``BeliefConfig(kalman="filterpy")``), a mixin of :class:`controllers.belief.ObstacleBelief`.

The batched path (:mod:`controllers.kalman`) gives the same numbers to 1e-12
(``tests/test_belief.py``, ``tests/test_contact_belief.py``).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter


class FilterpyTracks:
    """The time and measurement updates of an :class:`~controllers.belief.ObstacleBelief`
    on its ``_filters``, one ``KalmanFilter`` per obstacle (``None`` until first seen)."""

    def _filterpy_update(self, z: np.ndarray, seen: np.ndarray, origin: np.ndarray | None) -> None:
        """:meth:`_batched_update` with a filterpy ``KalmanFilter`` per obstacle."""
        x, P = self._stacked()
        if self.world is not None and self._tracked.any():  # every track's prior at once
            prior = np.full_like(x, np.nan), np.full_like(P, np.nan)
            t = self._tracked
            prior[0][t], prior[1][t] = self._prior(
                x[t], P[t], self._q(x[t]), self._robots_then, spread=seen[t]
            )
        for j in range(self.n_obstacles):
            kf = self._filters[j]
            if kf is None:
                if seen[j]:
                    self._filters[j] = self._new_filter(z[j], origin)
                continue
            if self.world is None:
                kf.predict()
            else:
                kf.x, kf.P = prior[0][j].reshape(4, 1), prior[1][j].copy()
            if not seen[j]:
                continue
            R = self.sensing.covariances(kf.x[:2, 0][None], origin)[0]
            kf.update(z[j].reshape(2, 1), R=R)
            if self.world is not None and kf.mahalanobis**2 > self.nis_limit:
                self.manoeuvres += 1  # a manoeuvre: redo it, widened
                others = np.delete(prior[0][:, :2], j, axis=0)  # NaN rows push nothing
                xm, Pm = self._widened(x[j : j + 1], P[j : j + 1], others)
                kf.x, kf.P = xm[0].reshape(4, 1), Pm[0]
                kf.update(z[j].reshape(2, 1), R=R)

    def _stacked(self) -> tuple[np.ndarray, np.ndarray]:
        """The filters' means (M, 4) and covariances (M, 4, 4), NaN without a track."""
        x, P = np.full((self.n_obstacles, 4), np.nan), np.full((self.n_obstacles, 4, 4), np.nan)
        for j, kf in enumerate(self._filters):
            if kf is not None:
                x[j], P[j] = kf.x[:, 0], kf.P
        return x, P

    def _new_filter(self, z: np.ndarray, origin: np.ndarray | None) -> KalmanFilter:
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.F, kf.H, kf.Q, kf.R = self.F.copy(), self.H.copy(), self.Q.copy(), self.R.copy()
        x, P = self._first(z[None], origin)
        kf.x, kf.P = x[0].reshape(4, 1), P[0]
        return kf
