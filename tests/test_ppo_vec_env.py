"""The training VecEnv: SB3's VecEnv contract, time-outs, idle slots, seeding, PPO(seed)."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecCheckNan, VecNormalize

import riskenv
from baselines.ppo.vec_env import RobotSlotsVecEnv, SlotMonitor

P3, P5 = riskenv.scenarios.get("paper-3r2o"), riskenv.scenarios.get("paper-5r4o")


def toward_goals(venv, obs, speed=1.0):
    """Commands straight at each slot's goal: +x of its goal frame."""
    return np.tile(np.array([speed, 0.0], np.float32), (len(obs), 1))


def test_one_slot_per_robot_of_every_copy_and_scenario():
    venv = RobotSlotsVecEnv([P3, P5, P3])
    assert venv.num_envs == 3 + 5 + 3 and venv.n_copies == 3
    assert venv.slots[3] == (1, 0) and venv.slots[8] == (2, 0)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (11, 66) and obs.dtype == np.float32
    assert venv.action_space.shape == (2,) and venv.action_space.high[0] == 1.0
    assert venv.get_attr("scenario", [0, 3]) == [P3, P5]


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="non-empty list of Scenario"):
        RobotSlotsVecEnv([])
    with pytest.raises(ValueError, match="share one v_max"):
        RobotSlotsVecEnv([P3, P3.replace(v_max=2.0)])
    venv = RobotSlotsVecEnv([P3])
    venv.reset()
    with pytest.raises(ValueError, match=r"shape \(3, 2\), one per slot, got \(2, 2\)"):
        venv.step(np.zeros((2, 2), np.float32))
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()


def test_steps_keep_sb3s_contract_and_no_nan():
    """Shapes, dtypes and the box of every step; SB3's VecCheckNan raises on NaN/inf."""
    venv = VecCheckNan(RobotSlotsVecEnv([P3, P5.replace(max_steps=12)]), raise_exception=True)
    venv.seed(1)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, rewards, dones, infos = venv.step(rng.uniform(-1, 1, (8, 2)).astype(np.float32))
        assert obs.shape == (8, 66) and rewards.shape == (8,) and dones.shape == (8,)
        assert dones.dtype == bool and len(infos) == 8
        assert all(venv.observation_space.contains(o) for o in obs)
        for k in np.flatnonzero(dones):
            assert venv.observation_space.contains(infos[k]["terminal_observation"])
            assert isinstance(infos[k]["TimeLimit.truncated"], bool)


def test_a_time_out_is_truncated_with_its_terminal_observation_then_resets():
    venv = RobotSlotsVecEnv([P3.replace(max_steps=4)])
    venv.seed(5)
    obs = venv.reset()
    still = np.zeros((3, 2), np.float32)
    for _ in range(3):
        obs, _, dones, infos = venv.step(still)
        assert not dones.any()
    last = obs
    obs, _, dones, infos = venv.step(still)
    assert dones.all()
    for k, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True and info["is_success"] is False
        # at rest, only the belief moves: the goal part equals the previous step's
        np.testing.assert_array_equal(info["terminal_observation"][:4], last[k][:4])
    assert not np.array_equal(obs[:, :4], last[:, :4])  # the next episode's start


def test_an_arrived_robot_ends_its_slot_then_idles_until_its_copy_resets():
    venv = RobotSlotsVecEnv([P3])
    venv.seed(2)
    obs = venv.reset()
    first_done, idle_seen = None, False
    for _ in range(P3.max_steps):
        obs, rewards, dones, infos = venv.step(toward_goals(venv, obs, 0.5))
        for k in np.flatnonzero(dones):
            if infos[k].get("idle"):
                idle_seen = True
                assert rewards[k] == 0.0
                assert dones.all() or not obs[k].any()  # zeros until the copy resets
                assert infos[k]["TimeLimit.truncated"] is False
            elif first_done is None:
                first_done = k
                assert infos[k]["TimeLimit.truncated"] is False  # arrival: terminal
                assert infos[k]["distance_to_goal"] <= P3.goal_tolerance
        if first_done is not None and dones.all():
            break
    assert first_done is not None and idle_seen
    assert venv.envs[0].agents == list(venv.envs[0].possible_agents)  # the copy reset


def test_the_monitor_counts_robot_episodes_not_idle_steps():
    venv = SlotMonitor(RobotSlotsVecEnv([P3]))
    venv.seed(2)
    obs = venv.reset()
    episodes = []
    for _ in range(P3.max_steps):
        obs, _, _, infos = venv.step(toward_goals(venv, obs, 0.5))
        episodes += [info["episode"] for info in infos if "episode" in info]
        assert not any("episode" in info for info in infos if info.get("idle"))
        if len(episodes) == 3:
            break
    assert len(episodes) == 3
    assert all(1 <= e["l"] <= P3.max_steps for e in episodes)


