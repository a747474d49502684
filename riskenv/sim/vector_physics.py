"""Many copies' physics in one pymunk space: arenas that share coordinates, not contacts.

:class:`ArenaGroup` holds up to :data:`ARENAS_PER_SPACE` arenas. Each is one copy's
walled rectangle with its robot and obstacle discs, built exactly as
:class:`riskenv.sim.world.World` builds them (the same bodies, control joints, forces,
slop and bias), in the copy's own coordinates: arenas overlap in space and are kept
apart by a pymunk :class:`~pymunk.ShapeFilter` whose category bit is the arena's, so
no shape ever touches another arena's. Not offsetting the arenas keeps every
coordinate the same double as in a one-copy world. One ``space.step`` advances them
all, and body state is written and read in bulk (:mod:`pymunk.batch`), so a step runs
no Python per body: Python runs only in the contact callbacks, once per contact begun
or ended, with the same bookkeeping as :class:`~riskenv.sim.world.World` (a contact is a
new collision only after its pair was apart a whole step; a parked robot is scenery).

Why 32: a shape filter has 32 category bits, and more arenas per space means fewer
Python calls. Measured on one shared core, 1,024 copies of paper-3r2o, all settings in
one run: full steps 8 per space 15,800 agent-steps/s, 16: 17,600, 32: 18,400; pymunk's
own ``cpSpaceStep`` per arena is cheapest near 8 per space (75 µs against 118 µs at 32
and 94 µs at 1: overlapping arenas crowd the broad phase), but the Python saved by
fewer spaces outweighs it. A spatial hash instead of the default tree was slower.
Arenas in one space no longer replay a one-copy world bit for bit once a disc touches
two things at once (pymunk solves its contacts in the order its broad phase finds them);
``arenas_per_space=1`` does (:func:`riskenv.vector_env`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pymunk
import pymunk.batch as batch

from riskenv.scenarios.placement import Layout
from riskenv.scenarios.scenario import Scenario
from riskenv.sim.obstacles import OBSTACLE_CONTACT, ROBOT_CONTACT
from riskenv.sim.world import COLLISION_BIAS, COLLISION_SLOP, FORCE_MARGIN, OBSTACLE, ROBOT, WALL

ARENAS_PER_SPACE = 32
"""Arenas sharing one pymunk space (the category bits of a shape filter)."""

KIND_COLUMN = {ROBOT: 0, OBSTACLE: 1, WALL: 2}
"""Column of ``collisions_by_kind`` per kind of the other party (as ``COLLISION_KINDS``)."""


class ArenaGroup:
    """Arenas of copies that share Δt and sub-steps, in one pymunk space.

    Slots: arena ``a`` has ``n_robots + n_obstacles`` disc slots (the batch's largest
    counts), robots first; a copy with fewer discs leaves slots empty. Arrays are
    ``(arenas, slots, 2)``.
    """

    def __init__(self, scenarios: Sequence[Scenario], n_robots: int, n_obstacles: int) -> None:
        if not 0 < len(scenarios) <= ARENAS_PER_SPACE:
            raise ValueError(f"an arena group holds 1 to {ARENAS_PER_SPACE} arenas")
        first = scenarios[0]
        self.dt, self.substeps = first.dt, first.physics_substeps
        self.scenarios = list(scenarios)
        self.arenas, self.n_robots, self.n_obstacles = len(scenarios), n_robots, n_obstacles
        self.slots = n_robots + n_obstacles
        self.space = pymunk.Space()
        self.space.collision_slop, self.space.collision_bias = COLLISION_SLOP, COLLISION_BIAS
        self.space.on_collision(None, None, begin=self._begin, separate=self._separate)
        self._labels: dict[pymunk.Shape, tuple[int, int, int]] = {}  # arena, kind, index
        self._filters = [pymunk.ShapeFilter(categories=1 << a, mask=1 << a)
                         for a in range(self.arenas)]  # fmt: skip
        for a, sc in enumerate(scenarios):
            self._add_walls(a, *sc.workspace)
        size = self.arenas * self.slots
        self._bodies: list[list] = [[] for _ in range(self.arenas)]  # per arena: its objects
        self._disc: list[pymunk.Body | None] = [None] * size
        self._codes: dict[int, int] = {}  # body id -> slot (disc) or size + slot (control)
        self._records: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.parked = np.zeros((self.arenas, n_robots), dtype=bool)
        self.contacts = np.zeros((self.arenas, self.slots), dtype=int)  # open, per disc
        self.touched = np.zeros((self.arenas, n_robots), dtype=bool)
        self.robot_events = np.zeros((self.arenas, n_robots), dtype=int)  # begun this step
        self.collisions_by_kind = np.zeros((self.arenas, 3), dtype=int)  # this episode
        self.obstacle_contacts = np.zeros((self.arenas, max(n_obstacles, 1)), dtype=np.uint8)
        self._open: dict[tuple, int] = {}
        self._step_pairs: set[tuple] = set()
        self._recent: set[tuple] = set()
        self._removing = False
        # pymunk.batch.Buffer never frees its C arrays: one reader and one writer per group,
        # reused (a Buffer a call leaked about 1.3 KB an episode)
        self._reader, self._writer = batch.Buffer(), batch.Buffer()
        self._written: np.ndarray | None = None  # the writer's storage, kept alive

    # ------------------------------------------------------------------ construction

    def _add_walls(self, arena: int, width: float, height: float) -> None:
        corners = [(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)]
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            seg = pymunk.Segment(self.space.static_body, a, b, 0.0)
            seg.collision_type, seg.friction, seg.elasticity = WALL, 0.0, 0.0
            seg.filter = self._filters[arena]
            self._labels[seg] = (arena, WALL, -1)
            self.space.add(seg)

    def reset_arena(self, arena: int, layout: Layout) -> None:
        """Replace arena ``arena``'s discs by ``layout``'s (fresh bodies, no contacts)."""
        sc = self.scenarios[arena]
        self._removing = True  # the removed shapes' separate callbacks change nothing
        objects = self._bodies[arena]
        for k, obj in enumerate(objects):
            if isinstance(obj, pymunk.Shape):
                del self._labels[obj]
            elif isinstance(obj, pymunk.Body):
                self._codes.pop(obj.id, None)
            disc = k // 4
            if k % 4 < 2 and disc < self.n_robots and self.parked[arena, disc]:
                continue  # a parked robot's joint and control body are gone already
            self.space.remove(obj)
        self._removing = False
        self._bodies[arena] = []
        self._open = {k: v for k, v in self._open.items() if k[0] != arena}
        self._step_pairs = {k for k in self._step_pairs if k[0] != arena}
        self._recent = {k for k in self._recent if k[0] != arena}
        force = FORCE_MARGIN * sc.max_relative_speed / (sc.dt / sc.physics_substeps)
        discs = [(p, sc.robot_radius, ROBOT, i) for i, p in enumerate(layout.starts)]
        discs += [(p, sc.obstacle_radius, OBSTACLE, j)
                  for j, p in enumerate(layout.obstacle_positions)]  # fmt: skip
        for p, radius, kind, index in discs:
            self._add_disc(arena, p, radius, kind, index, force)
        self.parked[arena] = False
        self.contacts[arena] = 0
        self.touched[arena] = False
        self.collisions_by_kind[arena] = 0
        self._records = None

    def _add_disc(self, arena: int, position: np.ndarray, radius: float, kind: int,
                  index: int, max_force: float) -> None:  # fmt: skip
        body = pymunk.Body(1.0, math.inf)  # as World._add_disc
        body.position = control_position = (float(position[0]), float(position[1]))
        shape = pymunk.Circle(body, radius)
        shape.collision_type, shape.friction, shape.elasticity = kind, 0.0, 0.0
        shape.filter = self._filters[arena]
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = control_position
        joint = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
        joint.max_bias, joint.max_force = 0.0, max_force
        self.space.add(body, shape, control, joint)
        self._labels[shape] = (arena, kind, index)
        slot = arena * self.slots + (index if kind == ROBOT else self.n_robots + index)
        self._disc[slot] = body
        self._codes[body.id] = slot
        self._codes[control.id] = self.arenas * self.slots + slot
        self._bodies[arena] += [joint, control, shape, body]

    def park(self, arena: int, robot: int) -> None:
        """Freeze a robot where it is, as :meth:`World.park` does."""
        if self.parked[arena, robot]:
            return
        joint, control = self._bodies[arena][4 * robot : 4 * robot + 2]
        self.space.remove(joint, control)
        body = self._disc[arena * self.slots + robot]
        body.velocity = (0.0, 0.0)
        body.body_type = pymunk.Body.STATIC
        self.parked[arena, robot] = True
        self._records = None

    # ----------------------------------------------------------------------- records

    def _record_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per batch record order: the records of discs and of controls, and their slots."""
        if self._records is None:
            self._reader.clear()
            batch.get_space_bodies(self.space, batch.BodyFields.BODY_ID, self._reader)
            ids = np.frombuffer(self._reader.int_buf(), dtype=np.uintp).tolist()
            size = self.arenas * self.slots
            codes = np.array([self._codes.get(i, -1) for i in ids], dtype=np.int64)
            disc = np.flatnonzero((codes >= 0) & (codes < size))
            control = np.flatnonzero(codes >= size)
            self._records = (disc, codes[disc], control, codes[control] - size)
        return self._records

    def _bodies_array(self, fields: batch.BodyFields, width: int) -> np.ndarray:
        self._reader.clear()
        batch.get_space_bodies(self.space, fields, self._reader)
        return np.frombuffer(self._reader.float_buf()).reshape(-1, width).copy()

    def positions(self) -> np.ndarray:
        """(arenas, slots, 2) true disc centres (m); empty slots read 0."""
        disc, disc_slot, _, _ = self._record_map()
        out = np.zeros((self.arenas * self.slots, 2))
        out[disc_slot] = self._bodies_array(batch.BodyFields.POSITION, 2)[disc]
        return out.reshape(self.arenas, self.slots, 2)

    # ---------------------------------------------------------------------- dynamics

    def step(self, commands: np.ndarray) -> None:
        """Advance Δt with (arenas, slots, 2) commanded velocities (m/s), as
        :meth:`World.step` does; contacts land in this group's arrays."""
        disc, disc_slot, control, control_slot = self._record_map()
        records = self._bodies_array(batch.BodyFields.VELOCITY, 2)
        coasting = np.zeros((self.arenas * self.slots, 2))
        coasting[disc_slot] = records[disc]
        n = self.substeps
        targets = (n * commands.reshape(-1, 2) - coasting) / (n - 1)
        records[control] = targets[control_slot]
        self._written = np.ascontiguousarray(records.ravel())
        self._writer.set_float_buf(self._written)
        batch.set_space_bodies(self.space, batch.BodyFields.VELOCITY, self._writer)
        self.robot_events[:] = 0
        self.obstacle_contacts[:] = 0
        self._step_pairs = set(self._open)
        self.touched = (self.contacts[:, : self.n_robots] > 0) & ~self.parked
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            self.space.step(h)
        self.touched |= (self.contacts[:, : self.n_robots] > 0) & ~self.parked
        self._recent = self._step_pairs | set(self._open)

    # -------------------------------------------------------------------- callbacks

    def _parties(self, arbiter: pymunk.Arbiter) -> tuple[int, list[tuple[int, int]]]:
        labels = [self._labels[shape] for shape in arbiter.shapes]
        return labels[0][0], [label[1:] for label in labels]

    def _count(self, arena: int, parties: list[tuple[int, int]], sign: int) -> None:
        for kind, index in parties:
            if kind != WALL:
                self.contacts[arena, index if kind == ROBOT else self.n_robots + index] += sign

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        arena, parties = self._parties(arbiter)
        self._count(arena, parties, 1)
        pair = (arena, *sorted(parties))
        self._open[pair] = self._open.get(pair, 0) + 1
        new = pair not in self._recent and pair not in self._step_pairs
        self._step_pairs.add(pair)
        robots = [p for p in pair[1:] if p[0] == ROBOT]
        if new:
            for (kind, index), (other, _) in (pair[1:], pair[:0:-1]):
                if kind == OBSTACLE and other != WALL:
                    flag = OBSTACLE_CONTACT if other == OBSTACLE else ROBOT_CONTACT
                    self.obstacle_contacts[arena, index] |= flag
        if not robots:
            return
        for _, index in robots:
            self.touched[arena, index] = True
        if not new or all(self.parked[arena, index] for _, index in robots):
            return  # a flickering contact, or an obstacle running into a parked robot
        other = robots[1] if len(robots) == 2 else next(p for p in pair[1:] if p[0] != ROBOT)
        self.collisions_by_kind[arena, KIND_COLUMN[other[0]]] += 1
        self.robot_events[arena, robots[0][1]] += 1
        if other[0] == ROBOT:
            self.robot_events[arena, other[1]] += 1

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        if self._removing:
            return
        arena, parties = self._parties(arbiter)
        self._count(arena, parties, -1)
        pair = (arena, *sorted(parties))
        self._open[pair] -= 1
        if not self._open[pair]:
            del self._open[pair]

    def close(self) -> None:
        """Disarm the callbacks and drop the space (see :meth:`World.close`)."""
        space = self.space
        if space is None:
            return
        space.on_collision(None, None, begin=pymunk.empty_callback, separate=pymunk.empty_callback)
        for handler in getattr(space, "_handlers", {}).values():
            handler._userData = None
            handler._space = None
        getattr(space, "_handlers", {}).clear()
        self.space = None
