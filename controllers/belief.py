"""Per-robot obstacle belief: one constant-velocity Kalman filter per obstacle (paper §3.3).

State s = [x, y, vx, vy]ᵀ, transition F(Δt), H = [I 0], R = σ_meas² I and a diagonal
Q = diag(q_pos², q_pos², q_vel², q_vel²). Arrays at this boundary are (M, 2) / (M, 2, 2);
filterpy's column vectors stay inside. ``predict(N)`` propagates without updates for the
MPC horizon: μ_{k+i} = F^i μ_k, Σ_{k+i} = F Σ_{k+i-1} Fᵀ + Q.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike
from scipy.stats import chi2

from controllers import kalman as batch
from controllers.motion import constant_velocity_model, reflected_step
from riskenv import Scenario
from riskenv.checks import from_fields, is_integer, is_number

MODELS = ("reflect", "cv")
"""Belief models: ``"reflect"`` knows the walls and the speed cap (:mod:`controllers.motion`);
``"cv"`` is the paper's plain constant-velocity filter (§3.3)."""
KALMANS = ("batched", "filterpy")
"""How the belief runs its M filters: ``"batched"``, one numpy/numba step over all of
them (:mod:`controllers.kalman`); ``"filterpy"``, a ``KalmanFilter`` each (the
reference, equal to 1e-12: ``tests/test_belief.py``)."""


