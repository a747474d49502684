"""Scenarios and placement: every preset samples valid layouts; bad requests fail clearly."""

import math
import time

import numpy as np
import pytest

import riskenv
from riskenv import scenarios
from riskenv.scenarios.placement import check_layout, sample_discs

PAPER = ["paper-3r2o", "paper-5r2o", "paper-5r4o"]


def test_presets_are_the_documented_ones():
    assert scenarios.names() == [
        "circle-8",
        "crossing",
        *PAPER,
        "paper-5r4o-lidar",
        "paper-5r4o-rb",
    ]
    assert scenarios.families() == ["circle-N", "random-NrMo"]


def test_every_preset_samples_valid_layouts(preset):
    sc = scenarios.get(preset)
    for seed in range(20):
        layout = sc.placement.sample(sc, np.random.default_rng(seed))
        check_layout(layout, *sc.geometry)  # raises on overlap or out of bounds
        assert layout.starts.shape == (sc.n_robots, 2)
        assert layout.obstacle_positions.shape == (sc.n_obstacles, 2)
        speeds = np.linalg.norm(layout.obstacle_velocities, axis=1)
        assert np.all((speeds >= sc.obstacle_speed[0]) & (speeds <= sc.obstacle_speed[1]))


@pytest.mark.parametrize("name", PAPER)
def test_paper_presets_need_6_to_8_seconds_alone_and_obstacles_cross_the_lanes(name):
    sc = scenarios.get(name)
    assert (sc.n_robots, sc.n_obstacles, sc.seed) == (int(name[6]), int(name[8]), 7)
    for seed in range(20):
        layout = sc.placement.sample(sc, np.random.default_rng(seed))
        # Per-axis speed limit: a lone robot needs max(|dx|, |dy|) / v_max.
        alone = np.abs(layout.goals - layout.starts).max(axis=1) / sc.v_max
        assert np.all((alone >= 6.0) & (alone <= 8.0))
        v = layout.obstacle_velocities
        assert np.all(
            np.abs(v[:, 0]) <= 0.5 * np.linalg.norm(v, axis=1) + 1e-12
        )  # ±30° of vertical
        x, y = layout.obstacle_positions.T
        assert np.all((x >= 3.5) & (x <= 6.5) & (y >= 2.5) & (y <= 7.5))  # where the lanes cross


def test_circle_robots_swap_antipodal_points():
    sc = scenarios.get("circle-8")
    layout = sc.placement.sample(sc, np.random.default_rng(0))
    np.testing.assert_allclose(layout.starts + layout.goals, np.full((8, 2), 10.0), atol=0.1)
    np.testing.assert_allclose(np.linalg.norm(layout.starts - 5.0, axis=1), 4.0, atol=0.08)
    other = sc.placement.sample(sc, np.random.default_rng(1))
    assert not np.array_equal(layout.starts, other.starts)  # ±5 cm of seeded jitter


def test_crossing_streams_meet_at_right_angles():
    sc = scenarios.get("crossing")
    layout = sc.placement.sample(sc, np.random.default_rng(0))
    heading = layout.goals - layout.starts
    np.testing.assert_allclose(np.abs(heading[:3, 1]), 0.0, atol=0.41)  # along +x
    np.testing.assert_allclose(np.abs(heading[3:, 0]), 0.0, atol=0.41)  # along +y
    assert np.all(heading[:3, 0] > 6) and np.all(heading[3:, 1] > 6)


@pytest.mark.parametrize(("name", "n", "m"), [("circle-50", 50, 0), ("random-20r20o", 20, 20)])
def test_families_scale_the_workspace(name, n, m):
    sc = scenarios.get(name)
    assert (sc.name, sc.n_robots, sc.n_obstacles) == (name, n, m)
    check_layout(sc.placement.sample(sc, np.random.default_rng(0)), *sc.geometry)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(
        ValueError,
        match=r"unknown scenario 'paper-3r3o'; known scenarios: circle-8, crossing, paper-3r2o.*families: circle-N",
    ):
        scenarios.get("paper-3r3o")


