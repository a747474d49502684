"""The team-size-free extractor (baselines/ppo/extractor.py) and the feature version."""

import json
import shutil

import numpy as np
import pytest
import torch

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.extractor import POOLINGS, NeighbourExtractor, extractor_of
from baselines.ppo.features import NEIGHBOUR, OWN, PRESENT, FeatureConfig, FeatureEncoder
from baselines.ppo.training import TrainConfig, make_model, make_vec_env
from riskenv import RiskNavEnv, scenarios

K_OBS, K_ROB = 6, 7
CONFIG = FeatureConfig(nearest_obstacles=K_OBS, nearest_robots=K_ROB)


def extractor(pooling):
    torch.manual_seed(0)
    return NeighbourExtractor(CONFIG.space(), K_OBS, K_ROB, pooling, width=16)


def scene_features(name="random-8r6o", seed=3):
    """(8, size) features of every robot of a real scene, after 5 steps at rest."""
    sc = scenarios.get(name)
    env = RiskNavEnv(sc)
    obs, _ = env.reset(seed=seed)
    encoder = FeatureEncoder(sc, CONFIG)
    for _ in range(5):
        obs, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    return encoder.encode_all(obs)


def blocks(x):
    own = x[:, :OWN]
    split = OWN + NEIGHBOUR * K_OBS
    return own, x[:, OWN:split].reshape(-1, K_OBS, NEIGHBOUR), x[:, split:].reshape(-1, K_ROB, 8)


def joined(own, obstacle_rows, robot_rows):
    return np.concatenate(
        [own, obstacle_rows.reshape(len(own), -1), robot_rows.reshape(len(own), -1)], axis=1
    )


def out(net, x):
    with torch.no_grad():
        return net(torch.as_tensor(x, dtype=torch.float32)).numpy()


@pytest.mark.parametrize("pooling", POOLINGS)
def test_shuffling_the_neighbour_slots_leaves_the_output_unchanged(pooling):
    net, x = extractor(pooling), scene_features()
    own, obstacle_rows, robot_rows = blocks(x)
    assert obstacle_rows[..., PRESENT].all() and robot_rows[..., PRESENT].all()  # 6 and 7 here
    rng = np.random.default_rng(0)
    shuffled = joined(own, obstacle_rows[:, rng.permutation(K_OBS)],
                      robot_rows[:, rng.permutation(K_ROB)])  # fmt: skip
    assert not np.array_equal(shuffled, x)
    np.testing.assert_allclose(out(net, shuffled), out(net, x), atol=1e-6)


@pytest.mark.parametrize("pooling", POOLINGS)
def test_absent_slots_do_not_change_the_output_whatever_they_hold(pooling):
    net = extractor(pooling)
    x = scene_features("random-3r2o")  # 2 robots and 2 obstacles seen: the rest absent
    own, obstacle_rows, robot_rows = blocks(x)
    assert obstacle_rows[..., PRESENT].sum(axis=1).tolist() == [2, 2, 2]
    assert robot_rows[..., PRESENT].sum(axis=1).tolist() == [2, 2, 2]
    rng = np.random.default_rng(1)
    for garbage in (
        rng.normal(0, 1e3, (3, K_OBS + K_ROB, 8)),
        np.full((3, K_OBS + K_ROB, 8), np.nan),
    ):
        o, r = obstacle_rows.copy(), robot_rows.copy()
        o[:, 2:], r[:, 2:] = garbage[:, 2:K_OBS], garbage[:, K_OBS + 2 :]
        o[:, 2:, PRESENT] = r[:, 2:, PRESENT] = 0.0
        np.testing.assert_allclose(out(net, joined(own, o, r)), out(net, x), atol=1e-6)
    # and a present slot does change it: the mask is not ignoring everything
    r = robot_rows.copy()
    r[:, 1, :2] += 0.5
    assert np.abs(out(net, joined(own, obstacle_rows, r)) - out(net, x)).max() > 1e-4


@pytest.mark.parametrize("pooling", POOLINGS)
def test_no_neighbour_present_pools_to_zeros(pooling):
    net = extractor(pooling)
    x = scene_features("circle-1")  # alone, no obstacles
    width = 16
    pooled = out(net, x)[:, width:]
    np.testing.assert_array_equal(pooled, np.zeros_like(pooled))


def written_out_case(pooling):
    """The extractor, a real scene in which robot 0 sees no obstacle, its input, the own
    embedding, and per neighbour kind its pool, rows, presence and joined [own, row]."""
    net = extractor(pooling)
    own, obstacle_rows, robot_rows = blocks(scene_features("random-5r3o", seed=4))
    obstacle_rows[0, :, PRESENT] = 0.0
    x = joined(own, obstacle_rows, robot_rows)
    own_embedding = net.own(torch.as_tensor(own, dtype=torch.float32)).detach().numpy()
    kinds = []
    for pool, rows in ((net.obstacles, obstacle_rows), (net.robots, robot_rows)):
        present = rows[..., PRESENT] > 0.5
        assert 0 < present.sum() < present.size
        both = np.concatenate([np.repeat(own[:, None], rows.shape[1], 1), rows], axis=-1)
        kinds.append((pool, present, torch.as_tensor(both, dtype=torch.float32)))
    return net, x, own_embedding, kinds


