"""PettingZoo's own conformance tests, on every preset, with their warnings as errors."""

import warnings
from contextlib import contextmanager

import numpy as np
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    state_test,
)

import riskenv
from riskenv import riskenv_v0


@contextmanager
def warnings_as_errors():
    """Fail on any warning but ours for the probe option PettingZoo passes to reset()."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings(
            "ignore", message=r".*reset\(\) ignores unknown options \['options'\]"
        )
        yield


def test_parallel_api(preset):
    with warnings_as_errors():
        parallel_api_test(riskenv.parallel_env(preset), num_cycles=1000)


def test_parallel_seed(preset):
    with warnings_as_errors():
        parallel_seed_test(lambda: riskenv.parallel_env(preset), num_cycles=50)


def test_aec_api(preset):
    with warnings_as_errors():
        api_test(riskenv.env(preset), num_cycles=400)


def test_aec_render(preset):
    with warnings_as_errors():
        render_test(lambda render_mode=None: riskenv.env(preset, render_mode=render_mode))


def test_max_cycles():
    with warnings_as_errors():
        max_cycles_test(riskenv)


def test_metadata():
    env = riskenv.parallel_env()
    assert env.metadata["name"] == "riskenv_v0"
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    assert env.metadata["render_fps"] == 5  # 1 / Δt
    assert env.metadata["is_parallelizable"] is True


def test_state(preset):
    """PettingZoo's state_test (AEC and parallel), and state() in state_space every step."""
    with warnings_as_errors():
        state_test(riskenv.env(preset), riskenv.parallel_env(preset), num_cycles=50)
    env = riskenv.parallel_env(preset)
    env.reset(seed=3)
    n, m = env.scenario.n_robots, env.scenario.n_obstacles
    assert env.state_space.shape == (7 * n + 4 * m,)
    while env.agents:
        state = env.state()
        assert env.state_space.contains(state)
        robots = state[: 7 * n].reshape(n, 7)
        np.testing.assert_allclose(robots[:, :2], env.simulation.positions, atol=1e-5)
        np.testing.assert_allclose(robots[:, 4:6], env.simulation.goals, atol=1e-5)
        truth = env.simulation.world.obstacle_positions()
        np.testing.assert_allclose(state[7 * n :].reshape(m, 4)[:, :2], truth, atol=1e-5)
        env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.state()[6 : 7 * n : 7].tolist() == (~env.simulation.active).tolist()


def test_state_needs_a_reset():
    import pytest

    with pytest.raises(RuntimeError, match=r"call reset\(\) before state\(\)"):
        riskenv.parallel_env().state()


def test_the_versioned_module_is_named_as_the_metadata():
    env = riskenv_v0.parallel_env("paper-5r2o")
    assert env.metadata["name"] == "riskenv_v0" == riskenv_v0.__name__.rsplit(".", 1)[1]
    assert env.scenario.name == "paper-5r2o"
    assert riskenv_v0.env().metadata["name"] == "riskenv_v0"
