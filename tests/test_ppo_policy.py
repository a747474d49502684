"""PPOPolicy: the shipped checkpoint acts well-formed and reproducibly; bad paths are named."""

import json
import re
import shutil
import subprocess
import sys
from dataclasses import asdict

import numpy as np
import pytest

import riskenv
from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.policy import PPOPolicy
from baselines.ppo.training import TrainConfig
from riskenv import evaluate
from riskenv.envs import registry

SHIPPED = checkpoints.shipped()
SPECIALIST = SHIPPED.parent / "specialist"  # the paper-3r2o network shipped before


@pytest.fixture(scope="module")
def shipped_policy():
    return PPOPolicy()


def actions_of(policy, scenario, seed, steps=25):
    env = riskenv.parallel_env(scenario)
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    taken = []
    for _ in range(steps):
        actions = policy.act(obs)
        taken.append(np.stack([actions[a] for a in sorted(actions)]))
        obs, *_ = env.step(actions)
    return np.stack(taken), env


def test_the_package_ships_a_checkpoint_with_how_it_was_trained():
    meta = json.loads((SHIPPED / checkpoints.META).read_text())
    training = meta["training"]
    assert training["command"].startswith("python -m baselines.ppo train")
    assert "--seed" in training["command"] and training["config"]["seed"] >= 0
    assert {"torch", "stable-baselines3", "numpy", "pymunk"} <= set(training["versions"])
    assert (SHIPPED / checkpoints.CURVE).is_file() and (SHIPPED / "curve.png").is_file()


def test_every_stage_of_the_shipped_checkpoint_names_its_training_command():
    # PPO stages fine-tuned (--init) from the stage before, down to the mpc cloning
    training = json.loads((SHIPPED / checkpoints.META).read_text())["training"]
    stages = []
    while training.get("init") is not None:
        stages.append(training["stage"])
        assert training["command"].startswith("python -m baselines.ppo train --init ")
        assert "--seed" in training["command"] and training["timesteps"] > 0
        assert f"--init {training['config']['init']}" in training["command"]
        training = training["init"]
    assert training["stage"] == 0 and training["timesteps"] == 0  # no PPO steps in it
    assert training["command"].startswith("python -m baselines.ppo imitate ")
    assert stages == list(range(len(stages), 0, -1))
    curve = checkpoints.read_curve(SHIPPED / checkpoints.CURVE)
    assert {p["stage"] for p in curve} == set(stages)  # the curve covers every PPO stage


def _restricted(full: dict, keys: dict) -> dict:
    """``full`` with only the keys of ``keys``, recursively."""
    return {k: _restricted(full[k], v) if isinstance(v, dict) else full[k] for k, v in keys.items()}


def test_the_training_defaults_are_the_specialist_first_stage_but_for_its_seed():
    training = json.loads((SPECIALIST / checkpoints.META).read_text())["training"]
    while training.get("init") is not None:
        training = training["init"]
    first = training["config"]
    defaults = json.loads(json.dumps(asdict(TrainConfig(seed=first["seed"]))))
    # stage 0 was trained before --init, the extractors (its was SB3's flat one) and
    # model selection over several scenes (validate) and the curriculum existed
    new = {"init", "extractor", "width", "validate", "curriculum"}
    assert set(defaults) - set(first) <= new
    assert defaults["extractor"] == "flat" and defaults["curriculum"] is None
    # settings added since (the belief's model and manoeuvre noise) are absent from it
    assert first == _restricted(defaults, first)
    assert defaults["init"] is None


def test_ppo_is_registered_and_defaults_to_the_shipped_checkpoint(shipped_policy):
    assert registry.known()["ppo"] == "baselines.ppo.policy:PPOPolicy"
    assert shipped_policy.checkpoint.path == SHIPPED
    assert registry.accepts("ppo", "checkpoint") and not registry.accepts("ppo", "alpha")


@pytest.mark.parametrize("scenario", ["paper-3r2o", "paper-5r4o", "circle-8"])
def test_shipped_actions_have_the_right_shape_and_lie_in_the_box(shipped_policy, scenario):
    taken, env = actions_of(shipped_policy, scenario, seed=7)
    box = env.action_space("robot_0")
    assert taken.shape[1:] == (env.scenario.n_robots, 2) and taken.dtype == np.float32
    assert np.all(taken >= box.low) and np.all(taken <= box.high)
    assert np.abs(taken).max() > 0.1  # it drives


def test_the_same_seed_gives_the_same_actions(shipped_policy):
    first, _ = actions_of(shipped_policy, "paper-3r2o", seed=11)
    np.testing.assert_array_equal(first, actions_of(PPOPolicy(), "paper-3r2o", seed=11)[0])


def test_sampled_actions_follow_the_reset_seed():
    policy = PPOPolicy(deterministic=False)
    first, _ = actions_of(policy, "paper-3r2o", seed=3, steps=5)
    np.testing.assert_array_equal(first, actions_of(policy, "paper-3r2o", seed=3, steps=5)[0])
    assert not np.array_equal(first, actions_of(policy, "paper-3r2o", seed=4, steps=5)[0])


def test_statistics_report_the_time_per_robot_and_step(shipped_policy):
    actions_of(shipped_policy, "paper-3r2o", seed=7, steps=4)
    times = shipped_policy.statistics()["solve_times_s"]
    assert len(times) == 4 and all(0 < t < 1 for t in times)