def test_register_adds_a_preset_once():
    scenarios.register(
        "test-lone", lambda: riskenv.Scenario(name="test-lone", n_robots=1, n_obstacles=0)
    )
    try:
        assert riskenv.parallel_env("test-lone").possible_agents == ["robot_0"]
        with pytest.raises(ValueError, match="already registered"):
            scenarios.register("test-lone", lambda: riskenv.Scenario())
    finally:
        scenarios._PRESETS.pop("test-lone")


def test_impossible_random_placement_fails_fast_with_a_clear_message():
    with pytest.raises(
        riskenv.PlacementError,
        match=r"200 robots and 10 obstacles cannot be sampled .* 5.0 x 5.0 m",
    ):
        riskenv.Scenario(n_robots=200, n_obstacles=10, workspace=(5.0, 5.0))


def test_sampling_gives_up_after_a_bounded_number_of_tries():
    start = time.perf_counter()
    with pytest.raises(
        riskenv.PlacementError,
        match=r"could not place robot start \d of 5 without overlap after 200 tries",
    ):
        sample_discs(
            np.random.default_rng(0), 5, np.zeros(2), np.ones(2), 0.25, (np.empty((0, 2)), np.empty(0)), 0.3, 200,
            "robot start",
        )  # fmt: skip
    assert time.perf_counter() - start < 5


def test_patterns_that_cannot_fit_fail_when_the_scenario_is_built():
    with pytest.raises(riskenv.PlacementError, match=r"lanes pattern does not fit 20 robots"):
        riskenv.parallel_env("paper-3r2o", n_robots=20)
    with pytest.raises(riskenv.PlacementError, match=r"circle pattern does not fit 60 robots"):
        riskenv.parallel_env("circle-8", n_robots=60)


def test_fixed_placement_is_checked():
    placement = riskenv.FixedPlacement(((1.0, 1.0), (1.3, 1.0)), ((5.0, 5.0), (7.0, 7.0)))
    with pytest.raises(
        riskenv.PlacementError, match=r"start discs 0 and 1 overlap: centres 0.300 m apart"
    ):
        riskenv.Scenario(n_robots=2, n_obstacles=0, placement=placement)
    outside = riskenv.FixedPlacement(((0.1, 1.0),), ((5.0, 5.0),))
    with pytest.raises(riskenv.PlacementError, match=r"robot start 0 at \[0.1, 1.0\] does not fit"):
        riskenv.Scenario(n_robots=1, n_obstacles=0, placement=outside)
    wrong = riskenv.FixedPlacement(((1.0, 1.0),), ((5.0, 5.0),))
    with pytest.raises(
        riskenv.PlacementError, match=r"starts must have shape \(2, 2\), got \(1, 2\)"
    ):
        riskenv.Scenario(n_robots=2, n_obstacles=0, placement=wrong)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"robot_radius": -0.25}, r"robot_radius must be a number in \(0, 1000\], got -0.25"),
        ({"n_robots": 0}, r"n_robots must be an integer in \[1, 1000\], got 0"),
        ({"sigma_meas": math.nan}, r"sigma_meas must be a number in \[0, 1000\], got nan"),
        ({"sigma_meas": 1e300}, r"sigma_meas must be a number in \[0, 1000\], got 1e\+300"),
        ({"v_max": 1e9}, r"v_max must be a number in \(0, 100\], got 1000000000.0"),
        ({"v_max": 100.0, "dt": 10.0}, r"v_max=100.0 m/s with dt=10.0 s moves discs by more"),
        ({"max_steps": 10**9}, r"max_steps must be an integer in \[1, 1000000\], got 10+"),
        ({"name": "x" * 201}, r"name must be a string of 1 to 200 printable characters"),
        ({"name": "a\nb"}, r"name must be a string of 1 to 200 printable characters"),
        ({"dt": 0.0}, r"dt must be a number in \[0.001, 10\], got 0.0"),
        ({"workspace": (1e9, 10.0)}, r"workspace must be \(width, height\), each in \(0, 10000\]"),
        ({"workspace": (10.0,)}, r"workspace must be \(width, height\)"),
        ({"physics_substeps": 1}, r"physics_substeps=1 .* use physics_substeps >= 5"),
        ({"obstacle_speed": (0.5, 0.2)}, r"obstacle_speed must be \(low, high\)"),
        ({"obstacle_speed": (0.2, 0.9)}, r"exceeds obstacle_max_speed 0.6"),
        (
            {"sensor_noise": 0.1},
            r"unknown scenario field\(s\) 'sensor_noise'; known fields: name, n_robots",
        ),
    ],
)
def test_bad_scenario_values_are_named(change, message):
    with pytest.raises(ValueError, match=message):
        scenarios.get("paper-3r2o").replace(**change)


