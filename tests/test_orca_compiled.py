"""The compiled ORCA (baselines.orca_compiled) held to the numpy reference: half-planes,
neighbours, orca_velocities and the rvo policy's whole step."""

import math

import numpy as np
import pytest
from conftest import fixed_env
from test_orca import HAND_CASES, run

import riskenv
from baselines import orca, orca_compiled
from baselines.orca import neighbors, orca_half_plane
from baselines.orca_compiled import _grid, _half_plane, _neighbours
from baselines.rvo import ORCAPolicy, RiskAwareORCA

SETTINGS = {"radius": 0.3, "max_speed": 1.0, "neighbor_dist": 5.0, "max_neighbors": 10,
            "time_horizon": 2.0, "dt": 0.2}  # fmt: skip


def compiled_half_plane(p, v_rel, v, r, share, tau=2.0, dt=0.2):
    """One row of ``_half_plane``: (point, direction)."""
    lines = np.empty((1, 4))
    _half_plane(p[0], p[1], v_rel[0], v_rel[1], v[0], v[1], r, share, tau, dt, lines, 0)
    return lines[0, :2], lines[0, 2:]


EDGE_PAIRS = [  # (p, v_rel): overlap, coincidence, w = 0 in both branches, the legs
    ((0.5, 0.0), (0.0, 0.0)),
    ((0.0, 0.0), (0.3, -0.2)),
    ((0.0, 0.0), (0.0, 0.0)),
    ((0.2, 0.1), (1.0, 0.5)),  # overlapping with v_rel = p/Δt: w_col = 0
    ((2.0, 0.0), (1.0, 0.0)),  # v_rel = p/τ: w = 0, the cut-off test fails, a leg
    ((2.0, 0.0), (1.0, 0.5)),
    ((2.0, 0.0), (1.0, -0.5)),
    ((-3.0, 1.0), (-0.5, 0.0)),
]


def test_the_compiled_half_plane_is_the_reference_on_the_hand_and_edge_cases():
    cases = [((2.0, 0.0), v, v, 1.0, 0.5) for v, _, _ in HAND_CASES.values()]
    cases += [(p, w, (0.1, -0.2), 1.0, share) for p, w in EDGE_PAIRS for share in (0.5, 1.0)]
    for p, v_rel, v, r, share in cases:
        want = orca_half_plane(p, v_rel, v, combined_radius=r, time_horizon=2.0, dt=0.2,
                               responsibility=share)  # fmt: skip
        got = compiled_half_plane(p, v_rel, v, r, share)
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)
    point, direction = compiled_half_plane(*cases[2][:3], 1.0, 0.5)  # "cut-off", by hand
    np.testing.assert_allclose([*point, *direction], [0.25, 0.0, 0.0, 1.0], atol=1e-12)