def test_the_deepsets_pool_is_the_masked_mean_and_max_of_the_joined_encoding():
    # the extractor splits the first layer of φ(own, row); here φ runs on the joined
    # input as written, and the pools are taken over the present rows only
    net, x, own_embedding, kinds = written_out_case("deepsets")
    expected = [own_embedding]
    for pool, present, both in kinds:
        with torch.no_grad():
            e = pool.encode(both).numpy()
        e = np.where(present[..., None], e, np.nan)
        seen = present.any(axis=1)[:, None]
        mean = np.where(seen, np.nanmean(np.where(seen[..., None], e, 0.0), axis=1), 0.0)
        peak = np.where(seen, np.nanmax(np.where(seen[..., None], e, 0.0), axis=1), 0.0)
        expected += [mean, peak]
    np.testing.assert_allclose(out(net, x), np.concatenate(expected, axis=1), atol=1e-5)


def test_the_attention_pool_is_the_softmax_over_present_rows_of_the_joined_encoding():
    # SARL's pool written out: e_i = φ(own, w_i), α_i = ψ(e_i, mean e), softmax over the
    # present rows only, Σ softmax(α)_i · h(e_i); a robot that sees none pools to 0
    net, x, own_embedding, kinds = written_out_case("attention")
    expected = [own_embedding]
    for pool, present, both in kinds:
        pooled = np.zeros((len(x), pool.size), np.float32)
        for b in np.flatnonzero(present.any(axis=1)):
            with torch.no_grad():
                e = pool.encode(both[b][present[b]])
                mean = e.mean(dim=0, keepdim=True).expand_as(e)
                score = pool.score(torch.cat([e, mean], dim=-1))[:, 0]
                pooled[b] = (torch.softmax(score, 0)[:, None] * pool.value(e)).sum(0).numpy()
        expected.append(pooled)
    np.testing.assert_allclose(out(net, x), np.concatenate(expected, axis=1), atol=1e-5)


@pytest.mark.parametrize(("key", "value"), [("nearest_robots", 0), ("nearest_obstacles", -1)])
def test_fewer_than_one_slot_is_refused_naming_the_value(key, value):
    slots = {"nearest_obstacles": 3, "nearest_robots": 4, key: value}
    space = FeatureConfig(**{**slots, key: 0}).space() if value == 0 else CONFIG.space()
    with pytest.raises(ValueError, match=rf"^{key} must be an integer >= 1 .*, got {value}$"):
        NeighbourExtractor(space, **slots)
    if value == 0:
        with pytest.raises(ValueError, match=rf"^{key} must be an integer >= 1 .*, got 0$"):
            TrainConfig(features=FeatureConfig(**slots), extractor="deepsets")


def test_a_space_of_another_size_is_refused():
    with pytest.raises(
        ValueError, match=r"\(66,\) do not hold 6 obstacle and 7 robot slots \(size 114\)$"
    ):
        NeighbourExtractor(FeatureConfig().space(), K_OBS, K_ROB)


def test_an_unknown_extractor_is_refused():
    with pytest.raises(ValueError, match=r"extractor must be one of \('flat', 'deepsets', "):
        TrainConfig(extractor="transformer")


@pytest.mark.parametrize("pooling", POOLINGS)
def test_a_ppo_model_with_the_extractor_runs_on_any_team_size(pooling):
    config = TrainConfig(scenarios=("circle-8",), copies=1, features=CONFIG, extractor=pooling,
                         width=16, net_arch=(16,))  # fmt: skip
    env = make_vec_env(config)
    model = make_model(config, env)
    env.close()
    assert extractor_of(model.policy) == pooling
    assert isinstance(model.policy.features_extractor, NeighbourExtractor)
    for name in ("circle-2", "circle-8", "random-8r6o"):
        actions, _ = model.predict(scene_features(name), deterministic=True)
        assert actions.shape[1] == 2 and np.isfinite(actions).all()


# --------------------------------------------------------------------- feature version


def test_the_specialist_checkpoint_loads_as_feature_version_1():
    specialist = checkpoints.shipped().parent / "specialist"
    meta = json.loads((specialist / checkpoints.META).read_text())
    assert "version" not in meta["features"]  # written before versions existed
    loaded = checkpoints.load(specialist)
    assert loaded.features.version == 1
    assert extractor_of(loaded.model.policy) == "flat"


def test_a_checkpoint_of_another_feature_version_is_refused_by_name(tmp_path):
    copy = tmp_path / "ckpt"
    shutil.copytree(checkpoints.shipped(), copy)
    meta = json.loads((copy / checkpoints.META).read_text())
    meta["features"]["version"] = 7
    (copy / checkpoints.META).write_text(json.dumps(meta))
    with pytest.raises(checkpoints.FeatureVersionError,
                       match=rf"^PPO checkpoint '{copy}' has feature version 7; this code "
                             r"computes feature version\(s\) 1: retrain"):  # fmt: skip
        checkpoints.load(copy)


def test_feature_config_refuses_an_unknown_version():
    with pytest.raises(
        ValueError, match=r"^feature version 2 is not one this code computes \(1\)$"
    ):
        FeatureConfig(version=2)
    assert FeatureConfig().as_dict()["version"] == 1
