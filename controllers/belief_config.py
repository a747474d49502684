"""The belief's configuration: its motion model, process noise and prior (a frozen config).

:class:`BeliefConfig` is what ``--option 'belief={...}'`` sets; :class:`KnownWorld` is
what the ``"reflect"`` model knows of the walls. The belief itself is
:mod:`controllers.belief`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

from riskenv.checks import from_fields, is_number

MODELS = ("reflect", "cv")
"""Belief models: ``"reflect"`` knows the walls and the speed cap (:mod:`controllers.motion`);
``"cv"`` is the paper's plain constant-velocity filter (§3.3)."""
MISSES = ("always", "mean", "off")
"""How a missed track is conditioned (:attr:`BeliefConfig.negative_information`)."""
CONTACTS = ("ignore", "push", "spread")
"""How the ``"reflect"`` belief treats contacts (:attr:`BeliefConfig.contacts`)."""

CONTACT_SPREAD = 0.15
"""The default :attr:`BeliefConfig.contact_spread`: chosen on tuning seeds (docs/sensing.md,
"The spread of a contact's outcome") as the one value that keeps the presets' disc at
α 0.90 under α + 0.02 and lifts the fast obstacles' ellipse over α − 0.01."""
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
        contact_margin: for ``"reflect"``, an obstacle whose mean lies within
            R_robot + R_obs + ``contact_margin`` m of a robot (the robot itself or one
            it observes) gets ``manoeuvre_noise`` in that step's time update: a robot
            pressed against it pushes it in a way the motion model does not know;
            ``None`` (default): off.
        kalman: one of ``KALMANS``: ``"batched"`` (default: the same numbers, about
            10× faster at 50 obstacles) or ``"filterpy"`` (one filter per obstacle).
        negative_information: for ``"reflect"``, one of ``MISSES``: how a track not
            measured in a step is conditioned on the miss (:mod:`controllers.negative`):
            ``"always"`` (default): its Gaussian weighted by the likelihood of no
            detection, ``p_miss`` where the sensor would have seen it, 1 elsewhere in
            the arena, 0 outside, and moment-matched; ``"mean"``: the sensor's view
            counts only when the track's mean lies in it (the arena always);
            ``"off"``: prediction only.
        contacts: for ``"reflect"``, one of ``CONTACTS``: ``"push"``: every time update
            resolves overlaps of the predicted means with each other and with the robots
            as the physics does, every prediction over the horizon those of the means
            with each other (:func:`controllers.motion.pushed_apart`): a contact blocks
            an obstacle's displacement and leaves its velocity, so the filter no longer
            reads a contact as a change of velocity; ``"spread"``: ``"push"``, and in
            the time update of each track measured in that step (and in the latency's
            catch-up to now, of every track) its velocity variance grows by
            (``contact_spread`` · speed cap)² times its probability of a contact
            (:func:`controllers.motion.contact_probability`), since a contact's outcome
            (whether it happens, how far the disc slides) is uncertain; ``"ignore"``:
            the motion model knows no contact. ``None`` (default) becomes ``"spread"``
            for ``"reflect"`` and ``"ignore"`` for ``"cv"``. (``"ignore"`` was the
            default before contacts were modelled, ``"push"`` before the spread; tables
            measured with them name them in their commands.)
        contact_spread: for ``contacts="spread"``, the velocity std a certain contact
            adds, as a fraction of the obstacles' speed cap (what a contact can change
            scales with how fast they go); ``None`` (default) becomes
            ``CONTACT_SPREAD`` (0.15) with ``"spread"``.
        miss_floor: the least likelihood of a miss the belief gives a point it deems
            visible (in ``[0, 1]``): it judges occlusion from its own estimates of the
            other obstacles, so a point it deems visible may not be.
    """

    model: str = "reflect"
    position_noise: float | None = None
    velocity_noise: float | None = None
    initial_speed_std: float | None = None
    manoeuvre_noise: float = 0.3
    innovation_gate: float = 0.001
    kalman: str = "batched"
    contact_margin: float | None = None
    negative_information: str = "always"
    miss_floor: float = 0.05
    contacts: str | None = None
    contact_spread: float | None = None

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"BeliefConfig model must be one of {MODELS}, got {self.model!r}")
        if self.negative_information not in MISSES:
            raise ValueError(
                f"BeliefConfig negative_information must be one of {MISSES}, got "
                f"{self.negative_information!r}"
            )
        if self.contacts is not None and self.contacts not in CONTACTS:
            raise ValueError(
                f"BeliefConfig contacts must be one of {CONTACTS}, got {self.contacts!r}"
            )
        if self.contacts in ("push", "spread") and self.model == "cv":
            raise ValueError(
                f"BeliefConfig contacts={self.contacts!r} needs model='reflect' (the paper's "
                "cv filter knows no walls and no contacts), got model='cv'"
            )
        if self.contacts is None:  # resolved, so that what is recorded says what ran
            object.__setattr__(self, "contacts", "ignore" if self.model == "cv" else "spread")
        if self.contact_spread is not None and self.contacts != "spread":
            raise ValueError(
                "BeliefConfig contact_spread is for contacts='spread', got contact_spread="
                f"{self.contact_spread!r} with contacts={self.contacts!r}"
            )
        if self.contacts == "spread" and self.contact_spread is None:  # recorded as it ran
            object.__setattr__(self, "contact_spread", CONTACT_SPREAD)
        if self.kalman not in KALMANS:
            raise ValueError(f"BeliefConfig kalman must be one of {KALMANS}, got {self.kalman!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("model", "kalman", "negative_information", "contacts") or value is None:
                continue
            if not _non_negative(value):
                raise ValueError(f"BeliefConfig {f.name} must be a number >= 0, got {value!r}")
        if not self.innovation_gate < 1:
            raise ValueError(
                f"BeliefConfig innovation_gate must lie in [0, 1), got {self.innovation_gate!r}"
            )
        if not self.miss_floor <= 1:
            raise ValueError(f"BeliefConfig miss_floor must lie in [0, 1], got {self.miss_floor!r}")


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
