"""What the learned policy sees: a fixed-size, robot-centred vector built from its observation.

The environment's observation grows with the team and the obstacle count and holds raw,
noisy obstacle measurements. The network instead gets, for robot i, a vector in its
*goal frame* (x along the direction u to its goal, y to the left of it; CADRL's
robot-centric frame), so that one situation looks the same whichever way the goal
lies (all in metres and m/s, relative to the robot)::

    goal      (4)  min(‖g − p‖ / scale, 2), min(‖g − p‖, 1), u in world axes
    velocity  (2)  own velocity / v_max
    walls     (4)  clearance to the left, right, bottom and top walls (world axes),
                   clipped to wall_range
    obstacles (8 × nearest_obstacles)  of the robot's own Kalman belief, nearest first:
                   mean − p, mean velocity, clearance ‖mean − p‖ − R_robot − R_obs,
                   the closest approach within ``horizon`` (its time / horizon and
                   its clearance) if both keep their velocities, 1
    robots    (8 × nearest_robots)  of the other robots, nearest first, the same
                   from their positions and velocities (contact at 2 R_robot)

The closest approach spells out what an MLP finds hard to compute from positions and
velocities: whether, and how soon, a neighbour will come close. A missing neighbour
(fewer obstacles or robots than slots) reads as zeros with both clearances ``far``,
closest approach time 1 and a last entry 0. Every entry is divided by a fixed scale, so no running
normalisation is needed, and the same network runs on any team or obstacle count.
The network's command is in the same frame: :func:`to_world` turns it back into a
world velocity (clipped into the action box, as a rotated command may leave it).
Only the robot's own observation enters: the belief is the same constant-velocity
Kalman filter the ``rvo`` and ``mpc`` policies keep (:mod:`controllers.belief`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from gymnasium import spaces

from controllers.belief import BeliefConfig, ObstacleBelief
from riskenv import ObservationLayout, Scenario
from riskenv.checks import is_integer, is_number

GOAL, VELOCITY, WALLS, NEIGHBOUR = 4, 2, 4, 8
CLEARANCE, CPA_TIME, CPA_CLEARANCE, PRESENT = 4, 5, 6, 7  # columns of a neighbour row
OWN = GOAL + VELOCITY + WALLS  # the robot's own entries, before the neighbour rows
FEATURE_VERSIONS = (1,)
"""Feature versions this code computes: version 1 is the layout of the module doc. A
change of layout or meaning gets a new number, so that a checkpoint trained on another
layout is refused by name instead of being fed vectors it cannot read."""


@dataclass(frozen=True)
class FeatureConfig:
    """The shape and scales of the features (stored in every checkpoint).

    nearest_obstacles / nearest_robots: neighbour slots, nearest first.
    scale: metres per unit of relative positions and clearances; a relative position
        beyond 2·scale (m) reads as 2.
    wall_range: wall clearances beyond this (m) read as this.
    far: the clearance (in units of ``scale``) a missing neighbour reads as.
    horizon: how far ahead (s) the closest approach is looked for.
    belief: the Kalman belief's model and noise choices; the paper's constant-velocity
        filter (``model="cv"``), which the shipped checkpoint was trained with. A
        checkpoint's belief without a ``model`` (written before there were models) is
        that filter too. It knows no contacts (the batched training path has no
        contact model): ``"push"`` and ``"spread"`` are refused, and in a mapping
        ``contacts`` unset means ``"ignore"``.
    version: the layout's version (:data:`FEATURE_VERSIONS`); a checkpoint written
        before versions existed has version 1, the layout it was trained on.
    """

    nearest_obstacles: int = 3
    nearest_robots: int = 4
    scale: float = 3.0
    wall_range: float = 2.0
    far: float = 2.0
    horizon: float = 3.0
    belief: BeliefConfig = field(
        default_factory=lambda: BeliefConfig(model="cv", position_noise=0.02)
    )
    version: int = FEATURE_VERSIONS[-1]

    def __post_init__(self) -> None:
        if not (is_integer(self.version) and self.version in FEATURE_VERSIONS):
            known = ", ".join(map(str, FEATURE_VERSIONS))
            raise ValueError(
                f"feature version {self.version!r} is not one this code computes ({known})"
            )
        for key in ("nearest_obstacles", "nearest_robots"):
            value = getattr(self, key)
            if not (is_integer(value) and value >= 0):
                raise ValueError(f"{key} must be an integer >= 0, got {value!r}")
        for key in ("scale", "wall_range", "far", "horizon"):
            value = getattr(self, key)
            if not (is_number(value) and value > 0):
                raise ValueError(f"{key} must be a number > 0, got {value!r}")
        given = isinstance(self.belief, Mapping)  # its contacts, if any, were written out
        if given:  # from a checkpoint's JSON, or a CLI option
            fields = {"model": "cv", **self.belief}
            if fields.get("contacts") is None:  # not "spread", the "reflect" default
                fields["contacts"] = "ignore"
            object.__setattr__(self, "belief", BeliefConfig(**fields))
        if not isinstance(self.belief, BeliefConfig):
            raise ValueError(f"belief must be a BeliefConfig, got {self.belief!r}")
        if self.belief.contacts != "ignore":
            unset = BeliefConfig(model="reflect", kalman=self.belief.kalman)
            default = ' (the "reflect" default)' if not given and self.belief == unset else ""
            raise ValueError(
                "the features' belief has no contact model (the batched training path, "
                "baselines/ppo/batch_belief.py, has none): got belief "
                f'contacts={self.belief.contacts!r}{default}; give it contacts="ignore"'
            )

    @property
    def size(self) -> int:
        """Length of the feature vector."""
        return GOAL + VELOCITY + WALLS + NEIGHBOUR * (self.nearest_obstacles + self.nearest_robots)

    def space(self) -> spaces.Box:
        """The features' ``Box``: every entry lies in [−far − 2, far + 2] (a loose bound)."""
        bound = np.float32(self.far + 2.0)
        return spaces.Box(-bound, bound, (self.size,), np.float32)

    def as_dict(self) -> dict:
        """Plain data for a checkpoint's JSON."""
        return asdict(self)


