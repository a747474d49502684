"""The batched environment: parallel_env's episodes, the vector API, seeds and errors."""

import math

import numpy as np
import pytest

import riskenv
from riskenv.sim.vector_streams import NoiseBlocks

P3, P5 = riskenv.scenarios.get("paper-3r2o"), riskenv.scenarios.get("paper-5r4o")
MIXED = ["paper-3r2o", "paper-5r4o", "paper-3r2o", "paper-5r4o"]


def vector_metrics(names, actions, seed, **kw):
    venv = riskenv.vector_env(names, len(names), max_steps=40, **kw)
    venv.reset(seed=seed)
    out = {c: [] for c in range(len(names))}
    for t in range(len(actions)):
        _, _, _, _, info = venv.step(actions[t])
        for c in np.flatnonzero(info["_final_obs"]):
            out[c].append(info["final_metrics"][c].as_dict())
    return out


def reference_metrics(names, actions, seed):
    out = {}
    for c, name in enumerate(names):
        env, episodes = riskenv.parallel_env(name, max_steps=40), []
        env.reset(seed=seed + c)
        for t in range(len(actions)):
            env.step({a: actions[t, c, int(a[6:])] for a in env.agents})
            if not env.agents:
                episodes.append(env.episode_metrics().as_dict())
                env.reset()
        out[c] = episodes
    return out


def same(a, b):
    """Metric dicts equal, nan equal to nan."""
    return repr(a) == repr(b)


@pytest.mark.parametrize("arenas_per_space", [1, 32])
def test_mixed_batch_metrics_equal_parallel_env(arenas_per_space):
    rng = np.random.default_rng(11)
    actions = rng.uniform(-1.3, 1.3, (130, len(MIXED), 5, 2))
    got = vector_metrics(MIXED, actions, 100, arenas_per_space=arenas_per_space)
    want = reference_metrics(MIXED, actions, 100)
    assert [len(v) for v in got.values()] == [3, 3, 3, 3]
    for c in got:
        assert same(got[c], want[c]), c


def test_arrivals_and_parking_match_parallel_env():
    """Commands straight to the goals: robots arrive, park and the copy resets (one
    arena per space: bit for bit, contacts included)."""
    venv = riskenv.vector_env(MIXED, 4, seed=5, arenas_per_space=1)
    obs, info = venv.reset()
    refs = [riskenv.parallel_env(n) for n in MIXED]
    ref_obs = [r.reset(seed=5 + c)[0] for c, r in enumerate(refs)]
    for c, sc in enumerate(venv.scenarios):
        assert not info["robot_mask"][c, sc.n_robots :].any()
        seen = venv.padded.layout.decode(obs[c, : sc.n_robots])
        mine = refs[c].observation_layout.decode(np.stack(list(ref_obs[c].values())))
        np.testing.assert_array_equal(seen.position, mine.position)
        np.testing.assert_array_equal(seen.obstacle_measurements[:, : sc.n_obstacles],
                                      mine.obstacle_measurements)  # fmt: skip
    ended = []
    for _ in range(120):
        to_goal = venv.goals - venv.positions
        step = np.clip(to_goal / 0.2, -1, 1)
        obs, rewards, term, _trunc, info = venv.step(step)
        assert not (rewards[~info["live"]]).any() and not (term & ~info["live"]).any()
        for c in np.flatnonzero(info["_final_obs"]):
            ended.append((c, info["final_metrics"][c]))
    assert ended and all(m.control_cycles >= 1 for _, m in ended)
    for c, metrics in ended[:2]:
        ref = refs[c]
        while ref.agents:
            step = np.clip((ref.simulation.goals - ref.simulation.positions) / 0.2, -1, 1)
            ref.step({a: step[int(a[6:])] for a in ref.agents})
        assert same(ref.episode_metrics().as_dict(), metrics.as_dict())


def test_one_scenario_gives_parallel_envs_observations_and_spaces():
    venv = riskenv.vector_env("paper-3r2o", 3, seed=9)
    obs, _info = venv.reset()
    assert obs.shape == (3, 3, 18) and obs.dtype == np.float32
    assert venv.single_observation_space == riskenv.parallel_env().observation_space("robot_0")
    assert venv.single_action_space.shape == (2,) and venv.action_space.shape == (3, 3, 2)
    assert venv.metadata["autoreset_mode"].name == "SAME_STEP"
    for c in range(3):
        ref, _ = riskenv.parallel_env().reset(seed=9 + c)
        np.testing.assert_array_equal(obs[c], np.stack(list(ref.values())))
    again, _ = riskenv.vector_env("paper-3r2o", 3).reset(seed=[9, 10, 11])
    np.testing.assert_array_equal(obs, again)
    following, _ = venv.reset()  # each copy's next episode of its own stream
    env = riskenv.parallel_env()
    env.reset(seed=9)
    np.testing.assert_array_equal(following[0], np.stack(list(env.reset()[0].values())))