def test_a_checkpoint_for_another_speed_is_refused(shipped_policy):
    env = riskenv.parallel_env("paper-3r2o", v_max=2.0)
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=re.escape("trained for v_max 1.0 m/s, the scenario has v_max 2.0")
    ):
        shipped_policy.reset(env, 0)


def test_act_before_reset_is_refused():
    with pytest.raises(RuntimeError, match=r"call reset\(env, seed\) before act"):
        PPOPolicy().act({"robot_0": np.zeros(3)})


def test_bad_options_are_named(tmp_path):
    with pytest.raises(ValueError, match="deterministic must be True or False, got 'yes'"):
        PPOPolicy(deterministic="yes")


# ------------------------------------------------------------- bad checkpoints


def copy_of_shipped(tmp_path):
    return shutil.copytree(SHIPPED, tmp_path / "ckpt")


def test_a_missing_checkpoint_names_the_path(tmp_path):
    missing = tmp_path / "nowhere"
    with pytest.raises(ValueError, match=re.escape(f"PPO checkpoint '{missing}' does not exist")):
        PPOPolicy(checkpoint=missing)


def test_a_directory_without_a_model_names_what_is_missing(tmp_path):
    with pytest.raises(ValueError, match=re.escape(f"'{tmp_path}' has no model.zip")):
        PPOPolicy(checkpoint=tmp_path)


def test_a_corrupt_model_names_the_path(tmp_path):
    ckpt = copy_of_shipped(tmp_path)
    (ckpt / checkpoints.MODEL).write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match=re.escape(f"PPO checkpoint '{ckpt}' cannot be loaded")):
        PPOPolicy(checkpoint=ckpt / checkpoints.MODEL)  # the model.zip path works too


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda meta: "{not json", "JSONDecodeError"),
        (lambda meta: json.dumps({**meta, "format": "other/9"}), "format 'other/9'"),
        (lambda meta: json.dumps({k: v for k, v in meta.items() if k != "v_max"}), "v_max"),
        (
            lambda meta: json.dumps(
                {**meta, "features": {**meta["features"], "nearest_robots": 1}}
            ),
            "the model takes observations of shape",
        ),
    ],
)
def test_a_corrupt_or_mismatched_checkpoint_json_names_the_path(tmp_path, edit, message):
    ckpt = copy_of_shipped(tmp_path)
    meta = json.loads((ckpt / checkpoints.META).read_text())
    (ckpt / checkpoints.META).write_text(edit(meta))
    with pytest.raises(ValueError, match=re.escape(f"PPO checkpoint '{ckpt}'")) as err:
        PPOPolicy(checkpoint=ckpt)
    assert message in str(err.value)


def test_the_harness_cli_names_a_missing_checkpoint(tmp_path, capsys):
    missing = tmp_path / "gone"
    with pytest.raises(SystemExit) as exited:
        evaluate.main(["--policy", "ppo", "--checkpoint", str(missing)])
    assert exited.value.code == 2
    assert f"PPO checkpoint '{missing}' does not exist" in capsys.readouterr().err


def test_a_checkpoint_no_policy_takes_is_refused(capsys):
    with pytest.raises(SystemExit):
        evaluate.main(["--policy", "mpc", "rvo", "--checkpoint", "x"])
    assert "none of the policies mpc, rvo takes option 'checkpoint'" in capsys.readouterr().err


def test_the_harness_runs_ppo_beside_a_policy_without_a_checkpoint(tmp_path):
    results = evaluate.run(["ppo", "rvo"], options={"checkpoint": str(SHIPPED)},
                           overrides={"max_steps": 5})  # fmt: skip
    assert [row["policy"] for row in results.rows] == [f'ppo[checkpoint="{SHIPPED}"]', "rvo"]
    assert not any(r.error for r in results.episodes)


BLOCK_TORCH = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in ("torch", "stable_baselines3"):
            raise ModuleNotFoundError(f"No module named {name!r}")
sys.meta_path.insert(0, Block())
from riskenv.evaluate.cli import main
raise SystemExit(main(["--policy", "ppo"]))
"""


def test_without_the_learn_extra_ppo_names_the_install_command():
    done = subprocess.run([sys.executable, "-c", BLOCK_TORCH], capture_output=True, text=True,
                          timeout=120, check=False)  # fmt: skip
    assert done.returncode == 2
    assert "the 'learn' extra" in done.stderr and "pip install torch==2.13.0" in done.stderr


@pytest.mark.parametrize("name", ["checkpoint", "generalist", "specialist"])
def test_every_shipped_checkpoint_acts_on_any_team_size(name):
    # checkpoint (the default) fine-tunes generalist, which fine-tunes the mpc cloning;
    # specialist is the flat paper-3r2o network shipped before them
    from riskenv.envs import registry

    directory = SHIPPED.parent / name
    training = json.loads((directory / checkpoints.META).read_text())["training"]
    extractor = training["config"].get("extractor", "flat")
    assert extractor == ("flat" if name == "specialist" else "deepsets")
    for scene in ("paper-3r2o", "circle-8"):
        env = riskenv.parallel_env(scene, max_steps=3)
        obs, _ = env.reset(seed=5)
        policy = registry.make("ppo", checkpoint=str(directory))
        policy.reset(env, 5)
        actions = policy.act(obs)
        assert set(actions) == set(env.agents)
        assert all(np.all(np.abs(a) <= env.scenario.v_max) for a in actions.values())


def test_building_a_policy_sets_torch_to_one_thread(shipped_policy):
    torch = pytest.importorskip("torch")
    torch.set_num_threads(2)
    PPOPolicy()
    assert torch.get_num_threads() == 1  # a small net: threads cost more than they give
