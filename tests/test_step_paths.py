"""The env step's fast paths against their references, bit for bit: the obstacle
motion in plain floats, the recorder's one distance matrix, the observation gather."""

import math

import numpy as np
import pytest

from riskenv.envs.actions import FLOAT_AGENTS_MAX, to_commands
from riskenv.envs.observation import ObservationLayout
from riskenv.envs.rewards import TERMS, RewardWeights, reward_term_rows, reward_terms
from riskenv.sim.metrics import (
    FLOAT_PAIRS_MAX,
    EpisodeRecorder,
    min_cross_distance,
    min_pair_distance,
    min_squared_distances,
)
from riskenv.sim.obstacles import (
    FLOAT_PATH_MAX,
    obstacle_motion,
    obstacle_motion_floats,
    obstacle_step_floats,
)

KW = {"radius": 0.35, "workspace": (10.0, 8.0), "dt": 0.2}


def both_motions(v, p, seed, **model):
    """Both paths from the same generator state; also the generators' next draws. The
    env's own float step (velocities and manoeuvres) is checked against both here."""
    a, b, c = (np.random.default_rng(seed) for _ in range(3))
    ref, fast = obstacle_motion(v, p, a, **model), obstacle_motion_floats(v, p, b, **model)
    velocities, manoeuvres = obstacle_step_floats(v, p, c, **model)
    assert velocities.tobytes() == fast.velocities.tobytes()
    assert manoeuvres.dtype == np.uint8
    assert manoeuvres.tolist() == ref.manoeuvres.tolist()
    next_ref, next_fast = a.random(), b.random()
    assert c.random() == next_fast  # the same draws were taken
    return ref, fast, next_ref, next_fast


def assert_same_motion(ref, fast):
    for name in ("velocities", "clamped", "reflected"):
        r, f = getattr(ref, name), getattr(fast, name)
        assert r.dtype == f.dtype and r.shape == f.shape, name
        np.testing.assert_array_equal(r, f, err_msg=name)
        assert r.tobytes() == f.tobytes(), name  # the same doubles, -0.0 included
    np.testing.assert_array_equal(ref.manoeuvres, fast.manoeuvres)


@pytest.mark.parametrize("m", range(FLOAT_PATH_MAX + 1))
def test_float_motion_equals_the_reference_near_walls_and_the_speed_cap(m):
    rng = np.random.default_rng(m)
    clamps = reflections = 0
    for trial in range(300):
        speed = rng.uniform(0.2, 1.6, m)
        angle = rng.uniform(0, 2 * np.pi, m)
        v = np.stack([speed * np.cos(angle), speed * np.sin(angle)], axis=1)
        p = rng.uniform([0.3, 0.3], [9.7, 7.7], (m, 2))  # many within reach of a wall
        ref, fast, next_ref, next_fast = both_motions(
            v, p, trial, noise_std=rng.choice([0.0, 0.05, 0.3]), max_speed=1.0, **KW
        )
        assert_same_motion(ref, fast)
        assert next_ref == next_fast  # the same draws were taken
        clamps += int(ref.clamped.sum())
        reflections += int(ref.reflected.sum())
    if m:
        assert clamps > 0 and reflections > 0  # both branches were exercised


def test_float_motion_decides_the_cap_with_numpys_hypot_where_math_differs():
    rng = np.random.default_rng(3)
    pairs = rng.standard_normal((20000, 2))
    differ = [(x, y) for x, y in pairs.tolist() if math.hypot(x, y) != np.hypot(x, y)]
    assert differ, "no pair where math.hypot and np.hypot differ"
    for x, y in differ[:200]:
        v, p = np.array([[x, y]]), np.array([[5.0, 4.0]])
        for cap in (float(np.hypot(x, y)), math.hypot(x, y)):  # speed exactly at the cap
            ref, fast, _, _ = both_motions(v, p, 0, noise_std=0.0, max_speed=cap, **KW)
            assert_same_motion(ref, fast)


@pytest.mark.parametrize(
    ("n", "m"), [(1, 0), (1, 3), (2, 0), (3, 2), (5, 4), (6, 5), (8, 6), (20, 20)]
)  # up to (5, 4) in plain floats, from (6, 5) by the numpy matrix
def test_recorder_minimum_distances_equal_the_reference_functions(n, m):
    rng = np.random.default_rng(n * 100 + m)
    rec = EpisodeRecorder(dt=0.2)
    robots, obstacles = rng.uniform(0, 10, (n, 2)), rng.uniform(0, 10, (m, 2))
    rec.reset(robots, obstacles, rng.uniform(0, 10, (n, 2)))
    rr = min_pair_distance(robots) if n > 1 else math.inf
    ro = min_cross_distance(robots, obstacles) if m else math.inf
    for _ in range(50):
        robots = robots + rng.normal(0, 0.3, (n, 2))
        obstacles = obstacles + rng.normal(0, 0.3, (m, 2))
        rec.record(robots, obstacles, np.zeros(n, dtype=bool))
        if n > 1:
            rr = min(rr, min_pair_distance(robots))
        if m:
            ro = min(ro, min_cross_distance(robots, obstacles))
    metrics = rec.metrics()
    assert metrics.min_d_rr_m == rr if n > 1 else math.isnan(metrics.min_d_rr_m)
    assert metrics.min_d_ro_m == ro if m else math.isnan(metrics.min_d_ro_m)


