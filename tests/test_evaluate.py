"""The evaluation harness's Python API: rows, aggregation, α, failures, workers,
rendering and bad settings. The policies here are used by name (``test_evaluate:...``)
also by test_evaluate_cli.py and test_evaluate_files.py."""

import math
import sys
import types

import numpy as np
import pytest
from scipy import stats

import riskenv
from riskenv.envs.navigation import RiskNavEnv
from riskenv.episodes.records import ROW_KEYS, EpisodeRecord, aggregate, mean_ci95
from riskenv.evaluate import run
from riskenv.sim.overlays import Circle

FAST = {"max_steps": 30}
TAGGED = "test_evaluate:Tagged"
DOCUMENTED_ROW_KEYS = {
    "policy", "alpha", "scenario", "episodes", "success_rate", "time_to_finish_s",
    "min_d_rr_m", "min_d_ro_m", "mean_solve_ms", "p95_solve_ms", "mpc_solves",
    "collisions", "collisions_robot", "collisions_obstacle", "collisions_wall",
    "solver_failures", "safety_interventions", "path_length_m",
}  # fmt: skip
CI_KEYS = {f"{k}_ci95" for k in DOCUMENTED_ROW_KEYS - {"policy", "alpha", "scenario", "episodes", "success_rate"}}  # fmt: skip
SOLO = riskenv.Scenario(
    name="solo",
    n_robots=1,
    n_obstacles=0,
    placement=riskenv.FixedPlacement(((1.0, 1.0),), ((3.0, 1.0),)),
)


class Tagged:
    """Drives at the goal; reports one fake "solve" of α milliseconds per act and offers
    a disc of radius α around every robot, so tests see what α reached the policy."""

    failures = 0

    def __init__(self, alpha: float = 0.5) -> None:
        self.alpha = alpha

    def reset(self, env, seed=None):
        self.layout, self.sc = env.observation_layout, env.scenario
        self.calls, self.positions = 0, {}

    def act(self, observations):
        self.calls += 1
        actions = {}
        for agent, vector in observations.items():
            seen = self.layout.decode(vector)
            self.positions[agent] = tuple(float(v) for v in seen.position)
            step = (seen.goal - seen.position) / self.sc.dt
            actions[agent] = np.clip(step, -self.sc.v_max, self.sc.v_max).astype(np.float32)
        return actions

    def statistics(self):
        return {"solve_times_s": [self.alpha * 1e-3] * self.calls, "solver_failures": self.failures}

    def overlays(self):
        return tuple(Circle(p, self.alpha) for p in self.positions.values())


class FailsToSolve(Tagged):
    """Reaches the goal like Tagged but reports one solver failure."""

    failures = 1


class RaisesOnSeed:
    """Stands still; raises on its third act in the episode of seed 8."""

    def reset(self, env, seed=None):
        self.seed, self.calls = seed, 0

    def act(self, observations):
        self.calls += 1
        if self.seed == 8 and self.calls == 3:
            raise RuntimeError("boom on seed 8")
        return {a: np.zeros(2, dtype=np.float32) for a in observations}


def comparable(record: EpisodeRecord) -> dict:
    """The record without solve times, NaN as None (NaN != NaN)."""
    out = record.as_dict()
    del out["mean_solve_ms"], out["p95_solve_ms"]
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in out.items()}


# ------------------------------------------------------------------------- Python API


def test_one_episode_gives_one_row_with_the_paper_columns():
    results = run(policies=["random"], overrides=FAST)
    (row,) = results.rows
    assert list(row) == list(ROW_KEYS) and set(row) == DOCUMENTED_ROW_KEYS
    assert (row["policy"], row["alpha"], row["scenario"], row["episodes"]) == (
        "random", None, "paper-3r2o[max_steps=30]", 1,
    )  # fmt: skip
    (episode,) = results.episodes
    assert episode.seed == 7  # the paper presets' seed
    assert 0.0 <= row["success_rate"] <= 1.0 and row["success_rate"] == float(episode.success)
    assert row["mpc_solves"] == 30 == episode.mpc_solves  # one per control cycle
    assert math.isnan(row["mean_solve_ms"])  # random reports no solve times
    assert row["min_d_rr_m"] == episode.min_d_rr_m > 0


