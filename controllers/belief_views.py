"""What a belief remembers of its sensor's views and misses, and the conditioning of a
missed track on its miss (a mixin of :class:`controllers.belief.ObstacleBelief`).

The clear-view bound of the MPC (:mod:`controllers.clearance`) reads the views; the
negative information (:mod:`controllers.negative`) conditions the missed tracks.
"""

from __future__ import annotations

import numpy as np

from riskenv.checks import is_integer


class MissMemory:
    """The views of the last steps and the miss streaks of an
    :class:`~controllers.belief.ObstacleBelief` (its ``_clear``, ``_streak`` and
    ``_unseen`` state, set by its ``reset``)."""

    def _remember_view(
        self, seen: np.ndarray, origin: np.ndarray | None, robots: np.ndarray | None
    ) -> None:
        """Keep this step's view: the observer, the range and what occluded it."""
        if origin is None:
            self._clear.clear()
            return
        x = self._x if self.kalman == "batched" else self._stacked()[0]
        discs, radii = self.misses.occluders(origin, robots, x[seen, :2])
        view = (np.array(origin, dtype=float), self.misses.max_range, discs, radii)
        self._clear.append((*view, self.misses.obstacle_radius))

    @property
    def missed_streak(self) -> np.ndarray:
        """(M,) int: consecutive updates up to now in which each track was missed."""
        return self._streak.copy()

    @property
    def unseen_fraction(self) -> np.ndarray:
        """(M,): the part of each track's predicted mass the sensor could not see at its
        last miss (:meth:`controllers.negative.MissModel.condition_with_view`)."""
        return self._unseen.copy()

    @property
    def miss_probability(self) -> float | None:
        """The likelihood of a miss in view the belief uses, or ``None`` without
        negative information."""
        return None if self.misses is None else self.misses.p_miss

    @property
    def views_remembered(self) -> int:
        """How many of the last steps' views :meth:`views` can give."""
        return len(self._clear) if self.misses is not None else 0

    def views(self, steps: int) -> list[tuple]:
        """The sensor's view in each of the last ``steps`` updates, as the arguments of
        :func:`controllers.clearance.hidden_distance` after the points: (observer,
        max_range, occluding discs, their radii, obstacle radius)."""
        if not (is_integer(steps) and 1 <= steps <= self.views_remembered):
            raise ValueError(
                f"steps must be an integer in [1, {self.views_remembered}], got {steps!r}"
            )
        return list(self._clear)[-steps:]

    def _condition_on_misses(
        self, missed: np.ndarray, seen: np.ndarray, origin: np.ndarray | None,
        robots: np.ndarray | None,
    ) -> None:  # fmt: skip
        """Condition the tracks ``missed`` (M,) on their miss, given what occluded the
        sensor then: the other robots and the obstacles measured this step."""
        x, P = (self._x, self._P) if self.kalman == "batched" else self._stacked()
        x_post, P_post, unseen = self.misses.condition_with_view(
            x[missed], P[missed], origin, robots, x[seen, :2]
        )
        self._unseen[missed] = unseen
        if self.kalman == "batched":
            self._x[missed], self._P[missed] = x_post, P_post
            return
        for k, j in enumerate(np.flatnonzero(missed)):
            kf = self._filters[j]
            kf.x, kf.P = x_post[k].reshape(4, 1), P_post[k]