def first_observations(venv, seed):
    venv.seed(seed)
    return venv.reset()


def test_every_copy_gets_its_own_seed_and_a_seed_replays_exactly():
    venv = RobotSlotsVecEnv([P3, P3])
    obs = first_observations(venv, 0)
    assert not np.array_equal(obs[:3], obs[3:])  # copies do not replay one episode
    np.testing.assert_array_equal(obs, first_observations(RobotSlotsVecEnv([P3, P3]), 0))
    assert not np.array_equal(obs, first_observations(RobotSlotsVecEnv([P3, P3]), 1))
    seeds = venv.seed(0)
    assert len(set(seeds)) == 2
    venv.reset()
    unseeded = venv.reset()  # a second reset continues each copy's own stream
    assert not np.array_equal(unseeded, obs)


def ppo_parameters(seed, normalize=False):
    torch.set_num_threads(1)
    venv = SlotMonitor(RobotSlotsVecEnv([P3.replace(max_steps=20)]))
    if normalize:
        venv = VecNormalize(venv, norm_reward=False)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=48, n_epochs=1, seed=seed,
                device="cpu", policy_kwargs={"net_arch": [16]})  # fmt: skip
    model.learn(96)
    return torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy()


def test_ppo_seed_makes_training_reproducible():
    first = ppo_parameters(3)
    np.testing.assert_array_equal(first, ppo_parameters(3))
    assert not np.array_equal(first, ppo_parameters(4))


def test_vec_normalize_wraps_the_slots():
    assert np.isfinite(ppo_parameters(0, normalize=True)).all()


class PerCopyReference:
    """The slots as the per-copy implementation computed them: one RiskNavEnv and one
    FeatureEncoder per copy, stepped one after the other."""

    def __init__(self, scenarios, seeds, shaping):
        from baselines.ppo.features import FeatureConfig, FeatureEncoder

        self.config, self.shaping = FeatureConfig(), shaping
        self.envs = [riskenv.RiskNavEnv(s) for s in scenarios]
        self.encoders = [FeatureEncoder(s, self.config) for s in scenarios]
        self.seeds = seeds

    def reset(self):
        return np.concatenate([self._reset(c, s) for c, s in enumerate(self.seeds)])

    def _reset(self, c, seed):
        observations, _ = self.envs[c].reset(seed=seed)
        self.encoders[c].reset()
        return np.stack(
            [self.encoders[c].encode(i, o) for i, o in enumerate(observations.values())]
        )

    def step(self, actions):
        from baselines.ppo.shaping import proximity_penalty

        obs, rewards, dones, start = [], [], [], 0
        for c, env in enumerate(self.envs):
            n, enc = env.scenario.n_robots, self.encoders[c]
            live = list(env.agents)
            acts = {a: enc.command(int(a[6:]), actions[start + int(a[6:])]) for a in live}
            o, r, te, tr, _ = env.step(acts)
            block = np.zeros((n, self.config.size), np.float32)
            rew, done = np.zeros(n, np.float32), np.ones(n, bool)
            for i, a in enumerate(env.possible_agents):
                if a not in r:
                    continue
                f = enc.encode(i, o[a])
                rew[i] = r[a]
                if self.shaping is not None:
                    rew[i] += proximity_penalty(f, self.config, self.shaping)
                done[i] = te[a] or tr[a]
                if not done[i]:
                    block[i] = f
            if not env.agents:
                block = self._reset(c, None)
            obs.append(block), rewards.append(rew), dones.append(done)
            start += n
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones)


def test_slots_equal_the_per_copy_implementation():
    """Features, rewards (with shaping) and dones of the batched slots, step by step,
    against one RiskNavEnv and one FeatureEncoder per copy (mixed 3- and 5-robot copies,
    arrivals and time-outs; one arena per space, so the physics is bit for bit)."""
    from baselines.ppo.shaping import Shaping

    scenarios = [P3.replace(max_steps=30), P5.replace(max_steps=45), P3.replace(max_steps=30)]
    venv = RobotSlotsVecEnv(scenarios, shaping=Shaping(), arenas_per_space=1)
    seeds = venv.seed(4)
    reference = PerCopyReference(scenarios, seeds, Shaping())
    np.testing.assert_allclose(venv.reset(), reference.reset(), rtol=0, atol=1e-9)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(100):
        actions = np.clip(np.array([0.8, 0.0]) + 0.6 * rng.standard_normal((11, 2)), -1, 1)
        obs, rewards, dones, _ = venv.step(actions.astype(np.float32))
        want_obs, want_rewards, want_dones = reference.step(actions.astype(np.float32))
        np.testing.assert_allclose(obs, want_obs, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rewards, want_rewards, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(dones, want_dones)
        ended += int(dones.sum())
    assert ended > 20
