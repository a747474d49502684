"""The env under TorchRL (the torchrl extra): flat infos, the wrapper's own spec check,
a rollout with the global state."""

import sys

import numpy as np
import pytest

import riskenv
from riskenv.marl import INFO_KEYS, FlatInfos, torchrl_env


def test_flat_infos_give_every_agent_the_same_numbers_at_reset_and_step():
    env = FlatInfos(riskenv.parallel_env("paper-3r2o"))
    _, infos = env.reset(seed=7)
    assert all(list(info) == list(INFO_KEYS) for info in infos.values())
    assert infos["robot_0"]["cost"] == 0.0 and infos["robot_0"]["distance_to_goal"] > 0
    _, rewards, _, _, infos = env.step({a: np.ones(2, np.float32) for a in env.agents})
    for agent, info in infos.items():
        assert list(info) == list(INFO_KEYS) and all(type(v) is float for v in info.values())
        terms = sum(v for k, v in info.items() if k.startswith("reward_"))
        assert terms == pytest.approx(rewards[agent])
    assert env.state().shape == env.unwrapped.state_space.shape  # the wrapper forwards state()


@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested using version")
def test_torchrl_checks_its_specs_and_rolls_out_with_the_state():
    pytest.importorskip("torchrl", reason="the TorchRL test needs the torchrl extra")
    from torchrl.envs.utils import check_env_specs

    env = torchrl_env("paper-3r2o", max_steps=20, seed=7, return_state=True)
    assert env.group_map == {"robot": ["robot_0", "robot_1", "robot_2"]}
    check_env_specs(env)
    rollout = env.rollout(50)
    assert rollout.batch_size[0] == 20  # truncated at max_steps
    assert rollout["robot", "observation"].shape == (20, 3, 18)
    assert rollout["next", "robot", "reward"].shape == (20, 3, 1)
    assert rollout["state"].shape == (20, 29) and bool(rollout["next", "truncated"][-1])


def test_torchrl_env_without_torchrl_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "torchrl", None)
    monkeypatch.setitem(sys.modules, "torchrl.envs", None)
    with pytest.raises(ImportError, match=r"pip install 'riskenv\[torchrl\]'"):
        torchrl_env()
