"""What the sensor saw clear bounds the risk disc of a long-missed track (controllers/clearance.py)."""

import math

import numpy as np
import pytest

from controllers.belief import ObstacleBelief
from controllers.clearance import (
    bounded_r_safe,
    hidden_distance,
    misses_needed,
    probes,
    view_bounded,
)
from controllers.mpc import RiskBoundedMPC
from controllers.negative import visible
from riskenv.scenarios import presets

C, R_C, R_OBS = np.array([[2.0, 0.0]]), np.array([0.25]), 0.35
REACH = math.sqrt(4 - 0.0625) + math.sqrt(0.35**2 + 2 * 0.25 * 0.35)  # 1.98431 + 0.54544


def test_the_hidden_distance_by_hand_range_and_one_shadow():
    o = np.zeros(2)
    q = np.array([[1.0, 0.0], [0.0, 2.5]])
    np.testing.assert_allclose(
        hidden_distance(q, o, 4.0, np.empty((0, 2)), np.empty(0), R_OBS), [3.0, 1.5]
    )
    q = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, -3.0], [-1.0, 0.0], [3.0, 0.0]])
    got = hidden_distance(q, o, 4.0, C, R_C, R_OBS)
    # (0, 0): the shadow's nearest centre, 2.52975; (0, 1): beside the cone, t_c − 1 =
    # 1.52975 beats 1·cos β = 0.99216; (0, −3): the range, 4 − 3; (−1, 0): behind the
    # observer, t_c − 1; (3, 0): inside the shadow, 0
    np.testing.assert_allclose(got, [REACH, REACH - 1, 1.0, REACH - 1, 0.0], atol=1e-12)
    assert pytest.approx(2.52975, abs=1e-5) == REACH
    over = hidden_distance(q, o, 4.0, np.array([[0.1, 0.0]]), R_C, R_OBS)
    np.testing.assert_array_equal(over, np.zeros(5))  # a disc over the observer hides all


def test_the_hidden_distance_is_a_lower_bound_of_the_distance_to_every_hidden_centre():
    rng = np.random.default_rng(0)
    o = np.array([5.0, 5.0])
    discs = np.array([[6.2, 5.3], [4.0, 3.9], [5.0, 7.0]])
    radii = np.array([0.25, 0.35, 0.35])
    g = np.stack(np.meshgrid(np.linspace(0, 10, 201), np.linspace(0, 10, 201)), -1).reshape(-1, 2)
    feasible = np.all(np.hypot(*(g[:, None] - discs).transpose(2, 0, 1)) >= radii + R_OBS, axis=1)
    hidden = g[feasible & ~visible(g, o, 3.0, discs, radii)]
    q = o + rng.uniform(-2.5, 2.5, (300, 2))
    truth = np.hypot(*(q[:, None] - hidden).transpose(2, 0, 1)).min(axis=1)
    assert np.all(hidden_distance(q, o, 3.0, discs, radii, R_OBS) <= truth + 1e-9)


@pytest.mark.parametrize(
    ("p", "alpha", "unseen", "m"),
    [(0.1, 0.99, 1.0, 2), (0.1, 0.99, 0.8, 3), (0.1, 0.90, 1.0, 1), (0.1, 0.95, 1.0, 2),
     (0.1, 0.99, 0.0, None), (1.0, 0.99, 1.0, None), (0.0, 0.99, 0.5, 1)],
)  # fmt: skip
def test_the_misses_needed_by_hand(p, alpha, unseen, m):
    # p^m <= (1 − α)·f: 0.1² = 0.01 <= 0.01; 0.01 > 0.008 >= 0.001; 0.1 <= 0.1; 0.01 <= 0.05
    assert misses_needed(p, alpha, unseen) == m


