"""Per-robot obstacle belief: one constant-velocity Kalman filter per obstacle (paper §3.3).

State s = [x, y, vx, vy]ᵀ, transition F(Δt), H = [I 0], R from the sensor (σ_meas² I for
the paper's, :mod:`controllers.measurement`) and a diagonal
Q = diag(q_pos², q_pos², q_vel², q_vel²). Arrays at this boundary are (M, 2) / (M, 2, 2);
filterpy's column vectors stay inside. ``predict(N)`` propagates without updates for the
MPC horizon: μ_{k+i} = F^i μ_k, Σ_{k+i} = F Σ_{k+i-1} Fᵀ + Q.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike
from scipy.stats import chi2

from controllers import kalman as batch
from controllers.belief_config import KALMANS, MODELS, BeliefConfig, KnownWorld, belief_config
from controllers.belief_filterpy import FilterpyTracks
from controllers.belief_views import MissMemory
from controllers.measurement import MeasurementModel, ObserverHistory
from controllers.motion import (
    constant_velocity_model,
    contact_probability,
    pushed_apart,
    reflected_step,
)
from controllers.negative import MissModel
from riskenv import Scenario
from riskenv.checks import is_integer, is_number
from riskenv.scenarios.sensor import SensorConfig

CLEAR_HISTORY = 12
"""How many steps' views a belief remembers (:meth:`ObstacleBelief.views`)."""

__all__ = ["KALMANS", "MODELS", "BeliefConfig", "KnownWorld", "ObstacleBelief", "belief_config"]


def _non_negative(value: object) -> bool:
    return is_number(value) and value >= 0