def test_several_episodes_give_means_and_student_t_intervals():
    results = run(policies=["random"], episodes=3, overrides=FAST)
    (row,) = results.rows
    assert set(row) == DOCUMENTED_ROW_KEYS | CI_KEYS
    assert [e.seed for e in results.episodes] == [7, 8, 9]
    values = [e.min_d_ro_m for e in results.episodes]
    assert len(set(values)) == 3  # the seeds differ
    assert row["min_d_ro_m"] == pytest.approx(np.mean(values))
    half = stats.t.ppf(0.975, 2) * np.std(values, ddof=1) / np.sqrt(3)
    assert row["min_d_ro_m_ci95"] == pytest.approx(half)
    assert row["success_rate"] == np.mean([e.success for e in results.episodes])
    assert [
        e.seed for e in run(policies=["random"], seed=3, episodes=2, overrides=FAST).episodes
    ] == [3, 4]


def test_means_and_intervals_ignore_nan():
    t1 = stats.t.ppf(0.975, 1)
    assert mean_ci95([1.0, math.nan, 3.0]) == pytest.approx((2.0, t1 * math.sqrt(2) / math.sqrt(2)))
    mean, half = mean_ci95([5.0, math.nan])
    assert mean == 5.0 and math.isnan(half)
    assert all(math.isnan(v) for v in mean_ci95([math.nan, math.nan]))
    nan = math.nan
    same = dict(min_d_rr_m=1, min_d_ro_m=1, mean_solve_ms=1, p95_solve_ms=1, path_length_m=8.0)
    ok = EpisodeRecord("p", 0.9, "s", 7, True, 8.0, mpc_solves=40, collisions=0, **same)
    failed = EpisodeRecord("p", 0.9, "s", 8, False, nan, mpc_solves=300, collisions=2, **same)
    row = aggregate([ok, failed])
    assert row["success_rate"] == 0.5
    assert row["time_to_finish_s"] == 8.0 and math.isnan(row["time_to_finish_s_ci95"])
    assert row["mpc_solves"] == 170.0 and row["collisions"] == 1.0


def test_alpha_reaches_the_policies_that_take_it_and_others_run_once():
    results = run(policies=["random", TAGGED], alphas=[0.9, 0.99], overrides=FAST)
    assert [(r["policy"], r["alpha"]) for r in results.rows] == [
        ("random", None), (TAGGED, 0.9), (TAGGED, 0.99),
    ]  # fmt: skip
    assert len(results.episodes) == 3  # random once, not once per α
    assert [r["mean_solve_ms"] for r in results.rows[1:]] == pytest.approx([0.9, 0.99])


def test_success_needs_every_robot_home_and_no_solver_failure():
    good = run(policies=[TAGGED], scenario=SOLO)
    bad = run(policies=["test_evaluate:FailsToSolve"], scenario=SOLO)
    assert good.episodes[0].success and good.episodes[0].time_to_finish_s == pytest.approx(2.0)
    assert not bad.episodes[0].success and bad.episodes[0].solver_failures == 1
    assert bad.episodes[0].time_to_finish_s == pytest.approx(2.0)  # it did arrive
    assert "| Yes " in good.table() and "| No " in bad.table()


def test_an_episode_that_raises_is_one_failed_record_and_the_run_goes_on(tmp_path):
    results = run(policies=["test_evaluate:RaisesOnSeed"], episodes=3, overrides=FAST, out=tmp_path)
    seeds = [e.seed for e in results.episodes]
    errors = [e.error for e in results.episodes]
    assert seeds == [7, 8, 9] and errors[0] == errors[2] == ""
    assert errors[1].startswith("RuntimeError: boom on seed 8")
    failed = results.episodes[1]
    assert not failed.success and math.isnan(failed.min_d_rr_m)
    (row,) = results.rows
    assert row["episodes"] == 3 and row["mpc_solves"] == 30  # NaN of the crash left out
    assert [f["seed"] for f in results.meta["failed_episodes"]] == [8]
    (path,) = (tmp_path / "trajectories").glob(
        "test_evaluate-RaisesOnSeed~*_anone_paper-3r2o-max_steps-30-~*_s8-*.npz"
    )
    partial = np.load(path)
    assert partial["robots"].shape == (3, 3, 2)  # reset + the two steps before the crash