def reference_encode(layout, positions, velocities, goals, measurements, measured):
    """The observation as documented in riskenv.envs.observation, part by part."""
    n = layout.n_robots
    rows = []
    for i in range(n):
        row = [*positions[i], *velocities[i], *goals[i], *measurements[i].ravel()]
        for k in range(n):
            if k != i:
                row += [*positions[k], *velocities[k]]
        if layout.flags:
            row += [float(f) for f in measured[i]]
        rows.append(row)
    vectors = np.array(rows, dtype=np.float64).reshape(n, layout.size).astype(np.float32)
    return np.clip(vectors, *layout.bounds)


@pytest.mark.parametrize("flags", [False, True])
@pytest.mark.parametrize(("n", "m"), [(1, 0), (1, 2), (3, 2), (5, 4), (8, 0)])
def test_encode_gathers_the_documented_vector(n, m, flags):
    layout = ObservationLayout(n, m, (10.0, 8.0), velocity_bound=2.0, measurement_margin=1.5,
                               flags=flags)  # fmt: skip
    rng = np.random.default_rng(n + 10 * m)
    args = (
        rng.uniform(-1, 11, (n, 2)),  # some outside the box: clipped
        rng.uniform(-3, 3, (n, 2)),
        rng.uniform(0, 10, (n, 2)),
        rng.uniform(-2, 12, (n, m, 2)),
        rng.random((n, m)) < 0.5,
    )
    out = layout.encode(*args)
    expected = reference_encode(layout, *args)
    assert out.dtype == np.float32 and out.shape == (n, layout.size)
    assert out.tobytes() == expected.tobytes()


@pytest.mark.parametrize(
    "weights",
    [RewardWeights(), RewardWeights(progress=2, goal=5, collision=-3, time=-1),
     RewardWeights(progress=0.3, goal=0.0, collision=-0.7, time=0.0)],
)  # fmt: skip
def test_reward_rows_equal_the_reference_terms(weights):
    rng = np.random.default_rng(5)
    for n in (1, 3, 20):
        before, after = rng.uniform(0, 10, n), rng.uniform(0, 10, n)
        after[0] = before[0]  # no progress: 0.0 (and 0 + 0.0 in the sum)
        arrived, collided = rng.random(n) < 0.3, rng.random(n) < 0.3
        terms = reward_terms(before, after, arrived, collided, weights)
        rows = reward_term_rows(before.tolist(), after.tolist(), arrived.tolist(),
                                collided.tolist(), weights)  # fmt: skip
        assert list(terms) == list(TERMS)
        for i, row in enumerate(rows):
            assert [float(terms[k][i]) for k in TERMS] == list(row)
            assert all(type(v) is float for v in row)
            reference = float(sum(terms.values())[i])
            total = 0.0
            for v in row:
                total += v
            assert repr(total) == repr(reference)  # the same double, the sign of 0 included


def test_the_float_pair_search_equals_the_reference_minima():
    rng = np.random.default_rng(11)
    assert 5 * 4 // 2 + 5 * 4 <= FLOAT_PAIRS_MAX < 6 * 5 // 2 + 6 * 5
    for _ in range(2000):
        n, m = rng.integers(2, 7), rng.integers(1, 7)
        robots = rng.uniform(0, 10, (n, 2)) * rng.choice([1e-3, 1.0, 1e3])
        obstacles = rng.uniform(0, 10, (m, 2))
        rr, ro = min_squared_distances(robots.tolist(), obstacles.tolist())
        assert math.sqrt(rr) == min_pair_distance(robots)
        assert math.sqrt(ro) == min_cross_distance(robots, obstacles)


AGENTS = [f"robot_{i}" for i in range(4)]


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.float16, np.int64, np.uint8])
@pytest.mark.parametrize("live", [AGENTS, AGENTS[1:3]])
def test_float_actions_equal_the_array_path(dtype, live):
    rng = np.random.default_rng(2)
    for _ in range(200):
        raw = rng.uniform(-2.5, 2.5, (len(live), 2))
        arrays = {a: np.asarray(raw[i]).astype(dtype) for i, a in enumerate(live)}
        lists = {a: v.tolist() for a, v in arrays.items()}  # lists take the array path
        fast, slow = to_commands(arrays, live, AGENTS, 1.5), to_commands(lists, live, AGENTS, 1.5)
        for f, s in zip(fast, slow, strict=True):
            assert f.dtype == s.dtype and f.tobytes() == s.tobytes()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_float_actions_refuse_what_the_array_path_refuses(bad):
    arrays = {"robot_0": np.array([0.1, 0.2]), "robot_1": np.array([bad, 0.3])}
    lists = {a: v.tolist() for a, v in arrays.items()}
    agents = ["robot_0", "robot_1"]
    assert len(agents) <= FLOAT_AGENTS_MAX
    messages = []
    for actions in (arrays, lists):
        with pytest.raises(ValueError, match="action for robot_1 must be finite") as info:
            to_commands(actions, agents, agents, 1.0)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