def closest_approach(
    rel: np.ndarray, rel_velocity: np.ndarray, horizon: float
) -> tuple[np.ndarray, np.ndarray]:
    """Time t* ∈ [0, horizon] (s) and centre distance (m) of the closest approach of
    neighbours at ``rel`` (K, 2) moving at ``rel_velocity`` (K, 2, m/s) relative to us."""
    speed2 = np.einsum("ij,ij->i", rel_velocity, rel_velocity)
    closing = -np.einsum("ij,ij->i", rel, rel_velocity)
    t = np.clip(closing / np.maximum(speed2, 1e-12), 0.0, horizon)
    at = rel + rel_velocity * t[:, None]
    return t, np.hypot(at[:, 0], at[:, 1])


def neighbour_rows(
    rel: np.ndarray,
    vel: np.ndarray,
    own: np.ndarray,
    contact: float,
    slots: int,
    config: FeatureConfig,
    v_max: float,
) -> np.ndarray:
    """``slots`` rows of the nearest neighbours (see the module doc for the columns).

    ``rel`` (K, 2) positions relative to the robot, ``vel`` (K, 2) their velocities and
    ``own`` (2,) the robot's, both divided by v_max; ``contact`` the centre distance of
    touching discs.
    """
    rows = np.zeros((slots, NEIGHBOUR))
    rows[:, [CLEARANCE, CPA_CLEARANCE]] = config.far
    rows[:, CPA_TIME] = 1.0
    if slots == 0 or len(rel) == 0:
        return rows
    clearance = np.hypot(rel[:, 0], rel[:, 1]) - contact
    order = np.argsort(clearance, kind="stable")[:slots]
    k = len(order)
    t, distance = closest_approach(rel[order], (vel[order] - own) * v_max, config.horizon)
    rows[:k, 0:2] = np.clip(rel[order] / config.scale, -2.0, 2.0)
    rows[:k, 2:4] = vel[order]
    rows[:k, CLEARANCE] = np.clip(clearance[order] / config.scale, -1.0, config.far)
    rows[:k, CPA_TIME] = t / config.horizon
    rows[:k, CPA_CLEARANCE] = np.clip((distance - contact) / config.scale, -1.0, config.far)
    rows[:k, PRESENT] = 1.0
    return rows


