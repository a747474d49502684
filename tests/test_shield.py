"""The shield (controllers/shield.py): the MPC's hard check around any policy's commands."""

import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import fixed_env

from controllers.safety import SafetyConfig, TeamCheck
from controllers.shield import CommandShield, Shield, ShieldedPolicy
from riskenv import RiskNavEnv, scenarios
from riskenv.envs import registry

PYPROJECT = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
POLICIES = PYPROJECT["project"]["entry-points"]["riskenv.policies"]
"""Every registered policy, as this checkout declares it (the installed entry points may
be another checkout's)."""
RANDOM = POLICIES["random"]


class Recorder:
    """A policy that remembers the commands it gave (to compare with what comes out)."""

    def __init__(self, policy):
        self.policy, self.given = policy, []

    def reset(self, env, seed=None):
        self.policy.reset(env, seed)

    def act(self, observations):
        commands = self.policy.act(observations)
        self.given.append(dict(commands))
        return commands


def run(policy, scenario, seed=3):
    env = RiskNavEnv(scenario)
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    out = []
    while env.agents:
        actions = policy.act({a: obs[a] for a in env.agents})
        out.append(actions)
        obs, *_ = env.step(actions)
    return env.episode_metrics(), out


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_the_shield_wraps_every_registered_policy_and_keeps_every_command_that_passes(name):
    scenario = scenarios.overridden(scenarios.get("paper-3r2o"), {"max_steps": 40})
    inner = Recorder(registry.make(POLICIES[name]))
    shielded = Shield(inner)
    _, applied = run(shielded, scenario)
    events = {(cycle, robot) for cycle, robot, _ in shielded.shield.events}
    for cycle, (given, out) in enumerate(zip(inner.given, applied, strict=True)):
        for agent, command in given.items():
            robot = int(agent.rsplit("_", 1)[1])
            if (cycle, robot) not in events:
                assert out[agent] is command  # passed: the very same object
            else:
                assert not np.array_equal(out[agent], command)
    stats = shielded.statistics()
    assert stats["shield_interventions"] == len(events)
    assert sum(stats["shield_resolutions"].values()) == len(events)


def test_a_command_that_passes_is_unchanged_and_one_that_fails_is_replaced_by_a_safe_one():
    env = fixed_env([(2.0, 5.0), (2.65, 5.0)], [(8.0, 5.0), (8.0, 2.0)])
    obs, _ = env.reset(seed=0)
    shield = CommandShield()
    shield.reset(env)
    away = np.array([-1.0, 0.0], np.float32)  # robot 0 backs off: passes
    toward = np.array([1.0, 0.0], np.float32)  # into robot 1 (0.65 m apart): fails
    out = shield.filter(obs, {"robot_0": away, "robot_1": np.zeros(2, np.float32)})
    assert out["robot_0"] is away and shield.events == []
    out = shield.filter(obs, {"robot_0": toward, "robot_1": np.zeros(2, np.float32)})
    assert shield.events == [(1, 0, "scaled")]
    # an independent check from the same start: robot 1 stops, robot 0's step keeps 0.53 m
    check = TeamCheck(
        np.array([(2.0, 5.0), (2.65, 5.0)]), np.zeros((2, 2)), dt=0.2, substeps=8,
        distance=0.53, lower=np.full(2, 0.27), upper=np.full(2, 9.73),
    )  # fmt: skip
    assert not check.safe(0, toward) and check.safe(0, out["robot_0"])
    assert np.allclose(out["robot_0"], 0.5 * toward)  # 0.75 fails (0.50 m), 0.5 passes


def test_the_shield_removes_robot_and_wall_contacts_of_random_commands():
    scenario = scenarios.overridden(scenarios.get("circle-8"), {"max_steps": 150})
    bare, _ = run(registry.make(RANDOM), scenario, seed=5)
    shielded, _ = run(ShieldedPolicy(RANDOM), scenario, seed=5)
    assert bare.collisions_robot + bare.collisions_wall > 0
    assert shielded.collisions_robot == 0 and shielded.collisions_wall == 0


def test_ppo_takes_shield_true_and_reports_its_interventions():
    scenario = scenarios.overridden(scenarios.get("circle-8"), {"max_steps": 60})
    from baselines.ppo import checkpoint as checkpoints

    specialist = str(checkpoints.shipped().parent / "specialist")
    policy = registry.make("ppo", checkpoint=specialist, shield=True)
    metrics, _ = run(policy, scenario)
    stats = policy.statistics()
    assert metrics.collisions_robot == 0 and metrics.collisions_wall == 0
    assert stats["shield_interventions"] > 0  # the 3-robot specialist drives into others
    assert stats["safety_interventions"] == stats["shield_interventions"]
    assert len(stats["solve_times_s"]) > 0
    with pytest.raises(ValueError, match=r"^shield must be True or False, got 'yes'$"):
        registry.make("ppo", shield="yes")


def test_a_disabled_shield_passes_everything_and_bad_arguments_are_refused():
    scenario = scenarios.overridden(scenarios.get("circle-8"), {"max_steps": 30})
    off = ShieldedPolicy(RANDOM, safety={"enabled": False})
    run(off, scenario)
    assert off.statistics()["shield_interventions"] == 0
    with pytest.raises(ValueError, match=r"^shield safety: unknown field\(s\) 'margin'"):
        ShieldedPolicy(RANDOM, safety={"margin": 1})
    with pytest.raises(ValueError, match=r"^unknown policy 'nope'"):
        ShieldedPolicy("nope")
    with pytest.raises(ValueError, match=r"^Shield wraps a policy, got 3 without reset or act$"):
        Shield(3)
    with pytest.raises(ValueError, match=r"^shield config must be a SafetyConfig, got 1$"):
        CommandShield(1)
    with pytest.raises(RuntimeError, match=r"^call reset\(env\) before filter\(\)$"):
        CommandShield().filter({"robot_0": np.zeros(8)}, {"robot_0": np.zeros(2)})


def test_alpha_reaches_only_a_policy_that_takes_it():
    assert ShieldedPolicy("mpc", alpha=0.9).policy.config.alpha == 0.9
    ShieldedPolicy("rvo", alpha=0.9)  # ORCA takes no alpha: dropped, not an error
    assert SafetyConfig() == ShieldedPolicy("rvo").shield.config


def test_a_shielded_policy_gets_alpha_rows_only_if_the_shielded_one_takes_alpha():
    from riskenv import evaluate

    spec = "controllers.shield:ShieldedPolicy"
    short = {"max_steps": 5}
    rvo = evaluate.run([spec], alphas=[0.9, 0.95], options={"policy": "rvo"}, overrides=short)
    assert [row["alpha"] for row in rvo.rows] == [None]  # ORCA has no α: one row
    mpc = evaluate.run([spec], alphas=[0.9, 0.95], options={"policy": "mpc"}, overrides=short)
    assert [row["alpha"] for row in mpc.rows] == [0.9, 0.95]
    assert not registry.accepts(spec, "alpha", {"policy": "rvo"})
    assert registry.accepts(spec, "alpha")  # without its options: it forwards any keyword