def test_the_compiled_half_plane_is_the_reference_on_generated_pairs():
    rng = np.random.default_rng(3)
    p, w, v = rng.uniform(-3, 3, (3, 2000, 2))
    r, share = rng.uniform(0.2, 1.5, 2000), rng.choice([0.5, 1.0], 2000)
    want = orca_half_plane(p, w, v, combined_radius=r, time_horizon=2.0, dt=0.2,
                           responsibility=share)  # fmt: skip
    rows = zip(p, w, v, r, share, strict=True)
    got = np.array([np.concatenate(compiled_half_plane(*args)) for args in rows])
    np.testing.assert_allclose(got[:, :2], want[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got[:, 2:], want[1], rtol=0, atol=1e-9)
    assert (np.sum(p * p, axis=1) <= r * r).sum() > 100  # many overlapping pairs


def grid_neighbours(x, neighbor_dist, max_neighbors):
    """``_neighbours`` of every point as (index, valid) like ``orca.neighbors``."""
    k = min(max_neighbors, len(x) - 1)
    index, valid = np.zeros((len(x), k), dtype=int), np.zeros((len(x), k), dtype=bool)
    grid, out, dists = _grid(x), np.empty(k, dtype=np.int64), np.empty(k)
    for i in range(len(x)):
        count = _neighbours(x, grid, i, neighbor_dist**2, k, out, dists)
        index[i, :count], valid[i, :count] = out[:count], True
    return index, valid


@pytest.mark.parametrize(("n", "spread", "neighbor_dist", "k"),
                         [(200, 10.0, 1.5, 6), (50, 30.0, 5.0, 10), (30, 1.0, 5.0, 10),
                          (2, 3.0, 5.0, 10), (300, 100.0, 2.0, 3)])  # fmt: skip
def test_the_grid_finds_the_k_d_trees_neighbours_in_its_order(n, spread, neighbor_dist, k):
    x = np.random.default_rng(n).uniform(0, spread, (n, 2))
    want = neighbors(x, neighbor_dist=neighbor_dist, max_neighbors=k)
    got = grid_neighbours(x, neighbor_dist, k)
    np.testing.assert_array_equal(got[1], want[1])
    np.testing.assert_array_equal(np.where(got[1], got[0], 0), want[0])


def test_the_grid_breaks_distance_ties_by_index():
    # Lattices of 1 m (scanned, and on the grid), points on one line, coincident points:
    # every point has many neighbours at exactly the same distance.
    lattices = [np.stack(np.meshgrid(np.arange(s), np.arange(s)), -1).reshape(-1, 2) * 1.0
                for s in (6, 12)]  # fmt: skip
    lines = [np.stack([np.arange(n) * 1.0, np.zeros(n)], 1) for n in (40, 100)]
    for x in (*lattices, *lines, np.zeros((5, 2)), np.zeros((70, 2))):
        index, valid = grid_neighbours(x, 2.5, 7)
        d = np.sum((x[:, None] - x[None]) ** 2, axis=-1)
        for i in range(len(x)):
            others = [j for j in range(len(x)) if j != i and d[i, j] < 2.5**2]
            expected = sorted(others, key=lambda j: (d[i, j], j))[:7]
            assert index[i][valid[i]].tolist() == expected


def generated_states(count, seed=0):
    """Random teams: sizes 1 … 150 (scanned and on the grid), densities from
    overlapping to sparse, any cap."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = int(rng.integers(1, 150))
        x = rng.uniform(0, rng.uniform(1, 12) * math.sqrt(n / 30), (n, 2))
        v, pref = rng.uniform(-1, 1, (2, n, 2))
        settings = {**SETTINGS, "neighbor_dist": float(rng.uniform(0.5, 6)),
                    "max_neighbors": int(rng.integers(0, 12))}  # fmt: skip
        yield x, v, pref, settings


def test_orca_velocities_compiled_is_the_reference_on_generated_states():
    overlapping = 0
    for x, v, pref, settings in generated_states(300):
        want = orca.orca_velocities(x, v, pref, **settings)
        got = orca_compiled.orca_velocities(x, v, pref, **settings)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        gaps = np.hypot(*(x[:, None] - x[None]).transpose(2, 0, 1)) + 9 * np.eye(len(x))
        overlapping += gaps.min() < 2 * settings["radius"]
    assert overlapping > 100


def test_orca_velocities_compiled_is_the_reference_on_the_swap_pairs_and_limits():
    # The pairs of test_orca's collision-free test, lists instead of arrays, a lone
    # agent, a cap of 0 (both: the preferred velocity cut to max_speed), coincident agents.
    rng = np.random.default_rng(2)
    cases = [(np.array([[0.0, 0.0], rng.uniform(-3, 3, 2)]), rng.uniform(-1, 1, (2, 2)),
              rng.uniform(-1, 1, (2, 2))) for _ in range(100)]  # fmt: skip
    cases.append(([[1.0, 2.0]], [[0.0, 0.0]], [[3.0, 4.0]]))
    cases.append((np.zeros((3, 2)), np.zeros((3, 2)), np.ones((3, 2))))
    for x, v, pref in cases:
        for cap in (0, 5):
            settings = {**SETTINGS, "max_neighbors": cap, "neighbor_dist": 10}
            want = orca.orca_velocities(x, v, pref, **settings)
            got = orca_compiled.orca_velocities(x, v, pref, **settings)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    lone = orca_compiled.orca_velocities(*cases[-2], **SETTINGS)
    np.testing.assert_allclose(lone, [[0.6, 0.8]], atol=1e-12)  # (3, 4) cut to speed 1


BAD_INPUTS = [
    ({"positions": [[0.0, math.nan]]}, r"positions must be finite, got \[\[0.0, nan\]\]"),
    ({"velocities": np.zeros((2, 2))}, r"velocities must have shape \(1, 2\), got shape \(2, 2\)"),
    ({"preferred_velocities": [[math.inf, 0.0]]}, r"preferred_velocities must be finite"),
    ({"positions": np.zeros((0, 2))}, r"positions must hold at least one agent"),
    ({"radius": -0.1}, r"radius must be a finite number >= 0, got -0.1"),
    ({"dt": 0.0}, r"dt must be a finite number > 0, got 0.0"),
    ({"time_horizon": math.nan}, r"time_horizon must be a finite number > 0, got nan"),
    ({"max_neighbors": -1}, r"max_neighbors must be an integer >= 0, got -1"),
    ({"max_neighbors": 2.0}, r"max_neighbors must be an integer >= 0, got 2.0"),
]


@pytest.mark.parametrize(("change", "message"), BAD_INPUTS)
def test_bad_inputs_get_the_references_messages(change, message):
    args = {"positions": [[0.0, 0.0]], "velocities": [[0.0, 0.0]],
            "preferred_velocities": [[1.0, 0.0]], **SETTINGS, **change}  # fmt: skip
    for module in (orca, orca_compiled):
        with pytest.raises(ValueError, match=message):
            module.orca_velocities(**args)


# ----------------------------------------------------------------------- policy


def both_runs(env_factory, policy_class, seed, **options):
    """The metrics, trajectories, actions and statistics of both implementations."""
    out = []
    for implementation in ("reference", "compiled"):
        policy = policy_class(implementation=implementation, **options)
        metrics, trajectory, actions = run(env_factory(), policy, seed)
        out.append((metrics, trajectory, actions, policy.statistics()["lp3_fallbacks"]))
    return out


def assert_same_episode(reference, compiled):
    (m0, t0, a0, f0), (m1, t1, a1, f1) = reference, compiled
    assert len(a0) == len(a1) and f0 == f1
    for step0, step1 in zip(a0, a1, strict=True):
        assert list(step0) == list(step1)
        for agent in step0:
            assert step1[agent].dtype == np.float32
            np.testing.assert_allclose(step1[agent], step0[agent], rtol=0, atol=1e-9)
    np.testing.assert_allclose(t1["robots"], t0["robots"], rtol=0, atol=1e-9)
    assert m0.collisions == m1.collisions and m0.success == m1.success


@pytest.mark.parametrize("policy_class", [ORCAPolicy, RiskAwareORCA])
@pytest.mark.parametrize("scenario", ["paper-3r2o", "paper-5r4o"])
def test_both_implementations_drive_the_same_paper_episode(scenario, policy_class):
    # Obstacles (beliefs, α's inflation), walls, robots parking at their goals.
    def make():
        return riskenv.parallel_env(scenario, max_steps=120)

    reference, compiled = both_runs(make, policy_class, 7)
    assert_same_episode(reference, compiled)
    assert len(reference[2][-1]) < len(reference[2][0])  # some robots parked before the end


@pytest.mark.parametrize(("scenario", "steps"), [("circle-20", None), ("circle-100", 80)])
def test_both_implementations_drive_the_same_dense_swap_with_3d_fallbacks(scenario, steps):
    def make():
        return riskenv.parallel_env(scenario, **({"max_steps": steps} if steps else {}))

    reference, compiled = both_runs(make, ORCAPolicy, 1)
    assert_same_episode(reference, compiled)
    assert reference[3] > 0  # the 3D program ran


def test_both_implementations_agree_at_a_wall_and_without_the_perturbation():
    # Robot 0 heads for a goal 0.3 m from the left wall, which its clearance of
    # 0.25 + 0.1 m forbids: the wall's half-plane binds and keeps it 0.35 m off.
    def make():
        return fixed_env([(2.0, 5.0), (9.0, 5.2)], [(0.3, 5.0), (5.0, 5.0)], max_steps=60)

    reference, compiled = both_runs(make, ORCAPolicy, 0, perturbation=0.0, buffer=0.1)
    assert_same_episode(reference, compiled)
    x = compiled[1]["robots"][:, 0, 0]
    assert x.min() > 0.345 and x[-1] < 0.4  # closing in at the wall's bound, never past it


def test_the_implementation_is_checked_and_a_bad_observation_named():
    with pytest.raises(ValueError, match=r"ORCA implementation must be one of \('compiled', "
                       r"'reference'\), got 'numba'"):  # fmt: skip
        ORCAPolicy(implementation="numba")
    assert ORCAPolicy().config.implementation == "compiled"
    env = riskenv.parallel_env("paper-3r2o")
    obs, _ = env.reset(seed=0)
    policy = ORCAPolicy()
    policy.reset(env, 0)
    size = env.unwrapped.observation_layout.size
    short = {a: o[:-1] for a, o in obs.items()}
    with pytest.raises(ValueError, match=rf"observation must end in length {size} for 3 robots"):
        policy.act(short)