def test_the_bounded_disc_by_hand():
    # need_k = (lead + k)·Δt·v + base = 0.95 at k = 1 and 1.05 at k = 2
    points, clear = np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([2.0, 1.0])
    means = np.array([[[5.0, 0.0], [1.2, 0.0]], [[5.0, 0.0], [1.2, 0.0]]])
    r = np.array([[4.5, 3.0], [4.5, 3.0]])
    got = bounded_r_safe(r, means, points, clear, lead=1, dt=0.2, speed=0.5, base=0.75)
    # k = 1: both clear, 5 − 1 = 4; the second mean is 0.2 from a clear point: base.
    # k = 2: only the origin is clear: 4.5 stays; 1.2 < 3: cut to 1.2
    np.testing.assert_allclose(got, [[4.0, 0.75], [4.5, 1.2]])


def test_the_probes_are_the_centre_and_25_rings_of_48():
    p = probes(np.array([1.0, 2.0]))
    assert p.shape == (1 + 25 * 48, 2)
    np.testing.assert_allclose(p[0], [1.0, 2.0])
    np.testing.assert_allclose(np.hypot(*(p[1:] - [1.0, 2.0]).T).max(), 2.5)


def _lidar_belief():
    scenario = presets.get("paper-5r4o-lidar")
    return scenario, ObstacleBelief.from_scenario(scenario)


def test_a_track_missed_out_of_range_is_cut_to_the_clear_view_and_nothing_else():
    _, belief = _lidar_belief()
    z = np.array([[4.6, 1.0], [1.0, 3.0], [9.0, 1.0], [5.0, 9.0]])
    observer, robots = np.array([1.0, 1.0]), np.array([[1.0, 1.0]])
    belief.update(z, np.ones(4, bool), observer, robots)
    seen = np.array([False, True, True, True])  # obstacle 0: missed from now on
    for _ in range(6):
        belief.update(z, seen, observer, robots)
    assert belief.missed_streak.tolist() == [6, 0, 0, 0]
    means, _ = belief.predict(8)
    r = np.full((8, 4), 6.0)  # discs wide enough to cover the robot
    out = view_bounded(belief, r, means, belief.tracked, alpha=0.99, base=0.75, centre=observer)
    np.testing.assert_array_equal(out[:, 1:], r[:, 1:])  # the tracks measured: as they were
    assert np.all(out[:, 0] < r[:, 0] - 1.0) and np.all(out[:, 0] >= 0.75)
    # the cut disc ends at the nearest probe clear at step k: |μ_k − q| for that q
    m = misses_needed(belief.miss_probability, 0.99, float(belief.unseen_fraction[0]))
    assert m == 3  # f = 0.968 < 1: 0.1² > 0.01·f
    pts = probes(observer)
    clear = np.min([hidden_distance(pts, *v) for v in belief.views(m)], axis=0)
    for k in range(8):
        need = (m - 1 + 1 + k + 1) * 0.2 * 0.6 + 0.75  # lead m − 1 + latency 1, v = 0.6 m/s
        gaps = np.hypot(*(pts[clear >= need] - means[k, 0]).T)
        assert out[k, 0] == pytest.approx(gaps.min(), abs=1e-12)
    assert view_bounded(belief, r, means, belief.tracked, alpha=0.99, base=0.75,
                        centre=observer) is not r  # fmt: skip


def test_a_belief_that_measures_everything_keeps_every_disc():
    scenario = presets.get("paper-5r4o")
    belief = ObstacleBelief.from_scenario(scenario)
    z = np.array([[9.0, 9.0], [1.5, 1.0], [9.0, 1.0], [5.0, 9.0]])
    for _ in range(4):
        belief.update(z, None, np.array([1.0, 1.0]), np.array([[1.0, 1.0]]))
    means, _ = belief.predict(8)
    r = np.full((8, 4), 3.0)
    assert view_bounded(belief, r, means, belief.tracked, alpha=0.99, base=0.75,
                        centre=np.array([1.0, 1.0])) is r  # fmt: skip


def test_the_views_and_the_option_are_checked():
    _, belief = _lidar_belief()
    with pytest.raises(ValueError, match=r"steps must be an integer in \[1, 0\], got 1"):
        belief.views(1)
    with pytest.raises(ValueError, match="MPC view_bound must be True or False, got 'yes'"):
        RiskBoundedMPC(view_bound="yes")