@dataclass(frozen=True)
class BeliefConfig:
    """The belief's motion model, process noise and prior (the paper is silent on them).

    Attributes:
        model: ``"reflect"`` (default): constant velocity reflected at the known walls
            the way obstacles bounce, capped at the known speed limit, and widened after
            an improbable innovation (a manoeuvre: a push, a contact); ``"cv"``: the
            paper's constant-velocity Kalman filter, exactly as in §3.3.
        position_noise: q_pos, std of the extra position process noise in m per step;
            ``None``: 0.02 for ``"cv"`` (it covers what that model omits: bounces and
            contacts), 0 for ``"reflect"``, whose process noise is the obstacles' own
            velocity noise carried into the position (Q = q_vel²·[Δt², Δt; Δt, 1] per axis).
        velocity_noise: q_vel, std of the velocity process noise in m/s per step;
            ``None`` takes the scenario's ``obstacle_velocity_noise`` (the true model).
        initial_speed_std: prior std of each velocity component at the first
            measurement in m/s; ``None``: for ``"cv"`` the scenario's
            ``obstacle_max_speed`` (the paper's filter as it was); for ``"reflect"``
            sqrt(E[s²]/2) with s uniform in the scenario's ``obstacle_speed``: an
            isotropic prior whose E|v|² is that of the obstacles' initial speeds, so
            that a start disc is as large as their speeds warrant and no larger.
        manoeuvre_noise: for ``"reflect"``, the velocity std (m/s) added to a step whose
            innovation is improbable (a manoeuvre the model does not know).
        innovation_gate: for ``"reflect"``, a step is a manoeuvre when its normalised
            innovation yᵀS⁻¹y exceeds the χ²₂ quantile 1 − ``innovation_gate``.
        kalman: one of ``KALMANS``: ``"batched"`` (default: the same numbers, about
            10× faster at 50 obstacles) or ``"filterpy"`` (one filter per obstacle).
    """

    model: str = "reflect"
    position_noise: float | None = None
    velocity_noise: float | None = None
    initial_speed_std: float | None = None
    manoeuvre_noise: float = 0.3
    innovation_gate: float = 0.001
    kalman: str = "batched"

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"BeliefConfig model must be one of {MODELS}, got {self.model!r}")
        if self.kalman not in KALMANS:
            raise ValueError(f"BeliefConfig kalman must be one of {KALMANS}, got {self.kalman!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("model", "kalman") or value is None:
                continue
            if not _non_negative(value):
                raise ValueError(f"BeliefConfig {f.name} must be a number >= 0, got {value!r}")
        if not self.innovation_gate < 1:
            raise ValueError(
                f"BeliefConfig innovation_gate must lie in [0, 1), got {self.innovation_gate!r}"
            )


def belief_config(value: object, owner: str) -> BeliefConfig:
    """``value`` as a :class:`BeliefConfig`: one itself, or a mapping of its fields (as
    ``--option 'belief={model="cv"}'`` gives); else ``ValueError`` naming ``owner``."""
    if isinstance(value, BeliefConfig):
        return value
    if isinstance(value, Mapping):
        return from_fields(value, BeliefConfig, f"{owner} belief")
    raise ValueError(
        f"{owner} belief must be a BeliefConfig or a mapping of its fields, got {value!r}"
    )


@dataclass(frozen=True)
class KnownWorld:
    """What the ``"reflect"`` belief knows of the world from the scenario (prior
    knowledge, not ground truth): the walls, the obstacles' radius and speed cap."""

    workspace: tuple[float, float]
    radius: float
    max_speed: float


def _non_negative(value: object) -> bool:
    return is_number(value) and value >= 0


class ObstacleBelief:
    """One robot's belief over M obstacles: a filterpy ``KalmanFilter`` per obstacle.

    The first :meth:`update` initialises each filter from its measurement z:
    x = [z, 0, 0], P = diag(σ_meas², σ_meas², s², s²) with s = ``initial_speed_std``
    (the obstacle is assumed still, with a speed uncertainty as large as its speed).
    Later updates run a time update, then filterpy's ``update(z)``. Without ``world``
    the time update is the paper's ``predict()`` with (F, Q); with it, the step of
    :func:`controllers.motion.reflected_step` (walls, speed cap), and a step whose
    normalised innovation exceeds ``nis_limit`` is redone with the velocity noise
    raised by ``manoeuvre_noise``. Build it with :meth:`from_scenario`.

    Args:
        n_obstacles: M >= 0.
        dt: step Δt in s. sigma_meas: measurement noise σ_meas in m per axis.
        position_noise, velocity_noise: q_pos (m) and q_vel (m/s) per step.
        initial_speed_std: s in m/s.
        world: the walls and speed cap the belief knows, or ``None`` (the paper's model).
        manoeuvre_noise: m/s; nis_limit: yᵀS⁻¹y above which a step is a manoeuvre.
        kalman: ``"batched"`` (stacked arrays, :mod:`controllers.kalman`) or
            ``"filterpy"`` (a ``KalmanFilter`` per obstacle, the reference).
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
        s2, v2 = self.sigma_meas**2, self.initial_speed_std**2
        self._P0 = np.diag([s2, s2, v2, v2])  # the prior of a first measurement
        self._manoeuvre_q = math.hypot(self.velocity_noise, self.manoeuvre_noise)
        self.H = np.hstack([np.eye(2), np.zeros((2, 2))])
        self.R = self.sigma_meas**2 * np.eye(2)
        self.kalman = kalman
        self._filters: list[KalmanFilter] = []
        self._x, self._P = np.empty((0, 4)), np.empty((0, 4, 4))  # "batched": the states
        self._initialised = False
        self.manoeuvres = 0  # steps redone with the manoeuvre noise, since construction

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, config: BeliefConfig | None = None
    ) -> ObstacleBelief:
        """The belief for ``scenario``'s obstacles: Δt, σ_meas, M, and for ``"reflect"``
        the walls, radius and speed cap, from it; defaults as :class:`BeliefConfig` says."""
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
        )

    @property
    def initialised(self) -> bool:
        """Whether a first measurement has been received since construction or reset."""
        return self._initialised

    def reset(self) -> None:
        """Forget everything; the next :meth:`update` initialises again."""
        self._filters = []
        self._x, self._P = np.empty((0, 4)), np.empty((0, 4, 4))
        self._initialised = False

    def update(self, measurements: ArrayLike) -> None:
        """Fuse this step's measurement z_j of every obstacle, shape (M, 2) in m."""
        z = self._checked(measurements)
        if not self._initialised:
            if self.kalman == "batched":  # the prior of _new_filter, stacked
                self._x = np.hstack([z, np.zeros_like(z)])
                self._P = np.broadcast_to(self._P0, (len(z), 4, 4)).copy()
            else:
                self._filters = [self._new_filter(zj) for zj in z]
            self._initialised = True
            return
        if self.kalman == "batched":
            self._x, self._P = self._batched_update(z)
            return
        if self.world is None:
            for kf, zj in zip(self._filters, z, strict=True):
                kf.predict()
                kf.update(zj.reshape(2, 1))
            return
        x, P = self.state, self.state_covariance
        prior = self._step(x, P, self.velocity_noise)
        for j, (kf, zj) in enumerate(zip(self._filters, z, strict=True)):
            kf.x, kf.P = prior[0][j].reshape(4, 1), prior[1][j].copy()
            kf.update(zj.reshape(2, 1))
            if kf.mahalanobis**2 > self.nis_limit:  # a manoeuvre: redo it, widened
                self.manoeuvres += 1
                xm, Pm = self._step(x[j : j + 1], P[j : j + 1], self._manoeuvre_q)
                kf.x, kf.P = xm[0].reshape(4, 1), Pm[0]
                kf.update(zj.reshape(2, 1))

    def _batched_update(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update`'s filterpy loop as one step over the stacked filters."""
        x, P, H, R = self._x, self._P, self.H, self.R
        if self.world is None:
            return batch.update(*batch.predict(x, P, self.F, self.Q), z, H, R)[:2]
        x_post, P_post, nis = batch.update(*self._step(x, P, self.velocity_noise), z, H, R)
        redo = nis > self.nis_limit  # manoeuvres: redone, widened
        if redo.any():
            self.manoeuvres += int(redo.sum())
            prior = self._step(x[redo], P[redo], self._manoeuvre_q)
            x_post[redo], P_post[redo], _ = batch.update(*prior, z[redo], H, R)
        return x_post, P_post

    def _stacked(self) -> tuple[np.ndarray, np.ndarray]:
        """The filters' means (M, 4) and covariances (M, 4, 4)."""
        x = np.array([kf.x[:, 0] for kf in self._filters]).reshape(self.n_obstacles, 4)
        return x, np.array([kf.P for kf in self._filters]).reshape(self.n_obstacles, 4, 4)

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

    def _new_filter(self, z: np.ndarray) -> KalmanFilter:
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.F, kf.H, kf.Q, kf.R = self.F.copy(), self.H.copy(), self.Q.copy(), self.R.copy()
        kf.x = np.array([[z[0]], [z[1]], [0.0], [0.0]])
        kf.P = self._P0.copy()
        return kf

    def _require_initialised(self) -> None:
        if not self._initialised:
            raise RuntimeError("the belief has no measurement yet: call update(measurements)")

    @property
    def state(self) -> np.ndarray:
        """Full state means [x, y, vx, vy], shape (M, 4)."""
        self._require_initialised()
        return self._x.copy() if self.kalman == "batched" else self._stacked()[0]

    @property
    def state_covariance(self) -> np.ndarray:
        """Full state covariances, shape (M, 4, 4)."""
        self._require_initialised()
        return self._P.copy() if self.kalman == "batched" else self._stacked()[1]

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
        i = 1 … N: without ``world`` μ_{k+i} = F^i μ_k, Σ_{k+i} = F Σ_{k+i-1} Fᵀ + Q;
        with it, N reflecting steps (:func:`controllers.motion.reflected_step`).
        """
        if not (is_integer(horizon) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        x, P = self.state, self.state_covariance
        if self.world is not None and self.kalman == "batched":
            w = self.world
            return batch.reflected_predict(
                x, P, horizon, dt=self.dt, q_vel=self.velocity_noise, q_pos=self.position_noise,
                workspace=self._walls, radius=w.radius, max_speed=w.max_speed,
            )  # fmt: skip
        means = np.empty((horizon, self.n_obstacles, 2))
        covs = np.empty((horizon, self.n_obstacles, 2, 2))
        for i in range(horizon):
            if self.world is None:
                x, P = batch.predict(x, P, self.F, self.Q)
            else:
                x, P = self._step(x, P, self.velocity_noise)
            means[i], covs[i] = x[:, :2], P[:, :2, :2]
        return means, covs
