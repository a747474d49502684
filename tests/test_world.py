"""Physics: contacts are collisions, walls and discs stop robots, free motion is exact."""

import numpy as np
import pytest
from conftest import make_world

from riskenv.sim.world import COLLISION_SLOP, FLOAT_WRITE_MAX, direct_stepper

STILL = np.zeros((2, 2))
NONE = np.zeros((0, 2))


@pytest.mark.parametrize(("gap", "collides"), [(0.49, True), (0.51, False)])
def test_robots_closer_than_two_radii_collide(gap, collides):
    world = make_world([(3.0, 5.0), (3.0 + gap, 5.0)])
    events = world.step(STILL, NONE)
    assert bool(events) is collides
    assert world.touched().tolist() == [collides, collides]


def test_collision_event_names_pair_time_and_true_distance():
    world = make_world([(3.0, 5.0), (3.49, 5.0)], obstacles=[(8.0, 8.0)])
    (event,) = world.step(np.zeros((2, 2)), np.zeros((1, 2)))
    assert event.pair == ("robot_0", "robot_1")
    assert event.time == pytest.approx(0.2 / 8)  # the first physics sub-step
    assert event.distance == pytest.approx(0.49)


def test_free_motion_is_the_exact_single_integrator():
    world = make_world([(5.0, 5.0)])
    for u in [(1.0, 0.0), (1.0, 0.0), (-1.0, 0.5), (0.3, -0.7), (0.0, 0.0)]:
        before = world.robot_positions()
        world.step(np.array([u]), NONE)
        np.testing.assert_allclose(
            world.robot_positions() - before, [np.multiply(u, 0.2)], atol=1e-12
        )


@pytest.mark.parametrize(
    ("start", "command", "stop"),
    [((5.0, 5.0), (1.0, 0.0), (9.75, 5.0)), ((5.0, 5.0), (0.0, -1.0), (5.0, 0.25))],
)
def test_robot_driven_straight_at_a_wall_stops_at_it(start, command, stop):
    world = make_world([start])
    onset = 0.2 / 8 * 8 / 6  # at most one sub-step of motion (at the in-step overshoot) of overlap
    events = []
    for _ in range(40):
        events += world.step(np.array([command]), NONE)
        assert world.robot_positions().min() >= 0.25 - onset
        assert world.robot_positions().max() <= 10.0 - 0.25 + onset
    np.testing.assert_allclose(world.robot_positions(), [stop], atol=COLLISION_SLOP)
    (event,) = events
    assert event.pair == ("robot_0", "wall")
    assert event.distance == pytest.approx(0.25, abs=0.2 / 8)  # within one sub-step of motion


def test_robot_driven_diagonally_into_a_corner_stops_in_it():
    world = make_world([(5.0, 5.0)])
    events = []
    for _ in range(50):
        events += world.step(np.array([[1.0, 1.0]]), NONE)
        assert world.robot_positions().max() <= 10.0 - 0.25 + COLLISION_SLOP
    np.testing.assert_allclose(world.robot_positions(), [[9.75, 9.75]], atol=2 * COLLISION_SLOP)
    assert {e.pair for e in events} == {("robot_0", "wall")}
    assert all(e.distance == pytest.approx(0.25, abs=0.2 * 2**0.5 / 8) for e in events)


@pytest.mark.parametrize("command", [(1.0, 0.0), (1.0, 1.0)])
def test_robot_at_full_speed_cannot_pass_through_a_still_robot(command):
    world = make_world([(3.0, 3.0), (5.0, 5.0) if command[1] else (5.0, 3.0)])
    for _ in range(40):
        world.step(np.array([command, (0.0, 0.0)]), NONE)
        a, b = world.robot_positions()
        assert np.linalg.norm(b - a) > 0.5 - 0.05
        assert b[0] > a[0]


def test_head_on_robots_at_full_speed_stop_each_other():
    world = make_world([(3.0, 5.0), (7.0, 5.0)])
    for _ in range(40):
        world.step(np.array([(1.0, 0.0), (-1.0, 0.0)]), NONE)
        a, b = world.robot_positions()
        assert b[0] - a[0] > 0.5 - 0.05


def test_robot_cannot_pass_through_an_obstacle():
    world = make_world([(3.0, 5.0)], obstacles=[(5.0, 5.0)])
    for _ in range(40):
        events = world.step(np.array([(1.0, 0.0)]), np.zeros((1, 2)))
        (a,), (o,) = world.robot_positions(), world.obstacle_positions()
        assert o[0] - a[0] > 0.6 - 0.05
        assert all(e.pair == ("robot_0", "obstacle_0") for e in events)


def test_parked_robot_stays_put_and_blocks_others():
    world = make_world([(3.0, 5.0), (5.0, 5.0)])
    world.park(1)
    parked = world.robot_positions()[1].copy()
    for _ in range(40):
        world.step(np.array([(1.0, 0.0), (1.0, 0.0)]), NONE)  # the command for 1 is ignored
        a, b = world.robot_positions()
        np.testing.assert_array_equal(b, parked)
        assert b[0] - a[0] > 0.5 - 0.05