class ObstacleBelief(MissMemory, FilterpyTracks):
    """One robot's belief over M obstacles: a Kalman filter per obstacle (paper §3.3).

    A track starts at an obstacle's first measurement z: x = [z, 0, 0],
    P = diag(R, s², s²) with R the measurement covariance and s = ``initial_speed_std``
    (the obstacle is assumed still, with a speed uncertainty as large as its speed);
    until then its state is NaN. Each later :meth:`update` runs a time update of every
    track, then filterpy's ``update(z)`` for those measured this step; an unmeasured
    one is predicted only, so its covariance grows. Without ``world`` the time update
    is the paper's ``predict()`` with (F, Q); with it, the step of
    :func:`controllers.motion.reflected_step` (walls, speed cap), and a step whose
    normalised innovation exceeds ``nis_limit`` is redone with the velocity noise
    raised by ``manoeuvre_noise``. R comes from the sensor
    (:class:`~controllers.measurement.MeasurementModel`). With a latency of L steps
    the filters run at the time the measurements were taken, t − L, and
    :attr:`state` and :meth:`predict` carry them L steps forward to now. Build it with
    :meth:`from_scenario`.

    Args:
        n_obstacles: M >= 0.
        dt: step Δt in s. sigma_meas: measurement noise σ_meas in m per axis.
        position_noise, velocity_noise: q_pos (m) and q_vel (m/s) per step.
        initial_speed_std: s in m/s.
        world: the walls and speed cap the belief knows, or ``None`` (the paper's model).
        manoeuvre_noise: m/s; nis_limit: yᵀS⁻¹y above which a step is a manoeuvre.
        kalman: ``"batched"`` (stacked arrays, :mod:`controllers.kalman`) or
            ``"filterpy"`` (a ``KalmanFilter`` per obstacle, the reference).
        sensor: the scenario's sensor; ``None``: the Gaussian one with ``sigma_meas``.
        contact_distance: with ``world``, a track whose mean is within this distance
            of a robot given to :meth:`update` gets ``manoeuvre_noise`` in that step's
            time update; ``None``: never.
        misses: with ``world``, how a step without a measurement conditions a track
            (:class:`controllers.negative.MissModel`); ``None``: prediction only.
        contact_radii: with ``world``, (R_obs, R_robot): every time update pushes
            overlapping means apart and off the robots given to :meth:`update` (where
            they were when the measurements were taken), every prediction over the
            horizon pushes the tracks apart only (:func:`controllers.motion.pushed_apart`);
            ``None``: no contacts.
        contact_noise: with ``contact_radii``, the velocity std (m/s) a track takes in a
            time update in proportion to its probability of a contact
            (:func:`controllers.motion.contact_probability`): variance
            ``contact_noise² · π_c`` per axis; ``None``: none.
    """

    def __init__(
        self,
        n_obstacles: int,
        *,
        dt: float,
        sigma_meas: float,
        position_noise: float,
        velocity_noise: float,
        initial_speed_std: float,
        world: KnownWorld | None = None,
        manoeuvre_noise: float = 0.0,
        nis_limit: float = math.inf,
        kalman: str = "batched",
        sensor: SensorConfig | None = None,
        contact_distance: float | None = None,
        misses: MissModel | None = None,
        contact_radii: tuple[float, float] | None = None,
        contact_noise: float | None = None,
    ) -> None:
        if not (is_integer(n_obstacles) and n_obstacles >= 0):
            raise ValueError(f"n_obstacles must be an integer >= 0, got {n_obstacles!r}")
        if not (_non_negative(dt) and dt > 0):
            raise ValueError(f"dt must be a number > 0, got {dt!r}")
        if kalman not in KALMANS:
            raise ValueError(f"kalman must be one of {KALMANS}, got {kalman!r}")
        named = {
            "sigma_meas": sigma_meas,
            "position_noise": position_noise,
            "velocity_noise": velocity_noise,
            "initial_speed_std": initial_speed_std,
            "manoeuvre_noise": manoeuvre_noise,
            **({} if contact_noise is None else {"contact_noise": contact_noise}),
        }
        for key, value in named.items():
            if not _non_negative(value):
                raise ValueError(f"{key} must be a number >= 0, got {value!r}")
        self.n_obstacles = int(n_obstacles)
        self.dt, self.sigma_meas = float(dt), float(sigma_meas)
        self.initial_speed_std = float(initial_speed_std)
        self.world = world
        self.position_noise, self.velocity_noise = float(position_noise), float(velocity_noise)
        self.manoeuvre_noise, self.nis_limit = float(manoeuvre_noise), float(nis_limit)
        self.F, self.Q = constant_velocity_model(self.dt, position_noise, velocity_noise)
        if world is not None:  # its time update is reflected_step's, not F and Q
            self._walls = np.asarray(world.workspace, dtype=float)
        self.sensing = MeasurementModel(sensor or SensorConfig(), self.sigma_meas)
        self.latency = self.sensing.sensor.latency_steps
        self._observers = ObserverHistory(self.latency)
        self._robot_history = ObserverHistory(self.latency)
        self.misses = misses if world is not None else None
        self._v2 = self.initial_speed_std**2  # the velocity prior of a first measurement
        self._manoeuvre_q = math.hypot(self.velocity_noise, self.manoeuvre_noise)
        self.H = np.hstack([np.eye(2), np.zeros((2, 2))])
        self.R = self.sigma_meas**2 * np.eye(2)
        self.kalman = kalman
        self.contact_distance = contact_distance
        self.contact_radii = None if world is None else contact_radii
        self.contact_noise = None if self.contact_radii is None else contact_noise
        self._robots: np.ndarray | None = None
        self._robots_then: np.ndarray | None = None
        self.manoeuvres = 0  # steps redone with the manoeuvre noise, since construction
        self.reset()

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, config: BeliefConfig | None = None
    ) -> ObstacleBelief:
        """The belief for ``scenario``'s obstacles: Δt, σ_meas, the sensor, M, and for
        ``"reflect"`` the walls, radius and speed cap, from it; defaults as
        :class:`BeliefConfig` says."""
        config = config if config is not None else BeliefConfig()
        cv = config.model == "cv"
        q_pos = config.position_noise
        q_vel = config.velocity_noise
        s = config.initial_speed_std
        if s is None:
            lo, hi = scenario.obstacle_speed
            mean_square = (lo * lo + lo * hi + hi * hi) / 3  # E[s²], s ~ U(lo, hi)
            s = scenario.obstacle_max_speed if cv else math.sqrt(mean_square / 2)
        world = None if cv else KnownWorld(
            scenario.workspace, scenario.obstacle_radius, scenario.obstacle_max_speed
        )  # fmt: skip
        return cls(
            scenario.n_obstacles,
            dt=scenario.dt,
            sigma_meas=scenario.sigma_meas,
            position_noise=(0.02 if cv else 0.0) if q_pos is None else q_pos,
            velocity_noise=scenario.obstacle_velocity_noise if q_vel is None else q_vel,
            initial_speed_std=s,
            world=world,
            manoeuvre_noise=0.0 if cv else config.manoeuvre_noise,
            nis_limit=math.inf
            if cv or not config.innovation_gate
            else float(chi2.isf(config.innovation_gate, 2)),
            kalman=config.kalman,
            sensor=scenario.sensor,
            contact_distance=None
            if cv or config.contact_margin is None
            else scenario.robot_radius + scenario.obstacle_radius + config.contact_margin,
            misses=None
            if cv or config.negative_information == "off"
            else MissModel.from_scenario(scenario, config.miss_floor, config.negative_information),
            contact_radii=(scenario.obstacle_radius, scenario.robot_radius)
            if config.contacts in ("push", "spread")
            else None,
            contact_noise=None
            if config.contact_spread is None
            else config.contact_spread * scenario.obstacle_max_speed,
        )

    @property
    def initialised(self) -> bool:
        """Whether :meth:`update` has run since construction or reset."""
        return self._initialised

    @property
    def tracked(self) -> np.ndarray:
        """(M,) bool: which obstacles have been measured at least once (have a track)."""
        return self._tracked.copy()

    def reset(self) -> None:
        """Forget everything; every track starts again at its next measurement."""
        m = self.n_obstacles
        self._filters: list[KalmanFilter | None] = [None] * m
        self._x, self._P = np.full((m, 4), np.nan), np.full((m, 4, 4), np.nan)
        self._tracked = np.zeros(m, dtype=bool)
        self._streak = np.zeros(m, dtype=int)  # consecutive updates each track was missed
        self._unseen = np.zeros(m)  # its mass out of view at its last miss
        self._clear: deque[tuple] = deque(maxlen=CLEAR_HISTORY)
        self._observers.reset()
        self._robot_history.reset()
        self._initialised = False

    def update(
        self,
        measurements: ArrayLike,
        measured: ArrayLike | None = None,
        observer: ArrayLike | None = None,
        robots: ArrayLike | None = None,
    ) -> None:
        """Fuse this step's measurements z_j (M, 2) m of the obstacles flagged in
        ``measured`` (M,) bool (``None``: all); ``observer`` (2,) is the robot's own
        position now, needed by a range–bearing sensor; ``robots`` (K, 2) the robots'
        positions now, for ``contact_distance``."""
        z = self._checked(measurements)
        seen = self._mask(measured)
        if observer is None and self.sensing.needs_observer:
            raise ValueError("a range_bearing sensor's belief needs observer, the robot's position")
        origin = self._observers.push(observer)
        self._robots = None if robots is None else np.asarray(robots, dtype=float).reshape(-1, 2)
        robots_then = self._robot_history.push(self._robots)
        self._robots_then = robots_then  # where the robots were when z was taken
        self._initialised = True
        if self.kalman == "batched":
            self._batched_update(z, seen, origin)
        else:
            self._filterpy_update(z, seen, origin)
        missed = self._tracked & ~seen
        self._tracked |= seen
        self._streak = np.where(missed, self._streak + 1, 0)
        if self.misses is not None and missed.any():
            self._condition_on_misses(missed, seen, origin, robots_then)
        if self.misses is not None:
            self._remember_view(seen, origin, robots_then)

    def observe(self, seen: Any) -> None:
        """:meth:`update` with one robot's decoded observation
        (:meth:`riskenv.ObservationLayout.decode`): its obstacle measurements and which
        were measured, its position, and the team's positions, its own first."""
        robots = np.vstack([seen.position[None], seen.other_positions])
        self.update(seen.obstacle_measurements, seen.measured, seen.position, robots)

    def _q(self, x: np.ndarray) -> float | np.ndarray:
        """q_vel of each track's time update: ``manoeuvre_noise`` added for those
        within ``contact_distance`` of a robot (K,), else the scalar q_vel."""
        if self.contact_distance is None or self._robots is None or self.world is None:
            return self.velocity_noise
        gaps = np.hypot(*(x[:, None, :2] - self._robots[None]).transpose(2, 0, 1))
        near = (gaps < self.contact_distance).any(axis=1)
        return np.where(near, self._manoeuvre_q, self.velocity_noise)

    def _prior(
        self,
        x: np.ndarray,
        P: np.ndarray,
        q_vel: float | np.ndarray,
        robots: np.ndarray | None = None,
        fixed: np.ndarray | None = None,
        spread: bool | np.ndarray = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One time update of (K, 4) means and (K, 4, 4) covariances; with contacts, the
        means pushed apart, off ``robots`` (K', 2) and off ``fixed`` (other tracks'
        positions, held where they are): :func:`controllers.motion.pushed_apart`; with
        ``contact_noise`` and ``spread``, the velocity variances widened first by the
        probability of a contact: of every track, or of those a (K,) bool ``spread``
        marks (the measurement updates pass the tracks measured now, since an unmeasured
        track's contacts with other broad beliefs would compound its growth; the
        horizon's predictions pass ``False``; the latency's catch-up from t − L to now
        spreads every track, as it is redone from the held filters at every call and so
        cannot compound)."""
        if self.world is None:
            return batch.predict(x, P, self.F, self.Q)
        x, P = self._step(x, P, q_vel)
        if self.contact_radii is not None:
            radius, robot_radius = self.contact_radii
            if self.contact_noise and np.any(spread):  # a contact's outcome is uncertain
                touch = (
                    batch.contact_probability if self.kalman == "batched" else contact_probability
                )
                pi = touch(x, P, robots, radius=radius, robot_radius=robot_radius, fixed=fixed)
                pi = np.where(spread, pi, 0.0)
                P[:, 2, 2] += self.contact_noise**2 * pi
                P[:, 3, 3] += self.contact_noise**2 * pi
            push = batch.pushed_apart if self.kalman == "batched" else pushed_apart
            x[:, :2] = push(x[:, :2], robots, radius=radius, robot_radius=robot_radius, fixed=fixed)
        return x, P

    def _widened(
        self, x: np.ndarray, P: np.ndarray, others: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """A manoeuvre's time update (velocity noise raised by ``manoeuvre_noise``) of
        some tracks; with contacts, pushed off the robots and the ``others`` tracks' priors."""
        return self._prior(x, P, self._manoeuvre_q, self._robots_then, others)

    def _batched_update(self, z: np.ndarray, seen: np.ndarray, origin: np.ndarray | None) -> None:
        """The time update of every track, the measurement update of the measured ones
        and the start of new tracks, over the stacked filters."""
        tracked, H = self._tracked, self.H
        if seen.all() and tracked.all():  # the common case, without indexing
            self._x, self._P = self._fused(self._x, self._P, z, origin)
            return
        if tracked.any():
            x, P = self._x[tracked], self._P[tracked]
            fuse = seen[tracked]
            prior = self._prior(x, P, self._q(x), self._robots_then, spread=fuse)
            self._x[tracked], self._P[tracked] = prior
            if fuse.any():
                idx = np.flatnonzero(tracked)[fuse]
                R = self.sensing.covariances(self._x[idx, :2], origin)
                x_post, P_post, nis = batch.update(self._x[idx], self._P[idx], z[idx], H, R)
                redo = nis > self.nis_limit  # manoeuvres: redone, widened
                if redo.any():
                    self.manoeuvres += int(redo.sum())
                    kept = np.flatnonzero(fuse)[redo]
                    others = np.delete(prior[0][:, :2], kept, axis=0)
                    prior = self._widened(x[fuse][redo], P[fuse][redo], others)
                    x_post[redo], P_post[redo], _ = batch.update(*prior, z[idx][redo], H, R[redo])
                self._x[idx], self._P[idx] = x_post, P_post
        new = seen & ~tracked
        if new.any():
            self._x[new], self._P[new] = self._first(z[new], origin)

    def _fused(
        self, x: np.ndarray, P: np.ndarray, z: np.ndarray, origin: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Time and measurement update of tracks (K, 4) that are all measured."""
        prior = self._prior(x, P, self._q(x), self._robots_then)
        R = self.sensing.covariances(prior[0][:, :2], origin)
        x_post, P_post, nis = batch.update(*prior, z, self.H, R)
        redo = nis > self.nis_limit  # manoeuvres: redone, widened
        if redo.any():
            self.manoeuvres += int(redo.sum())
            widened = self._widened(x[redo], P[redo], prior[0][~redo, :2])
            x_post[redo], P_post[redo], _ = batch.update(*widened, z[redo], self.H, R[redo])
        return x_post, P_post

    def _first(self, z: np.ndarray, origin: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The prior of tracks that start at measurements z (K, 2)."""
        P = np.zeros((len(z), 4, 4))
        P[:, :2, :2] = self.sensing.covariances(z, origin)
        P[:, 2, 2] = P[:, 3, 3] = self._v2
        return np.hstack([z, np.zeros_like(z)]), P

    def _step(self, x: np.ndarray, P: np.ndarray, q_vel: float) -> tuple[np.ndarray, np.ndarray]:
        """The reflecting time update of (M, 4) means and (M, 4, 4) covariances
        (compiled for ``"batched"``, the numpy reference for ``"filterpy"``)."""
        w = self.world
        step = batch.reflected_step if self.kalman == "batched" else reflected_step
        return step(
            x, P, dt=self.dt, q_vel=q_vel, q_pos=self.position_noise, workspace=self._walls,
            radius=w.radius, max_speed=w.max_speed,
        )  # fmt: skip

    def _checked(self, measurements: ArrayLike) -> np.ndarray:
        z = np.asarray(measurements, dtype=float)
        if z.shape != (self.n_obstacles, 2):
            raise ValueError(
                f"measurements must have shape (M, 2) = ({self.n_obstacles}, 2), got {z.shape}"
            )
        bad = ~np.isfinite(z)
        if bad.any():
            j = int(np.argwhere(bad)[0, 0])
            raise ValueError(f"measurements must be finite, got {z[j].tolist()} for obstacle {j}")
        return z

    def _mask(self, measured: ArrayLike | None) -> np.ndarray:
        if measured is None:
            return np.ones(self.n_obstacles, dtype=bool)
        seen = np.asarray(measured)
        if seen.shape != (self.n_obstacles,) or seen.dtype != bool:
            raise ValueError(
                f"measured must be a bool array of shape ({self.n_obstacles},), got "
                f"{seen.dtype} {seen.shape}"
            )
        return seen

    def _require_initialised(self) -> None:
        if not self._initialised:
            raise RuntimeError("the belief has no measurement yet: call update(measurements)")

    def _now(self) -> tuple[np.ndarray, np.ndarray]:
        """The filters carried from the measurements' time t − L to now, t."""
        self._require_initialised()
        x, P = (self._x, self._P) if self.kalman == "batched" else self._stacked()
        if not self.latency:
            return x.copy(), P.copy()
        for _ in range(self.latency):
            x, P = self._prior(x, P, self.velocity_noise, self._robots)
        return x, P

    @property
    def state(self) -> np.ndarray:
        """Full state means [x, y, vx, vy] now, shape (M, 4) (NaN rows: no track yet)."""
        return self._now()[0]

    @property
    def state_covariance(self) -> np.ndarray:
        """Full state covariances now, shape (M, 4, 4)."""
        return self._now()[1]

    @property
    def mean(self) -> np.ndarray:
        """Position means μ, shape (M, 2) in m."""
        return self.state[:, :2]

    @property
    def velocity(self) -> np.ndarray:
        """Velocity means, shape (M, 2) in m/s."""
        return self.state[:, 2:]

    @property
    def covariance(self) -> np.ndarray:
        """Position covariances Σ, shape (M, 2, 2) in m²."""
        return self.state_covariance[:, :2, :2]

    def predict(self, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """Open-loop prediction over the horizon N without touching the filters (paper §3.3).

        Returns position means (N, M, 2) and position covariances (N, M, 2, 2) for
        i = 1 … N after now: without ``world`` μ_{k+i} = F^i μ_k, Σ_{k+i} = F Σ_{k+i-1} Fᵀ
        + Q; with it, N reflecting steps (:func:`controllers.motion.reflected_step`).
        NaN for obstacles without a track.
        """
        if not (is_integer(horizon) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        x, P = self._now()
        if self.world is not None and self.kalman == "batched":
            w = self.world
            return batch.reflected_predict(
                x, P, horizon, dt=self.dt, q_vel=self.velocity_noise, q_pos=self.position_noise,
                workspace=self._walls, radius=w.radius, max_speed=w.max_speed,
                contact_radius=None if self.contact_radii is None else self.contact_radii[0],
            )  # fmt: skip
        means = np.empty((horizon, self.n_obstacles, 2))
        covs = np.empty((horizon, self.n_obstacles, 2, 2))
        for i in range(horizon):  # with contacts: the tracks push each other, no robots
            x, P = self._prior(x, P, self.velocity_noise, spread=False)  # as the compiled one
            means[i], covs[i] = x[:, :2], P[:, :2, :2]
        return means, covs
