"""Property-based checks (hypothesis): invariants over many generated cases."""

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import riskenv
from riskenv.envs.observation import ObservationLayout
from riskenv.scenarios.placement import check_layout

finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(n=st.integers(1, 6), m=st.integers(0, 4), data=st.data())
def test_decode_inverts_encode(n, m, data):
    layout = ObservationLayout(n, m)

    def arr(*shape):
        return np.array(
            data.draw(st.lists(finite, min_size=int(np.prod(shape)), max_size=int(np.prod(shape))))
        ).reshape(shape)

    pos, vel, goal, z = arr(n, 2), arr(n, 2), arr(n, 2), arr(n, m, 2)
    vectors = layout.encode(pos, vel, goal, z)
    for i in range(n):
        seen = layout.decode(vectors[i])
        others = [k for k in range(n) if k != i]
        np.testing.assert_allclose(seen.position, pos[i], rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(seen.obstacle_measurements, z[i], rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(seen.other_velocities, vel[others], rtol=1e-6, atol=1e-5)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    n=st.integers(1, 25),
    m=st.integers(0, 25),
    side=st.floats(4.0, 30.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_an_accepted_random_scenario_always_samples_a_valid_layout(n, m, side, seed):
    try:
        sc = riskenv.Scenario(n_robots=n, n_obstacles=m, workspace=(side, side))
    except riskenv.PlacementError:
        assume(False)  # refused up front: the property is about accepted scenarios
    layout = sc.placement.sample(sc, np.random.default_rng(seed))
    check_layout(layout, *sc.geometry)
    travel = np.linalg.norm(layout.goals - layout.starts, axis=1)
    assert np.all(travel >= sc.placement.min_travel)
