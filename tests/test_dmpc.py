"""The deterministic MPC: one MPC implementation, blind to uncertainty."""

import numpy as np
import pytest

import riskenv
from baselines.dmpc import DeterministicMPC
from controllers import MPCConfig, ObstacleBelief, RiskBoundedMPC
from riskenv.envs import registry


def actions_of(env, policy, seed, steps):
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    out = []
    while env.agents and len(out) < steps:
        act = policy.act(obs)
        out.append(act)
        obs, *_ = env.step(act)
    return out


def test_it_is_registered_without_alpha():
    assert registry.known()["dmpc"] == "baselines.dmpc:DeterministicMPC"
    assert not registry.accepts("dmpc", "alpha")
    with pytest.raises(ValueError, match=r"does not take option\(s\) 'alpha'"):
        registry.make("dmpc", alpha=0.9)
    with pytest.raises(ValueError, match=r"inflation='risk' \(use RiskBoundedMPC"):
        DeterministicMPC(MPCConfig())
    assert DeterministicMPC(horizon=6).config.inflation == "mean"


def test_with_zero_covariance_it_acts_exactly_like_the_risk_bounded_mpc(monkeypatch):
    predict = ObstacleBelief.predict

    def certain(self, horizon):  # the belief's means, with zero covariance
        means, covs = predict(self, horizon)
        return means, np.zeros_like(covs)

    monkeypatch.setattr(ObstacleBelief, "predict", certain)
    env = riskenv.parallel_env("paper-3r2o")
    risk = actions_of(env, RiskBoundedMPC(alpha=0.99), seed=7, steps=25)
    blind = actions_of(env, DeterministicMPC(), seed=7, steps=25)
    assert len(risk) == len(blind) == 25
    for a, b in zip(risk, blind, strict=True):
        assert a.keys() == b.keys()
        for agent in a:
            np.testing.assert_array_equal(a[agent], b[agent])


def test_with_noise_the_risk_bounded_mpc_keeps_at_least_as_much_clearance():
    clearance = {}
    for name, make in (("mpc", lambda: RiskBoundedMPC(alpha=0.95)), ("dmpc", DeterministicMPC)):
        runs = []
        for seed in range(7, 17):
            env = riskenv.parallel_env("paper-3r2o")
            actions_of(env, make(), seed, steps=10**6)
            runs.append(env.episode_metrics().min_d_ro_m)
        clearance[name] = float(np.mean(runs))
    assert clearance["mpc"] >= clearance["dmpc"]


def test_with_noise_the_two_differ():
    env = riskenv.parallel_env("paper-3r2o")
    risk = actions_of(env, RiskBoundedMPC(alpha=0.99), seed=7, steps=25)
    blind = actions_of(env, DeterministicMPC(), seed=7, steps=25)
    assert any(
        not np.array_equal(a[k], b[k])
        for a, b in zip(risk, blind, strict=True)
        for k in a
        if k in b
    )


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"horizon": -1}, r"MPC horizon must be an integer >= 1, got -1"),
        ({"max_iterations": 0}, r"MPC max_iterations must be an integer >= 1, got 0"),
        ({"inflation": "risk"}, r"unknown DeterministicMPC option\(s\) 'inflation'"),
    ],
)
def test_bad_configuration_is_named(options, message):
    with pytest.raises(ValueError, match=message):
        DeterministicMPC(**options)
