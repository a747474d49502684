"""The sensor model: its noise statistics, range, occlusion, misses and latency, the
observation's measured flags, bit-identical default episodes, and its errors."""

import hashlib
import math

import numpy as np
import pytest

import riskenv
from riskenv import riskenv_v0, riskenv_v1
from riskenv.scenarios import presets
from riskenv.scenarios.scenario import Scenario
from riskenv.scenarios.sensor import SensorConfig, range_bearing_covariance, sensor_config
from riskenv.sim.sensing import Sensor, occluded, range_bearing_measure

# sha256 of 40 steps of observations and states (seed 3, a seeded random policy),
# recorded on the code before the sensor model existed (commit 124bb3a)
RECORDED = {
    "paper-3r2o": "dbd67b383b121f21c60e7cc2ce3720266b53ea7d80e76c96ad30c8812dd4d8ce",
    "paper-5r2o": "5da5c556af5b3dcd3557ce4fb7b7b563c9930d1d9f28b3f0db1929fdb90c70ba",
    "paper-5r4o": "7832f15ae8e356b938b90ce6232c428c86d20d5ab84c6caf55884fb934d0d46c",
    "crossing": "0a7cf341821779747981ecabdb60f0de01dc0506bede88658fbb4aad88d1dcef",
    "random-8r6o": "06e6fcb02af17f223829308230be06a089e8a6f06e71eb7e7090a543d897b19b",
}


def digest(name, seed=3, steps=40):
    env = riskenv.parallel_env(name)
    obs, _ = env.reset(seed=seed)
    h = hashlib.sha256()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        for a in sorted(obs):
            h.update(obs[a].tobytes())
        h.update(env.state().tobytes())
        acts = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        if not env.agents:
            break
        obs, *_ = env.step(acts)
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_the_default_sensor_gives_the_recorded_episodes(name):
    assert presets.get(name).sensor == SensorConfig()
    assert digest(name) == RECORDED[name]


RB = SensorConfig(model="range_bearing", sigma_range=0.1, sigma_range_per_m=0.05,
                  sigma_bearing=0.05)  # fmt: skip


@pytest.mark.parametrize("distance", [0.5, 2.0, 6.0])
@pytest.mark.parametrize("bearing", [0.0, 0.7, 2.5, -1.9])
def test_range_bearing_noise_has_the_formula_covariance(distance, bearing):
    n = 100_000
    robot = np.array([[1.0, 2.0]])
    offset = distance * np.array([math.cos(bearing), math.sin(bearing)])
    noise = np.random.default_rng(int(distance * 10 + bearing * 100) % 997).standard_normal(
        (1, n, 2)
    )
    z = range_bearing_measure(robot, np.tile(robot + offset, (n, 1)), RB, noise)[0]
    expected = range_bearing_covariance(offset, 0.1, 0.05, 0.05)
    sigma_r, sigma_t = 0.1 + 0.05 * distance, distance * 0.05
    assert np.linalg.eigvalsh(expected) == pytest.approx(sorted([sigma_r**2, sigma_t**2]))
    empirical = np.cov(z.T)
    scale = max(sigma_r, sigma_t) ** 2
    np.testing.assert_allclose(empirical, expected, atol=0.03 * scale)
    np.testing.assert_allclose(z.mean(axis=0), robot[0] + offset, atol=4 * scale**0.5 / n**0.5
                               + distance * 0.05**2)  # fmt: skip


def test_gaussian_noise_has_covariance_sigma_squared_identity():
    sensor = Sensor(SensorConfig(), 0.25, 0.25, 0.35)
    rng = np.random.default_rng(4)
    sensor.reset(np.zeros((1, 2)), np.zeros((1, 2)), rng)
    draws = np.array([sensor.capture(np.zeros((1, 2)), np.array([[3.0, 1.0]]))[0][0, 0]
                      for _ in range(20_000)])  # fmt: skip
    np.testing.assert_allclose(np.cov(draws.T), 0.0625 * np.eye(2), atol=0.003)


