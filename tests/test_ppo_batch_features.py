"""Batched features and beliefs equal FeatureEncoder and controllers.belief robot by robot."""

import numpy as np
import pytest

import riskenv
from baselines.ppo.batch_features import BatchFeatureEncoder, proximity_penalties
from baselines.ppo.features import FeatureConfig, FeatureEncoder
from baselines.ppo.shaping import Shaping, proximity_penalty
from controllers.belief import BeliefConfig, ObstacleBelief

P3, P5 = riskenv.scenarios.get("paper-3r2o"), riskenv.scenarios.get("paper-5r4o")
MIXED = [P3, P5, P3.replace(n_obstacles=0), P5]


def unpad(obs, layout, scenario):
    """A padded observation row in the scenario's own layout (as parallel_env gives it)."""
    m, n = scenario.n_obstacles, scenario.n_robots
    big_m = layout.n_obstacles
    head = obs[: 6 + 2 * m]
    others = obs[6 + 2 * big_m : 6 + 2 * big_m + 4 * (n - 1)]
    return np.concatenate([head, others])


def run(config, steps=40, seed=3):
    """Batched features vs one FeatureEncoder per copy over a random-action rollout."""
    venv = riskenv.VectorRiskNavEnv([s.replace(max_steps=25) for s in MIXED])
    batch = BatchFeatureEncoder(venv.scenarios, config)
    singles = [FeatureEncoder(s, config) for s in venv.scenarios]
    obs, _ = venv.reset(seed=seed)
    batch.reset(np.arange(len(MIXED)))
    live = venv.robot_mask.copy()
    rng = np.random.default_rng(seed)
    worst, compared = 0.0, 0
    for _ in range(steps):
        got = batch.encode(obs, live)
        for c, sc in enumerate(venv.scenarios):
            for i in np.flatnonzero(live[c]):
                want = singles[c].encode(i, unpad(obs[c, i], venv.padded.layout, sc))
                worst = max(worst, float(np.abs(got[c, i] - want).max()))
                compared += 1
        actions = rng.uniform(-1, 1, (len(MIXED), venv.n_robots, 2))
        world = batch.commands(actions)
        for c in range(len(MIXED)):
            for i in np.flatnonzero(live[c]):
                np.testing.assert_array_equal(world[c, i], singles[c].command(i, actions[c, i]))
        obs, _, _, _, info = venv.step(world)
        live = info["live"].copy()
        for c in np.flatnonzero(info["_final_obs"]):  # compare on the terminal obs next
            singles[c].reset()
            batch.reset(np.array([c]))
            live[c] = venv.robot_mask[c]
    return worst, compared


@pytest.mark.parametrize(
    "config",
    [FeatureConfig(), FeatureConfig(nearest_obstacles=5, nearest_robots=6),
     FeatureConfig(nearest_obstacles=1, nearest_robots=0, belief=BeliefConfig(contacts="ignore"))],
)  # fmt: skip
def test_batched_features_equal_the_feature_encoder(config):
    worst, compared = run(config)
    assert compared > 300
    assert worst <= 1e-9


def test_batched_belief_equals_each_robots_obstacle_belief():
    """The reflecting belief (with manoeuvre redo) of every robot against its own."""
    for config in (BeliefConfig(contacts="ignore"), BeliefConfig(model="cv", position_noise=0.02)):
        encoder = BatchFeatureEncoder([P5, P3], FeatureConfig(belief=config))
        rng = np.random.default_rng(1)
        singles = [[ObstacleBelief.from_scenario(s, config) for _ in range(s.n_robots)]
                   for s in (P5, P3)]  # fmt: skip
        truth = rng.uniform(1, 9, (4, 2))
        for step in range(30):
            truth += 0.3 * rng.standard_normal((4, 2)) * (step % 7 == 0)  # a jolt sometimes
            z = truth[None, None] + 0.25 * rng.standard_normal((2, 5, 4, 2))
            z[1, 3:] = 0.0
            z[1, :, 2:] = 0.0
            encoder.belief.update(z.astype(np.float32), encoder._robot_mask)
            for c, sc in enumerate((P5, P3)):
                for i, belief in enumerate(singles[c]):
                    belief.update(z[c, i, : sc.n_obstacles].astype(np.float32))
                    got = encoder.belief.mean[c, i, : sc.n_obstacles]
                    np.testing.assert_allclose(got, belief.state, rtol=0, atol=1e-12)
                    cov = encoder.belief.cov[c, i, : sc.n_obstacles]
                    np.testing.assert_allclose(cov, belief.state_covariance, rtol=0, atol=1e-12)


def test_batched_proximity_penalty_equals_the_reference():
    config, shaping = FeatureConfig(), Shaping(weight=3.0)
    rng = np.random.default_rng(0)
    rows = rng.uniform(-0.5, 1.5, (50, config.size)).astype(np.float32)
    want = [proximity_penalty(r, config, shaping) for r in rows]
    np.testing.assert_allclose(proximity_penalties(rows, config, shaping), want, atol=1e-12)
    assert np.all(proximity_penalties(rows, config, Shaping(weight=0.0)) == 0.0)


def test_mixed_v_max_is_refused():
    with pytest.raises(ValueError, match=r"share one v_max, got \[1.0, 2.0\]"):
        BatchFeatureEncoder([P3, P3.replace(v_max=2.0)])
