"""The figures at 3, 12 and 20 rows or robots: no overlapping labels (text extents),
legends outside the panels, no robot in the obstacles' grey, collisions marked,
intervals inside the domain, clearance axes from the contact distance, empty panels
that say why."""

import itertools
import math

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from riskenv import scenarios
from riskenv.episodes.loop import run_episode
from riskenv.episodes.records import EpisodeRecord, EpisodeTask
from riskenv.results import plots
from riskenv.sim.overlays import OBSTACLE_COLOR


def extents(fig, texts):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [t.get_window_extent(renderer) for t in texts if t.get_visible() and t.get_text()]


def assert_apart(boxes):
    for a, b in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), f"labels overlap: {a} and {b}"


def inside(fig, box):
    w, h = fig.canvas.get_width_height()
    return box.x0 >= -1 and box.y0 >= -1 and box.x1 <= w + 1 and box.y1 <= h + 1


def records(rows, per_row=3, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(rows):
        alpha = None if k % 4 == 3 else round(0.5 + 0.04 * k, 2)
        for s in range(per_row):
            out.append(EpisodeRecord(f"policy-{k}", alpha, "paper-3r2o", s, True,
                                     time_to_finish_s=9 + rng.random(), min_d_rr_m=0.6 + rng.random(),
                                     min_d_ro_m=0.7 + rng.random(), collisions=0))  # fmt: skip
    return out


@pytest.fixture(scope="module")
def crowd():
    """An episode of 20 robots and 20 obstacles, with contacts."""
    sc = scenarios.get("random-20r20o").replace(max_steps=25)
    return run_episode(EpisodeTask("random", None, sc, 7)), sc


@pytest.mark.parametrize("n", [3, 12, 20])
def test_the_trajectory_figure_keeps_its_legend_outside_and_no_robot_grey(n):
    sc = scenarios.get(f"random-{n}r4o").replace(max_steps=20)
    outcome = run_episode(EpisodeTask("random", None, sc, 7))
    fig = plots.trajectory_figure(outcome, sc)
    room, key = fig.axes
    legend = key.get_legend()
    texts = extents(fig, legend.get_texts())
    assert len(texts) >= n + 1
    assert_apart(texts)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = legend.get_window_extent(renderer)
    assert not box.overlaps(room.get_window_extent(renderer)) and inside(fig, box)
    assert inside(fig, room.yaxis.label.get_window_extent(renderer))
    grey = np.array(OBSTACLE_COLOR) / 255
    robots = [line for line in room.lines if str(line.get_label()).startswith("robot_")]
    assert len(robots) == n
    for line in robots:
        rgb = np.array(to_rgb(line.get_color()))
        assert np.ptp(rgb) > 0.1 and not np.allclose(rgb, grey, atol=0.1)
    assert len({to_rgb(line.get_color()) for line in robots}) == n  # one colour each


def test_each_collision_is_marked_where_it_happened_and_titled(crowd):
    outcome, sc = crowd
    events = outcome.trajectory["collisions"]
    r = outcome.record
    assert len(events) == r.collisions > 0
    fig = plots.trajectory_figure(outcome, sc)
    room = fig.axes[0]
    marked = [line for line in room.lines if str(line.get_label()).startswith("contact with")]
    assert sum(len(line.get_xdata()) for line in marked) == r.collisions
    for line in marked:  # at a robot's centre at that time: inside the room
        assert np.all((line.get_xdata() >= 0) & (line.get_xdata() <= sc.workspace[0]))
    title = room.get_title()
    assert f"{r.collisions:.0f} collisions (robot {r.collisions_robot:.0f}, obstacle" in title
    assert "not every robot arrived" in title and "no success" in title


def test_the_outcome_line_gives_success_time_and_collisions():
    ok = EpisodeRecord("mpc", 0.9, "s", 7, True, 9.24, collisions=1, collisions_robot=1,
                       collisions_obstacle=0, collisions_wall=0)  # fmt: skip
    assert plots.outcome_line(ok) == "success · finished in 9.2 s · 1 collision (robot 1, obstacle 0, wall 0)"  # fmt: skip
    failed = EpisodeRecord("mpc", 0.9, "s", 7, False, error="RuntimeError: boom")
    assert plots.outcome_line(failed) == "failed: RuntimeError: boom"


@pytest.mark.parametrize("rows", [3, 12, 20])
def test_the_comparison_figure_stays_readable(rows):
    fig = plots.comparison_figure(records(rows), scenarios.get("paper-3r2o"))
    first = fig.axes[0]
    labels = extents(fig, first.get_yticklabels())
    assert len(labels) == rows
    assert_apart(labels)
    assert all(inside(fig, b) for b in labels)
    renderer = fig.canvas.get_renderer()
    panels = [ax.get_window_extent(renderer) for ax in fig.axes]
    for label in labels:
        assert not any(label.overlaps(p) for p in panels)  # left of every panel
    for ax in fig.axes:
        assert_apart(extents(fig, ax.get_xticklabels()))
    legend = fig.legends[0].get_window_extent(renderer)
    assert not any(legend.overlaps(p) for p in panels) and inside(fig, legend)


def test_the_clearance_axes_start_at_the_contact_distance():
    sc = scenarios.get("paper-3r2o")
    fig = plots.comparison_figure(records(3), sc)
    _, rr, ro = fig.axes
    assert 0.45 < rr.get_xlim()[0] < 2 * sc.robot_radius  # not zoomed to the data's range
    assert 0.5 < ro.get_xlim()[0] < sc.robot_radius + sc.obstacle_radius
    rows = [row(a, 0.6 + a / 100, 0.002) for a in (0.9, 0.95, 0.99)]
    fig = plots.tradeoff_figure(rows, sc)
    assert 0.45 < fig.axes[1].get_ylim()[0] < 0.5


def row(alpha, value, ci, policy="p"):
    keys = ("time_to_finish_s", "min_d_rr_m", "min_d_ro_m")
    return {"policy": policy, "alpha": alpha, "scenario": "s", "episodes": 3,
            **dict.fromkeys(keys, value), **{f"{k}_ci95": ci for k in keys}}  # fmt: skip


def test_trade_off_intervals_stop_at_the_domain():
    fig = plots.tradeoff_figure([row(0.9, 0.5, 2.0), row(0.99, 0.8, 2.0)])
    time = fig.axes[0]
    (bars,) = [c for c in time.collections if c.get_segments()]
    lows = [min(s[:, 1]) for s in bars.get_segments()]
    highs = [max(s[:, 1]) for s in bars.get_segments()]
    assert lows == pytest.approx([0.0, 0.0]) and highs == pytest.approx([2.5, 2.8])


def test_an_empty_panel_says_why():
    nan = math.nan
    rows = [row(a, 1.0, 0.1) | {"time_to_finish_s": nan, "min_d_ro_m": nan} for a in (0.9, 0.99)]
    fig = plots.tradeoff_figure(rows, scenarios.get("circle-8"))
    time, rr, ro = fig.axes
    assert [t.get_text() for t in time.texts] == [
        "nothing to draw:\nno episode had every robot arrive"
    ]
    assert [t.get_text() for t in ro.texts] == ["nothing to draw:\nno obstacles in the scenario"]
    assert not rr.texts and list(time.get_xticks()) == []
    none = [EpisodeRecord("a", None, "s", 1, False), EpisodeRecord("b", None, "s", 1, False)]
    fig = plots.comparison_figure(none, scenarios.get("circle-8"))
    assert all(ax.texts[0].get_text().startswith("nothing to draw:") for ax in fig.axes)