def goal_frame(position: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The rotation R (2 × 2) from world axes to the goal frame: ``R @ v``, x toward the goal.

    On the goal itself (closer than 1 nm) the frame is the world's.
    """
    to_goal = np.asarray(goal, dtype=float) - np.asarray(position, dtype=float)
    distance = float(np.hypot(*to_goal))
    if distance < 1e-9:
        return np.eye(2)
    ux, uy = to_goal / distance
    return np.array([[ux, uy], [-uy, ux]])


def to_world(command: np.ndarray, frame: np.ndarray, v_max: float) -> np.ndarray:
    """A goal-frame command (..., 2) as a world velocity, clipped into [−v_max, v_max]²."""
    world = np.asarray(command, dtype=float) @ frame  # Rᵀ c, row-wise
    return np.clip(world, -v_max, v_max).astype(np.float32)


def features(
    position: np.ndarray,
    velocity: np.ndarray,
    goal: np.ndarray,
    obstacle_mean: np.ndarray,
    obstacle_velocity: np.ndarray,
    other_positions: np.ndarray,
    other_velocities: np.ndarray,
    scenario: Scenario,
    config: FeatureConfig,
    frame: np.ndarray | None = None,
) -> np.ndarray:
    """The feature vector of one robot (float32, ``config.size``); see the module doc.
    ``frame``: :func:`goal_frame` of ``position`` and ``goal`` if the caller has it."""
    v_max, r_robot = scenario.v_max, scenario.robot_radius
    width, height = scenario.workspace
    distance = float(np.hypot(*(goal - position)))
    frame = goal_frame(position, goal) if frame is None else frame
    x, y = position
    walls = np.array([x, width - x, y, height - y]) - r_robot
    own = frame @ velocity / v_max
    parts = [
        [min(distance / config.scale, 2.0), min(distance, 1.0)],
        frame[0],  # u, the goal direction in world axes
        own,
        np.clip(walls, 0.0, config.wall_range) / config.wall_range,
        neighbour_rows(
            (obstacle_mean - position) @ frame.T, obstacle_velocity @ frame.T / v_max, own,
            r_robot + scenario.obstacle_radius, config.nearest_obstacles, config, v_max,
        ).ravel(),
        neighbour_rows(
            (other_positions - position) @ frame.T, other_velocities @ frame.T / v_max, own,
            2 * r_robot, config.nearest_robots, config, v_max,
        ).ravel(),
    ]  # fmt: skip
    return np.concatenate(parts).astype(np.float32)


def robot_index(agent: str) -> int:
    """3 for ``"robot_3"``."""
    return int(agent.rsplit("_", 1)[1])


class FeatureEncoder:
    """Features of every robot of one episode; each robot keeps its own obstacle belief.

    Call :meth:`reset` at the start of an episode and :meth:`encode` once per robot and
    step (each call fuses that step's measurements into the robot's belief);
    :meth:`command` turns the network's output for that robot into a world velocity.
    """

    def __init__(self, scenario: Scenario, config: FeatureConfig | None = None) -> None:
        self.scenario = scenario
        self.config = config if config is not None else FeatureConfig()
        self.layout = ObservationLayout.for_scenario(scenario)
        self._beliefs: dict[int, ObstacleBelief] = {}
        self._frames: dict[int, np.ndarray] = {}

    def reset(self) -> None:
        """Forget every belief and frame (a new episode)."""
        self._beliefs, self._frames = {}, {}

    def frame(self, robot: int) -> np.ndarray:
        """Robot ``robot``'s goal frame (:func:`goal_frame`) at its last :meth:`encode`."""
        frame = self._frames.get(robot)
        if frame is None:
            raise RuntimeError(f"encode robot {robot}'s observation before its frame")
        return frame

    def command(self, robot: int, action: np.ndarray) -> np.ndarray:
        """Robot ``robot``'s goal-frame action (of its last :meth:`encode`) in world axes."""
        frame = self._frames.get(robot)
        if frame is None:
            raise RuntimeError(f"encode robot {robot}'s observation before its command")
        return to_world(action, frame, self.scenario.v_max)

    def commands(self, agents: Sequence[str], actions: np.ndarray) -> dict[str, np.ndarray]:
        """World velocities of the agents ``robot_i`` from their (K, 2) goal-frame actions."""
        return {
            a: self.command(robot_index(a), act) for a, act in zip(agents, actions, strict=True)
        }

    def encode(self, robot: int, observation: np.ndarray) -> np.ndarray:
        """Robot ``robot``'s features from its observation of this step."""
        seen = self.layout.decode(observation)
        sc = self.scenario
        self._frames[robot] = frame = goal_frame(seen.position, seen.goal)
        if sc.n_obstacles:
            belief = self._beliefs.get(robot)
            if belief is None:
                belief = ObstacleBelief.from_scenario(sc, self.config.belief)
                self._beliefs[robot] = belief
            belief.update(seen.obstacle_measurements, seen.measured, seen.position)
            state = belief.state[belief.tracked]  # an obstacle never measured: not a row
            mean, vel = state[:, :2], state[:, 2:]
        else:
            mean = vel = np.zeros((0, 2))
        return features(
            seen.position, seen.velocity, seen.goal, mean, vel,
            seen.other_positions, seen.other_velocities, sc, self.config, frame,
        )  # fmt: skip

    def encode_all(self, observations: Mapping[str, np.ndarray]) -> np.ndarray:
        """(len(observations), size) features of the agents ``robot_i`` given, in order."""
        rows = [self.encode(robot_index(a), o) for a, o in observations.items()]
        return np.stack(rows) if rows else np.zeros((0, self.config.size), np.float32)