def test_scenarios_are_frozen_and_hashable():
    sc = scenarios.get("paper-3r2o").replace(workspace=[12, 12])
    assert sc.workspace == (12.0, 12.0)
    assert hash(sc) == hash(scenarios.get("paper-3r2o").replace(workspace=(12.0, 12.0)))
    with pytest.raises(AttributeError):
        sc.n_robots = 4


def test_layout_accepts_lists_and_checks_obstacle_speed():
    layout = riskenv.Layout(
        [[1, 1], [1, 3], [1, 5]], [[9, 1], [9, 3], [9, 5]], [[5, 8], [7, 8]], [[0, 0], [0, 0]]
    )
    assert layout.starts.dtype == float and layout.starts.shape == (3, 2)
    env = riskenv.parallel_env("paper-3r2o")
    env.reset(seed=0, options={"layout": layout})
    fast = riskenv.Layout(
        layout.starts, layout.goals, layout.obstacle_positions, [[3.0, 0.0], [0, 0]]
    )
    with pytest.raises(
        riskenv.PlacementError,
        match=r"obstacle 0 starts at 3.000 m/s, faster than obstacle_max_speed 0.6",
    ):
        env.reset(seed=0, options={"layout": fast})
    with pytest.raises(riskenv.PlacementError, match=r"layout starts must be an array of numbers"):
        riskenv.Layout([[1, "a"]], [[2, 2]], [], [])


def test_fixed_points_must_be_pairs():
    with pytest.raises(
        riskenv.PlacementError, match=r"FixedPlacement starts must be \(x, y\) pairs"
    ):
        riskenv.Scenario(
            n_robots=2,
            n_obstacles=0,
            placement=riskenv.FixedPlacement(((1, 1, 3, 3),), ((5, 5), (7, 7))),
        )


def test_a_min_travel_longer_than_the_workspace_fails_when_built():
    with pytest.raises(
        riskenv.PlacementError,
        match=r"min_travel 2.0 m is longer than the 2.5 x 2.5 m workspace allows \(at most 1.41 m",
    ):
        riskenv.Scenario(n_robots=1, n_obstacles=0, workspace=(2.5, 2.5))


def test_register_takes_a_scenario_or_a_factory_and_refuses_anything_else(monkeypatch):
    monkeypatch.setattr(scenarios, "_PRESETS", dict(scenarios._PRESETS))  # undone after
    mine = riskenv.Scenario(name="mine-2r0o", n_robots=2, n_obstacles=0)
    scenarios.register("mine-2r0o", mine, overwrite=True)
    assert scenarios.get("mine-2r0o") is mine
    scenarios.register("mine-made", lambda: mine.replace(name="mine-made"), overwrite=True)
    assert scenarios.get("mine-made").name == "mine-made"
    with pytest.raises(
        TypeError,
        match=r"register\('bad', …\) needs a Scenario or a function returning one, got str 'paper-3r2o'",
    ):
        scenarios.register("bad", "paper-3r2o")
    assert "bad" not in scenarios.names()
    scenarios.register("returns-none", lambda: None, overwrite=True)
    with pytest.raises(
        ValueError, match="the factory registered as 'returns-none' returned None, not a Scenario"
    ):
        scenarios.get("returns-none")