def test_a_lasting_contact_is_one_collision_and_a_new_one_after_a_step_apart():
    world = make_world([(3.0, 5.0), (3.6, 5.0)])
    push = np.array([(1.0, 0.0), (-1.0, 0.0)])
    events = []
    for _ in range(10):  # pressed together for 2 s, flickering at the slop
        events += world.step(push, NONE)
    assert len(events) == 1
    for _ in range(2):  # apart: 0.4 m per step each
        events += world.step(-push, NONE)
    assert not world.touched().any()
    for _ in range(3):
        events += world.step(push, NONE)
    assert [e.pair for e in events] == [("robot_0", "robot_1")] * 2


def test_contacts_begin_with_at_most_one_sub_step_of_overlap_then_settle_at_the_slop():
    """Four robots driven into each other at the centre: overlap is bounded, then removed."""
    world = make_world([(3.0, 3.0), (3.0, 7.0), (7.0, 3.0), (7.0, 7.0)])
    closing = 2 * 2**0.5 * 0.2 / 8  # two robots at full diagonal speed, one sub-step
    gaps = []
    for _ in range(30):
        p = world.robot_positions()
        world.step(np.clip((5.0 - p) / 0.2, -1.0, 1.0), NONE)
        p = world.robot_positions()
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + 9 * np.eye(4)
        gaps.append(d.min())
    assert min(gaps) >= 0.5 - closing
    assert min(gaps[-10:]) >= 0.5 - 2 * COLLISION_SLOP


def test_an_obstacle_running_into_a_parked_robot_is_not_a_collision():
    world = make_world([(3.0, 5.0), (8.0, 5.0)], obstacles=[(5.0, 5.0)])
    world.park(0)
    events = []
    for _ in range(15):  # the obstacle drives left into parked robot_0
        events += world.step(np.zeros((2, 2)), np.array([(-1.0, 0.0)]))
    assert events == []
    assert world.obstacle_positions()[0, 0] > 3.0 + 0.6 - 0.05  # it still stops at the disc
    for _ in range(25):  # robot_1 drives left into the obstacle: that is a collision
        events += world.step(np.array([(0.0, 0.0), (-1.0, 0.0)]), np.array([(-1.0, 0.0)]))
    assert [e.pair for e in events] == [("robot_1", "obstacle_0")]


def test_the_direct_c_step_moves_every_disc_as_space_step_does_bit_for_bit():
    """Twelve discs driven at random into each other and the walls, two robots parked on
    the way: pymunk's cpSpaceStep called directly gives Space.step's states and events."""
    rng = np.random.default_rng(5)
    robots, obstacles = rng.uniform(1.0, 4.0, (8, 2)), rng.uniform(1.0, 4.0, (4, 2))
    direct, wrapped = (make_world(robots, obstacles, (5.0, 5.0), direct_step=d) for d in (1, 0))
    assert direct_stepper(direct._space) is not None  # pymunk 7's internals as expected
    assert wrapped._c_step is None
    calls = []
    space_step = direct._space.step
    direct._space.step = lambda h: calls.append(h) or space_step(h)
    contacts = 0
    for k in range(150):
        if k in (40, 90):
            for world in (direct, wrapped):
                world.park(k // 40)
        u, w = rng.uniform(-1.0, 1.0, (8, 2)), rng.uniform(-0.8, 0.8, (4, 2))
        events = [world.step(u, w) for world in (direct, wrapped)]
        assert events[0] == events[1]
        contacts += len(events[0])
        for name in ("robot_positions", "obstacle_positions", "touched", "obstacle_contacts"):
            a, b = getattr(direct, name)(), getattr(wrapped, name)()
            assert a.tobytes() == b.tobytes(), (k, name)
        assert direct._velocities.tobytes() == wrapped._velocities.tobytes()  # all bodies'
    assert contacts > 20  # the callbacks ran many times
    assert len(calls) == 8  # Space.step only for the first step (its new bodies checked)


def test_the_direct_step_is_none_without_pymunks_bookkeeping():
    class Bare:  # a Space without pymunk 7's deferred-change attributes
        _space = object()

    assert direct_stepper(Bare()) is None


def test_the_float_write_of_the_controls_equals_the_numpy_write_bit_for_bit():
    """As built, the control targets are written in plain floats; forced to the indexed
    numpy path (the one used once a robot is parked), the same world moves the same."""
    rng = np.random.default_rng(8)
    robots, obstacles = rng.uniform(1.0, 4.0, (6, 2)), rng.uniform(1.0, 4.0, (3, 2))
    floats, arrays = (
        make_world(robots, obstacles, (5.0, 5.0)),
        make_world(robots, obstacles, (5.0, 5.0)),
    )
    assert floats._body_order()[2] == slice(None) and FLOAT_WRITE_MAX >= 9  # the float path
    k = 9
    arrays._order = (np.arange(0, 2 * k, 2), np.arange(1, 2 * k, 2), np.arange(k))
    for _ in range(100):
        u, w = rng.uniform(-1.0, 1.0, (6, 2)), rng.uniform(-0.8, 0.8, (3, 2))
        assert floats.step(u, w) == arrays.step(u, w)
        assert floats._written.tobytes() == arrays._written.tobytes()
        assert floats._state.tobytes() == arrays._state.tobytes()
    assert isinstance(arrays._body_order()[2], np.ndarray)  # it stayed on the numpy path