def test_workers_give_the_same_episodes_as_one_process():
    kwargs = dict(policies=["random", TAGGED], alphas=[0.9], episodes=3, overrides=FAST)
    one, two = run(workers=1, **kwargs), run(workers=2, **kwargs)
    assert [comparable(r) for r in one.episodes] == [comparable(r) for r in two.episodes]
    assert [(e.policy, e.seed) for e in two.episodes] == [
        ("random", 7), ("random", 8), ("random", 9), (TAGGED, 7), (TAGGED, 8), (TAGGED, 9),
    ]  # fmt: skip
    for a, b in zip(one.outcomes, two.outcomes, strict=True):
        for key in a.trajectory:
            np.testing.assert_array_equal(a.trajectory[key], b.trajectory[key])


def test_render_human_draws_every_step_with_the_policy_overlays(monkeypatch):
    drawn = []
    monkeypatch.setattr(
        RiskNavEnv, "render", lambda self: drawn.append((self.render_mode, self._overlays))
    )
    run(policies=[TAGGED], alphas=[0.5], overrides={"max_steps": 5}, render="human")
    assert len(drawn) == 6 and {mode for mode, _ in drawn} == {"human"}  # reset + 5 steps
    assert len(drawn[-1][1]) == 3 and all(c.radius == 0.5 for c in drawn[-1][1])


def test_video_streams_every_frame_to_imageio(monkeypatch, tmp_path):
    class Writer:
        def __init__(self, path, fps):
            self.path, self.fps, self.frames, self.closed = path, fps, [], False

        def append_data(self, frame):
            self.frames.append(frame)

        def close(self):
            self.closed = True

    writers = []
    v2 = types.ModuleType("imageio.v2")
    v2.get_writer = lambda path, fps: writers.append(Writer(path, fps)) or writers[-1]
    parent = types.ModuleType("imageio")
    parent.v2 = v2
    monkeypatch.setitem(sys.modules, "imageio", parent)
    monkeypatch.setitem(sys.modules, "imageio.v2", v2)
    run(policies=["random"], episodes=2, overrides={"max_steps": 4}, video=tmp_path / "run.mp4")
    (writer,) = writers
    assert writer.path == str(tmp_path / "run.mp4") and writer.fps == 5 and writer.closed
    assert len(writer.frames) == 2 * (5 + 5)  # each episode: a 1 s title card, reset + 4 steps
    assert writer.frames[0].shape == (640, 640, 3) and writer.frames[0].dtype == np.uint8
    frames = writer.frames
    assert all(np.array_equal(frames[0], f) for f in frames[:5])  # the title card
    assert (
        not np.array_equal(frames[4], frames[5]) and np.array_equal(frames[0], frames[10]) is False
    )
    assert (frames[0] == 255).mean() > 0.9  # white, with the row's name
    band = slice(0, 24)
    assert not np.array_equal(frames[5][band], frames[6][band])  # the caption's time moved on
    assert frames[5][band].min() == 0 and (frames[5][band] == 255).mean() > 0.5  # black on white


def test_every_video_frame_names_the_episode_and_its_state():
    from riskenv.episodes.records import EpisodeTask
    from riskenv.episodes.video import frame_caption, title_lines

    task = EpisodeTask("mpc", 0.95, riskenv.scenarios.get("paper-3r2o"), 7)
    assert frame_caption(task, 3.2, 1) == "mpc · α 0.95 · seed 7 · t 3.2 s · 1 collision"
    assert frame_caption(task, 0.0, 0) == "mpc · α 0.95 · seed 7 · t 0.0 s · 0 collisions"
    assert title_lines(task) == ["mpc, α 0.95", "paper-3r2o, seed 7"]
    no_alpha = EpisodeTask("rvo", None, task.scenario, 8, label="orca")
    assert frame_caption(no_alpha, 1.0, 2) == "orca · seed 8 · t 1.0 s · 2 collisions"


def test_bad_settings_raise_value_errors_naming_the_value():
    with pytest.raises(ValueError, match=r"alpha must lie in \(0, 1\), got 0"):
        run(policies=["random"], alphas=[0])
    with pytest.raises(ValueError, match=r"unknown scenario field\(s\) 'max_step'"):
        run(policies=["random"], overrides={"max_step": 3})
    with pytest.raises(ValueError, match="plot=True needs out"):
        run(policies=["random"], plot=True)
