"""The policy protocol and the registry (entry points and module:Class paths)."""

import numpy as np
import pytest

import riskenv
from riskenv.envs import registry
from riskenv.policy import Policy, RandomPolicy, overlays, statistics


class Still:
    """A minimal third-party policy: every robot stands still."""

    def __init__(self, speed: float = 0.0) -> None:
        self.speed = speed

    def reset(self, env, seed=None):
        self.calls = 0

    def act(self, observations):
        self.calls += 1
        return {a: np.full(2, self.speed, dtype=np.float32) for a in observations}

    def statistics(self):
        return {"calls": self.calls}


def test_random_is_registered_by_entry_point():
    assert registry.known()["random"] == "riskenv.envs.policy:RandomPolicy"
    assert registry.load("random") is RandomPolicy


def test_a_module_path_loads_any_class():
    policy = registry.make("test_policy:Still", speed=0.5)
    assert isinstance(policy, Still) and policy.speed == 0.5
    assert isinstance(policy, Policy)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("mpcc", r"unknown policy 'mpcc'; known policies: .*random.*package.module:ClassName"),
        ("no_such_module:Policy", r"cannot import module 'no_such_module' for policy"),
        ("test_policy:Missing", r"module 'test_policy' has no 'Missing'"),
        ("test_policy:", r"must look like 'package.module:ClassName'"),
        ("", r"a policy is a registered name"),
    ],
)
def test_bad_policy_names_are_reported(spec, message):
    with pytest.raises(ValueError, match=message):
        registry.load(spec)


def test_unknown_options_name_the_accepted_ones():
    with pytest.raises(ValueError, match=r"does not take option\(s\) 'alpha'; it takes: speed"):
        registry.make("test_policy:Still", alpha=0.9)
    assert registry.accepts("test_policy:Still", "speed")
    assert not registry.accepts("random", "alpha")


def test_random_policy_is_seeded_and_inside_the_box():
    env = riskenv.parallel_env("paper-3r2o")
    obs, _ = env.reset(seed=0)
    first, second = RandomPolicy(), RandomPolicy()
    first.reset(env, seed=3)
    second.reset(env, seed=3)
    a, b = first.act(obs), second.act(obs)
    assert a.keys() == set(env.agents)
    for agent in a:
        np.testing.assert_array_equal(a[agent], b[agent])
        assert env.action_space(agent).contains(a[agent])


def test_optional_extras_default_to_empty():
    assert statistics(RandomPolicy()) == {} and overlays(RandomPolicy()) == ()
    still = Still()
    still.reset(None)
    still.act({"robot_0": None})
    assert statistics(still) == {"calls": 1}
