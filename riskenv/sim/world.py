"""The physical world: robot and obstacle discs in a walled rectangle, on pymunk 7.

No RL here: the world takes velocity commands, advances Δt in sub-steps and reports
contacts. Each disc is a dynamic body dragged by a kinematic *control body* through a
:class:`pymunk.PivotJoint` with ``max_bias = 0`` (it matches velocities, never
positions) and a finite ``max_force``, so contacts always win: a disc commanded into a
wall or another disc stops at it instead of sinking in (pymunk's "top-down friction"
pattern). Nothing sets a body's velocity directly.

Chipmunk integrates positions before it solves velocities, so in the first sub-step of
a step a disc still coasts at the velocity it had. The control body therefore tracks
``(n·u − v_coast) / (n − 1)`` for the other n − 1 sub-steps, which makes the
displacement over Δt exactly Δt·u for a disc that touches nothing: the single
integrator p_{k+1} = p_k + Δt·u_k of paper eq. 1. Within the step the disc may move up
to n/(n−2) times faster than commanded; ``Scenario`` checks sub-steps against that.

A contact is detected once two discs overlap, so it begins with at most one sub-step
of closing motion as overlap (closing speed · Δt/n); pymunk then pushes the discs
apart, and discs pressed together stay within ``COLLISION_SLOP`` of touching.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
import pymunk
import pymunk.batch as batch

from riskenv.sim.obstacles import OBSTACLE_CONTACT, ROBOT_CONTACT

ROBOT, OBSTACLE, WALL = 1, 2, 3
_KINDS = {ROBOT: "robot", OBSTACLE: "obstacle", WALL: "wall"}

COLLISION_SLOP = 1e-3
"""Overlap (m) pymunk tolerates before it pushes discs apart."""

FORCE_MARGIN = 2.0

COLLISION_BIAS = 0.5**60
"""Fraction of an overlap left after 1 s of pymunk's correction (its default is
0.9**60; ours removes overlaps about five times faster, so discs pressed together by
their commands stay within a few centimetres of touching)."""

_STATE = batch.BodyFields.POSITION | batch.BodyFields.VELOCITY  # records [x, y, vx, vy]
_VELOCITY = batch.BodyFields.VELOCITY
_EVERY = slice(None)  # the controls' disc slots when every disc has its control

FLOAT_WRITE_MAX = 10
"""Up to this many discs, while each has its control, :meth:`World.step` computes the
control targets in plain floats (numpy's cost per call dominates on tiny arrays); above
it, or once a robot is parked, with numpy. The same doubles."""


def direct_stepper(space: pymunk.Space) -> Callable[[float], None] | None:
    """pymunk's C ``cpSpaceStep`` bound to ``space``, or None where pymunk's internals
    are not those of 7.x (then use ``space.step``).

    ``Space.step`` (pymunk 7) is Python around that one C call: it checks newly added
    bodies' masses, locks the space, then applies the additions, removals and
    post-step callbacks that collision callbacks deferred. :meth:`World.step` calls
    the C function directly only when none of that is pending, with the space locked
    as ``Space.step`` locks it; its callbacks defer nothing (they only count contacts)
    and it never removes a shape (whose Python object ``Space.step`` would release), so
    the physics is the same, bit for bit (``tests/test_world.py``). Private API of the
    pinned pymunk 7 range, hence the check of each attribute it relies on and the
    fallback.
    """
    try:
        from pymunk._chipmunk_cffi import lib

        c_step, handle = lib.cpSpaceStep, space._space
        pending = (space._bodies_to_check, space._add_later, space._remove_later,
                   space._post_step_callbacks)  # fmt: skip
        space._locked  # noqa: B018 -- Space.step's lock, set around the direct call
    except (ImportError, AttributeError):
        return None
    if space.threaded or not all(hasattr(p, "__len__") for p in pending):
        return None
    return partial(c_step, handle)


@dataclass(frozen=True)
class CollisionEvent:
    """A robot began touching something: at ``time`` (s), at ``distance`` (m).

    ``distance`` is the true centre distance for two discs, or the centre-to-wall
    distance for a wall, at the physics sub-step the contact began. A contact that
    flickers (separates and touches again) counts once: a pair collides anew only
    after it has been apart for a whole control step. A parked robot is scenery: a
    driving robot that hits it collides, an obstacle that runs into it does not.
    """

    time: float
    robot: int
    other_kind: str  # "robot" | "obstacle" | "wall"
    other: int  # index of the other robot or obstacle; -1 for a wall
    distance: float

    @property
    def pair(self) -> tuple[str, str]:
        """The two parties, e.g. ``("robot_0", "obstacle_1")`` or ``("robot_2", "wall")``."""
        other = "wall" if self.other_kind == "wall" else f"{self.other_kind}_{self.other}"
        return f"robot_{self.robot}", other


class World:
    """Discs of robots and obstacles in the rectangle ``[0, width] x [0, height]``.

    Args:
        workspace: (width, height) in m.
        robot_radius, obstacle_radius: disc radii in m.
        robot_positions: (n, 2) start centres; obstacle_positions: (m, 2).
        dt: control interval in s; substeps: physics sub-steps per ``dt``.
        max_speed_change: largest velocity change (m/s) a control joint must impose in
            one sub-step; the joint's force is sized to reach it with a margin.
        direct_step: step the space through :func:`direct_stepper` where it can (the
            default), else always through ``Space.step``; the physics is the same.
    """

    def __init__(
        self,
        workspace: tuple[float, float],
        robot_radius: float,
        obstacle_radius: float,
        robot_positions: np.ndarray,
        obstacle_positions: np.ndarray,
        dt: float,
        substeps: int,
        max_speed_change: float,
        direct_step: bool = True,
    ) -> None:
        self.dt, self.substeps = float(dt), int(substeps)
        self.steps = 0
        self._space = pymunk.Space()
        self._space.collision_slop = COLLISION_SLOP
        self._space.collision_bias = COLLISION_BIAS
        self._labels: dict[pymunk.Shape, tuple[int, int]] = {}
        self._space.on_collision(None, None, begin=self._begin, separate=self._separate)
        self._walls = self._add_walls(*workspace)
        force = FORCE_MARGIN * max_speed_change / (self.dt / self.substeps)  # mass 1 kg
        robots = [
            self._add_disc(p, robot_radius, ROBOT, i, force) for i, p in enumerate(robot_positions)
        ]
        obstacles = [
            self._add_disc(p, obstacle_radius, OBSTACLE, j, force)
            for j, p in enumerate(obstacle_positions)
        ]
        self._bodies = [d[0] for d in robots + obstacles]
        self._controls = [d[1] for d in robots + obstacles]
        self._joints = [d[2] for d in robots + obstacles]
        self.n_robots, self.n_obstacles = len(robots), len(obstacles)
        self._contacts = [0] * len(self._bodies)  # open contacts per body
        self._touched = [False] * self.n_robots
        self.parked = np.zeros(self.n_robots, dtype=bool)
        self._events: list[CollisionEvent] = []
        self._obstacle_contacts = np.zeros(self.n_obstacles, dtype=np.uint8)
        self._substep = 0
        # Pairs in contact: open now (with arbiter counts), during this step, during the
        # last one. A contact is a new collision only if its pair was apart a full step.
        self._open_pairs: dict[tuple, int] = {}
        self._step_pairs: set[tuple] = set()
        self._recent_pairs: set[tuple] = set()
        # Body state is read and written in bulk (pymunk.batch), in the space's own body
        # order: per record, the disc slot it holds and the controls' records and slots.
        # One reader and one writer, reused (pymunk.batch.Buffer never frees its arrays).
        self._reader, self._writer = batch.Buffer(), batch.Buffer()
        self._written: np.ndarray | None = None  # the writer's storage, kept alive
        self._order: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._moving = [True] * self.n_robots  # not parked
        self._c_step = direct_stepper(self._space) if direct_step else None
        self._read_state()

    # ------------------------------------------------------------------ construction

    def close(self) -> None:
        """Release the pymunk space (idempotent; the world cannot step after it).

        pymunk 7 keeps each collision handler alive through a cffi handle to itself, a
        cycle the garbage collector cannot see, and the handler holds the space: without
        this every world would leak its space, bodies and callbacks (about 20 KB an
        episode; ``benchmarks/bench_soak.py``). The callbacks are disarmed first, so that
        freeing the space calls no Python."""
        space = getattr(self, "_space", None)
        if space is None:
            return
        space.on_collision(None, None, begin=pymunk.empty_callback, separate=pymunk.empty_callback)
        for handler in getattr(space, "_handlers", {}).values():  # pymunk's own, 7.x
            handler._userData = None
            handler._space = None
        getattr(space, "_handlers", {}).clear()
        self._space = None

    def _add_walls(self, width: float, height: float) -> list[pymunk.Segment]:
        corners = [(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)]
        walls = []
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            seg = pymunk.Segment(self._space.static_body, a, b, 0.0)
            seg.collision_type, seg.friction, seg.elasticity = WALL, 0.0, 0.0
            self._labels[seg] = (WALL, -1)
            walls.append(seg)
        self._space.add(*walls)
        return walls

    def _add_disc(
        self, position: np.ndarray, radius: float, kind: int, index: int, max_force: float
    ) -> tuple[pymunk.Body, pymunk.Body, pymunk.PivotJoint]:
        body = pymunk.Body(1.0, math.inf)  # no rotation: discs only translate
        body.position = control_position = (float(position[0]), float(position[1]))
        shape = pymunk.Circle(body, radius)
        shape.collision_type, shape.friction, shape.elasticity = kind, 0.0, 0.0
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = control_position
        joint = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
        joint.max_bias, joint.max_force = 0.0, max_force
        self._space.add(body, shape, control, joint)
        self._labels[shape] = (kind, index)  # read back in the collision callbacks
        return body, control, joint

    # -------------------------------------------------------------------- callbacks

    def _parties(self, arbiter: pymunk.Arbiter) -> list[tuple[int, int]]:
        return [self._labels[shape] for shape in arbiter.shapes]

    def _body_slot(self, kind: int, index: int) -> int:
        return index if kind == ROBOT else self.n_robots + index

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        parties = self._parties(arbiter)
        for kind, index in parties:
            if kind != WALL:
                self._contacts[self._body_slot(kind, index)] += 1
        pair = tuple(sorted(parties))
        self._open_pairs[pair] = self._open_pairs.get(pair, 0) + 1
        new = pair not in self._recent_pairs and pair not in self._step_pairs
        self._step_pairs.add(pair)
        if new:
            self._note_obstacle_contact(pair)
        robots = [p for p in pair if p[0] == ROBOT]
        if not robots:
            return
        for _, index in robots:
            self._touched[index] = True
        if not new:
            return  # the same contact flickering: one collision, already recorded
        if all(self.parked[index] for _, index in robots):
            return  # an obstacle running into a parked robot: scenery, not a collision
        robot = robots[0]
        other = robots[1] if len(robots) == 2 else next(p for p in pair if p[0] != ROBOT)
        a, b = arbiter.shapes
        if WALL in (a.collision_type, b.collision_type):
            centre = self._bodies[robot[1]].position
            wall = a if a.collision_type == WALL else b
            distance = wall.point_query(centre).distance
        else:
            distance = a.body.position.get_distance(b.body.position)
        time = (self.steps + (self._substep + 1) / self.substeps) * self.dt
        self._events.append(CollisionEvent(time, robot[1], _KINDS[other[0]], other[1], distance))

    def _note_obstacle_contact(self, pair: tuple) -> None:
        """Flag each obstacle of a new contact pair: with a robot (parked or not) or with
        another obstacle (a manoeuvre, :mod:`riskenv.sim.obstacles`); walls never touch
        obstacles, which reflect before reaching them."""
        for (kind, index), (other, _) in (pair, pair[::-1]):
            if kind == OBSTACLE and other != WALL:
                flag = OBSTACLE_CONTACT if other == OBSTACLE else ROBOT_CONTACT
                self._obstacle_contacts[index] |= flag

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        parties = self._parties(arbiter)
        for kind, index in parties:
            if kind != WALL:
                self._contacts[self._body_slot(kind, index)] -= 1
        pair = tuple(sorted(parties))
        self._open_pairs[pair] -= 1
        if not self._open_pairs[pair]:
            del self._open_pairs[pair]

    # ------------------------------------------------------------------------ state

    def _body_order(self) -> tuple:
        """(disc records in slot order, control records, their disc slots), cached until
        the space's bodies change (:meth:`park`)."""
        if self._order is None:
            self._reader.clear()
            batch.get_space_bodies(self._space, batch.BodyFields.BODY_ID, self._reader)
            ids = np.frombuffer(self._reader.int_buf(), dtype=np.uintp).tolist()
            record = {body_id: r for r, body_id in enumerate(ids)}
            discs = [record[b.id] for b in self._bodies]
            controls = [(record[c.id], k) for k, c in enumerate(self._controls) if c.id in record]
            k = len(discs)
            if discs == list(range(0, 2 * k, 2)) and controls == [(2 * j + 1, j) for j in range(k)]:
                # as built, each disc then its control: slices (views) index faster than arrays
                self._order = (slice(0, 2 * k, 2), slice(1, 2 * k, 2), _EVERY)
                return self._order
            self._order = (
                np.array(discs, dtype=np.intp),
                np.array([r for r, _ in controls], dtype=np.intp),
                np.array([k for _, k in controls], dtype=np.intp),
            )
        return self._order

    def _read_state(self) -> None:
        """Read every body's position and velocity at once; keep the discs' (K, 4)."""
        discs = self._body_order()[0]
        self._reader.clear()
        batch.get_space_bodies(self._space, _STATE, self._reader)
        records = np.frombuffer(self._reader.float_buf()).reshape(-1, 4)
        self._velocities = records[:, 2:].copy()  # the next step's writes start from them
        self._state = records[discs].copy()  # the reader's storage is reused

    @property
    def time(self) -> float:
        """Simulated time in s."""
        return self.steps * self.dt

    def robot_positions(self) -> np.ndarray:
        """True robot centres, (n, 2) m."""
        return self._state[: self.n_robots, :2].copy()

    def obstacle_positions(self) -> np.ndarray:
        """True obstacle centres, (m, 2) m."""
        return self._state[self.n_robots :, :2].copy()

    def obstacle_contacts(self) -> np.ndarray:
        """(m,) bit flags of the contacts each obstacle began during the last step, with
        a robot (:data:`~riskenv.sim.obstacles.ROBOT_CONTACT`) or another obstacle
        (:data:`~riskenv.sim.obstacles.OBSTACLE_CONTACT`); a flickering contact counts once,
        as for robots."""
        return self._obstacle_contacts.copy()

    def touched(self) -> np.ndarray:
        """(n,) bool: robots that touched anything during the last step."""
        return np.array(self._touched, dtype=bool)

    # ---------------------------------------------------------------------- dynamics

    def park(self, robot: int) -> None:
        """Freeze ``robot`` where it is: a static disc that others must go around."""
        if self.parked[robot]:
            return
        body = self._bodies[robot]
        self._space.remove(self._joints[robot], self._controls[robot])
        body.velocity = (0.0, 0.0)
        body.body_type = pymunk.Body.STATIC
        self.parked[robot] = True
        self._moving[robot] = False
        self._order = None  # the space's body order changed
        self._read_state()

    def step(
        self, robot_velocities: np.ndarray, obstacle_velocities: np.ndarray
    ) -> list[CollisionEvent]:
        """Advance Δt with commanded velocities (n, 2) and (m, 2) m/s; return new contacts.

        Commands for parked robots are ignored (parked robots do not move).
        """
        if self._space is None:
            raise RuntimeError("this world was closed (env.close()); call reset() first")
        self._write_controls(robot_velocities, obstacle_velocities)
        self._events = []
        self._obstacle_contacts[:] = 0
        self._step_pairs = set(self._open_pairs)
        # Touched: in contact at the start, or (in _begin) a contact begun during the step;
        # a contact open at the end is one of the two.
        contacts = self._contacts
        self._touched = [m and contacts[i] > 0 for i, m in enumerate(self._moving)]
        self._advance(self.dt / self.substeps)
        self._recent_pairs = self._step_pairs | set(self._open_pairs)
        self.steps += 1
        self._read_state()
        return list(self._events)

    def _write_controls(
        self, robot_velocities: np.ndarray, obstacle_velocities: np.ndarray
    ) -> None:
        """Set each control body to its disc's target (n·u − v_coast) / (n − 1), every
        other body to the velocity it has, in one bulk write."""
        _, control_records, control_slots = self._body_order()
        n = self.substeps
        if control_slots is _EVERY and len(self._bodies) <= FLOAT_WRITE_MAX:
            # as built, disc k then its control, in plain floats
            commands = robot_velocities.tolist() + obstacle_velocities.tolist()
            flat: list[float] = []
            for (_, _, vx, vy), (ux, uy) in zip(self._state.tolist(), commands, strict=True):
                flat += (vx, vy, (n * ux - vx) / (n - 1), (n * uy - vy) / (n - 1))
            flat += self._velocities[2 * len(commands) :].ravel().tolist()  # static body
            self._written = np.array(flat)
        else:  # the same doubles by numpy, in the space's order
            commands = np.concatenate([robot_velocities, obstacle_velocities])
            targets = (n * commands - self._state[:, 2:]) / (n - 1)  # coasting: velocities now
            velocities = self._velocities  # every body's, in the space's order
            velocities[control_records] = targets[control_slots]  # parked: no control
            self._written = velocities.ravel()
        self._writer.set_float_buf(self._written)
        batch.set_space_bodies(self._space, _VELOCITY, self._writer)

    def _advance(self, h: float) -> None:
        """The sub-steps of h s: by :func:`direct_stepper` when nothing is pending in
        the space's Python bookkeeping (new bodies to check, deferred changes), else by
        ``Space.step``."""
        space, c_step = self._space, self._c_step
        pending = space._bodies_to_check or space._add_later or space._remove_later
        if c_step is None or pending or space._post_step_callbacks:
            for substep in range(self.substeps):
                self._substep = substep  # read by _begin to time-stamp contacts
                space.step(h)
            return
        space._locked = True
        try:
            for substep in range(self.substeps):
                self._substep = substep
                c_step(h)
        finally:
            space._locked = False