def test_autoreset_reports_the_final_observation_and_metrics():
    venv = riskenv.vector_env("paper-3r2o", 2, seed=1, max_steps=3)
    venv.reset()
    for _ in range(2):
        _, _, _, trunc, info = venv.step(np.zeros((2, 3, 2)))
        assert not trunc.any() and not info["_final_obs"].any()
    obs, _, term, trunc, info = venv.step(np.zeros((2, 3, 2)))
    assert trunc.all() and not term.any() and info["_final_obs"].all()
    assert [m.control_cycles for m in info["final_metrics"]] == [3, 3]
    assert not np.array_equal(obs, info["final_obs"])  # the next episode's start
    assert math.isnan(info["final_metrics"][0].time_to_finish_s)


def test_noise_drawn_in_blocks_equals_step_by_step_draws():
    blocks = NoiseBlocks([(3, 2, 2), (5, 4, 2)], block=4)
    blocks.restart(0, np.random.default_rng(3))
    blocks.restart(1, np.random.default_rng(4))
    one, two = np.random.default_rng(3), np.random.default_rng(4)
    for _ in range(10):
        got = blocks.take()
        np.testing.assert_array_equal(got[0, :3, :2], one.standard_normal((3, 2, 2)))
        np.testing.assert_array_equal(got[1], two.standard_normal((5, 4, 2)))
        assert not got[0, 3:].any() and not got[0, :, 2:].any()


@pytest.mark.parametrize("bad", [0, -2, 2.5, True, "4"])
def test_num_envs_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match=f"num_envs must be a positive integer, got {bad!r}"):
        riskenv.vector_env("paper-3r2o", bad)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match=r"one v_max \(one action box\), got \[1.0, 2.0\]"):
        riskenv.vector_env([P3, P3.replace(v_max=2.0)], 2)
    with pytest.raises(ValueError, match="or 3 of them \\(one per copy\\), got 2"):
        riskenv.vector_env([P3, P5], 3)
    with pytest.raises(ValueError, match="unknown vector_env\\(\\) option\\(s\\) 'speed'"):
        riskenv.vector_env("paper-3r2o", 2, speed=3)
    with pytest.raises(ValueError, match=r"arenas_per_space must be an integer in \[1, 32\]"):
        riskenv.vector_env("paper-3r2o", 2, arenas_per_space=33)
    venv = riskenv.vector_env(MIXED, 4)
    with pytest.raises(RuntimeError, match="call reset"):
        venv.step(np.zeros((4, 5, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4, 5, 2\) \(num_envs, n_robots, 2\), "
                       r"got \(4, 3, 2\)"):  # fmt: skip
        venv.step(np.zeros((4, 3, 2)))
    actions = np.zeros((4, 5, 2))
    actions[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"finite, got \[nan, 0.0\] for copy 2 robot 1"):
        venv.step(actions)
    with pytest.raises(ValueError, match="one seed per copy \\(4\\), got 2"):
        venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed must be an integer >= 0, got -1"):
        venv.reset(seed=-1)


def batch_episodes(names, arenas_per_space, steps=80):
    venv = riskenv.vector_env(names, len(names), max_steps=40, arenas_per_space=arenas_per_space)
    venv.reset(seed=0)
    rng, out = np.random.default_rng(0), []
    for _ in range(steps):
        info = venv.step(rng.uniform(-1.2, 1.2, (len(names), 5, 2)))[4]
        out += [(c, info["final_metrics"][c]) for c in np.flatnonzero(info["_final_obs"])]
    return [m for _, m in sorted(out, key=lambda x: x[0])]


def test_grouped_arenas_differ_only_where_contacts_pile_up():
    """32 arenas per space against 1 (= parallel_env): most episodes equal bit for bit,
    every one with fewer than two collisions does, and the means agree (the 1,000-episode
    comparison is ``benchmarks/bench_vec_env.py --agreement 1000``)."""
    names = ["paper-3r2o", "paper-5r4o"] * 32
    grouped, exact = batch_episodes(names, 32), batch_episodes(names, 1)
    assert len(grouped) == len(exact) == 128
    equal = [same(a.as_dict(), b.as_dict()) for a, b in zip(grouped, exact, strict=True)]
    assert np.mean(equal) >= 0.9
    assert all(e for e, b in zip(equal, exact, strict=True) if b.collisions < 2)
    for key in ("min_d_rr_m", "min_d_ro_m", "collisions"):
        a = np.nanmean([getattr(m, key) for m in grouped])
        b = np.nanmean([getattr(m, key) for m in exact])
        assert abs(a - b) <= 0.02 * abs(b), key


def test_a_closed_env_resets_into_fresh_spaces_and_replays_its_seed():
    venv = riskenv.vector_env("paper-3r2o", 2)
    first, _ = venv.reset(seed=3)
    venv.step(np.zeros((2, 3, 2)))
    venv.close()
    with pytest.raises(RuntimeError, match="call reset"):
        venv.step(np.zeros((2, 3, 2)))
    again, _ = venv.reset(seed=3)
    np.testing.assert_array_equal(first, again)
    assert venv.step(np.zeros((2, 3, 2)))[0].shape == (2, 3, 18)


def test_a_sensor_other_than_the_default_is_refused_by_name():
    with pytest.raises(
        ValueError,
        match=r"vector_env measures with the default \(gaussian\) sensor only, got 'paper-5r4o-rb'",
    ):
        riskenv.vector_env("paper-5r4o-rb", 2)