def test_a_tangent_disc_does_not_occlude_and_one_just_inside_does():
    robots = np.array([[0.0, 0.0]])
    tangent = np.array([[4.0, 0.0], [2.0, 0.35]])  # obstacle 1 touches the line of sight
    inside = np.array([[4.0, 0.0], [2.0, 0.34]])
    assert occluded(robots, tangent, 0.25, 0.35).tolist() == [[False, False]]
    assert occluded(robots, inside, 0.25, 0.35).tolist() == [[True, False]]
    # another robot (radius 0.25) as the blocker: tangent at 0.25, inside at 0.249
    two = np.array([[0.0, 0.0], [2.0, 0.25]])
    assert occluded(two, np.array([[4.0, 0.0]]), 0.25, 0.35)[0].tolist() == [False]
    two[1, 1] = 0.249
    assert occluded(two, np.array([[4.0, 0.0]]), 0.25, 0.35)[0].tolist() == [True]
    # a disc beyond the target or behind the robot does not block
    far = np.array([[4.0, 0.0], [6.0, 0.0], [-2.0, 0.0]])
    assert occluded(robots, far, 0.25, 0.35)[0].tolist() == [False, True, False]


def test_max_range_and_misses():
    config = SensorConfig(max_range=4.0, p_miss=0.3)
    sensor = Sensor(config, 0.1, 0.25, 0.35)
    sensor.reset(np.zeros((1, 2)), np.array([[3.0, 0.0], [4.5, 0.0]]), np.random.default_rng(1))
    taken = np.array([sensor.capture(np.zeros((1, 2)), np.array([[3.0, 0.0], [4.5, 0.0]]))[1][0]
                      for _ in range(20_000)])  # fmt: skip
    assert not taken[:, 1].any()
    assert taken[:, 0].mean() == pytest.approx(0.7, abs=0.01)


def test_latency_delivers_the_position_of_l_steps_ago():
    sc = presets.get("paper-3r2o").replace(sigma_meas=0.0, sensor={"latency_steps": 2})
    env = riskenv.parallel_env(sc)
    obs, _ = env.reset(seed=5)
    layout = env.observation_layout
    seen = [layout.decode(obs["robot_0"])]
    for _ in range(6):
        obs, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        seen.append(layout.decode(obs["robot_0"]))
    truth = env.recorder.trajectory()["obstacles"]
    assert not seen[0].measured.any() and not seen[1].measured.any()
    for t in range(2, 7):
        assert seen[t].measured.all()
        np.testing.assert_allclose(seen[t].obstacle_measurements, truth[t - 2], atol=1e-5)
    assert not np.allclose(truth[6], truth[4])  # the obstacles did move


def test_flags_change_the_layout_and_the_version():
    env = riskenv.parallel_env("paper-5r4o-lidar")
    assert env.metadata["name"] == "riskenv_v1"
    assert env.observation_layout.size == 6 + 2 * 4 + 4 * 4 + 4
    obs, _ = env.reset(seed=1)
    flags = obs["robot_0"][-4:]
    assert set(flags.tolist()) <= {0.0, 1.0} and not flags.any()  # latency 1: none at t = 0
    assert riskenv.parallel_env("paper-5r4o-rb").metadata["name"] == "riskenv_v0"
    assert riskenv_v1.parallel_env("paper-5r4o-rb").observation_layout.size == 30
    with pytest.raises(ValueError, match=r"riskenv_v0 measures every obstacle .* use riskenv"):
        riskenv_v0.parallel_env("paper-5r4o-lidar")


def test_overrides_name_the_sensor_and_the_presets_hold_theirs():
    env = riskenv.parallel_env("paper-5r4o", sensor={"model": "range_bearing", "p_miss": 0.1})
    assert env.scenario.name == 'paper-5r4o[sensor={model="range_bearing",p_miss=0.1}]'
    lidar = presets.get("paper-5r4o-lidar").sensor
    assert (lidar.model, lidar.max_range, lidar.occlusion, lidar.p_miss, lidar.latency_steps) == (
        "range_bearing", 4.0, True, 0.1, 1,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ({"sigma_range": -0.1}, "sensor sigma_range must be a number in [0, 1000], got -0.1"),
        ({"sigma_bearing": -1}, "sensor sigma_bearing must be a number in [0, 1000], got -1"),
        ({"sigma_range_per_m": float("nan")}, "sensor sigma_range_per_m must be a number"),
        ({"max_range": -4.0}, "sensor max_range must be a number > 0 (or inf), got -4.0"),
        ({"max_range": 0}, "sensor max_range must be a number > 0 (or inf), got 0"),
        ({"p_miss": 1.0}, "sensor p_miss must be a number in [0, 1), got 1.0"),
        ({"p_miss": -0.1}, "sensor p_miss must be a number in [0, 1), got -0.1"),
        ({"latency_steps": -1}, "sensor latency_steps must be an integer >= 0, got -1"),
        ({"latency_steps": 1.5}, "sensor latency_steps must be an integer >= 0, got 1.5"),
        (
            {"model": "sonar"},
            "sensor model must be one of ('gaussian', 'range_bearing'), got 'sonar'",
        ),
        ({"occlusion": 1}, "sensor occlusion must be true or false, got 1"),
        ({"range": 3.0}, "sensor: unknown key(s) 'range'; keys are: latency_steps, max_range"),
    ],
)
def test_bad_sensor_input_is_named(value, message):
    with pytest.raises(ValueError) as err:
        sensor_config(value)
    assert message in str(err.value)
    with pytest.raises(ValueError) as err:
        Scenario(sensor=value)
    assert message in str(err.value)


def test_latency_must_be_below_max_steps():
    with pytest.raises(ValueError, match="sensor latency_steps must be below max_steps 20, got 20"):
        Scenario(max_steps=20, sensor={"latency_steps": 20})
    assert Scenario(max_steps=20, sensor={"latency_steps": 19}).sensor.latency_steps == 19
    with pytest.raises(ValueError, match="sensor must be a SensorConfig or a mapping"):
        Scenario(sensor="lidar")


def test_a_sweep_file_sets_the_sensor_and_names_a_bad_key():
    from riskenv.sweep import SweepError, parse

    text = """seeds = [1]
[[policy]]
name = "mpc"
[[scenario]]
name = "paper-5r4o"
overrides = {sensor = {model = "range_bearing", max_range = 4.0, latency_steps = 1}}
"""
    grid = parse(text, "s.toml")
    sensor = grid.scenarios[0].sensor
    assert (sensor.model, sensor.max_range, sensor.latency_steps) == ("range_bearing", 4.0, 1)
    with pytest.raises(SweepError, match=r"s.toml:6: .*sensor: unknown key\(s\) 'rnage'"):
        parse(text.replace("max_range", "rnage"), "s.toml")


def test_the_default_sensor_gives_the_recorded_mpc_actions():
    # sha256 of 25 cycles of mpc's actions (α 0.95, paper-5r4o, seed 3), recorded on
    # the code before the sensor model existed (commit 124bb3a), whose belief knew no
    # contacts (contacts="ignore", the default before 2026-12-25)
    from riskenv.envs import registry

    env = riskenv.parallel_env("paper-5r4o")
    policy = registry.make("mpc", alpha=0.95, belief={"contacts": "ignore"})
    obs, _ = env.reset(seed=3)
    policy.reset(env, 3)
    h = hashlib.sha256()
    for _ in range(25):
        actions = policy.act(obs)
        for a in sorted(actions):
            h.update(np.asarray(actions[a]).tobytes())
        obs, *_ = env.step(actions)
    assert h.hexdigest() == "a3663bb0aff484f2326fd6692b035993ce276e4127c576644604d86bb23561ec"
