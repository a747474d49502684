"""The curriculum of ``train --curriculum``: levels, slot filling, the gate, the widening."""

import pytest

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.__main__ import main as ppo_main
from baselines.ppo.curriculum import Curriculum, Level, fill_slots, gate_scenes, passed
from baselines.ppo.training import TrainConfig, level_scenes, train
from baselines.ppo.vec_env import RobotSlotsVecEnv
from riskenv.scenarios import presets


def robots(names):
    return sum(presets.get(n).n_robots for n in names)


def test_a_level_lists_every_room_and_circle_within_its_size():
    assert Level(3, 2).scenes() == (
        "random-2r0o", "random-2r1o", "random-2r2o",
        "random-3r0o", "random-3r1o", "random-3r2o", "circle-3",
    )  # fmt: skip
    widest = Level(8, 6).scenes()
    assert len(widest) == 7 * 7 + 6 + 1 and widest[-1] == "crossing"  # crossing: 6r2o
    assert "random-8r6o" in widest and "circle-8" in widest and "random-9r0o" not in widest
    assert "crossing" not in Level(5, 4).scenes()


def test_the_gate_of_a_level_is_the_validation_scenes_it_admits():
    validate = ["paper-3r2o", "paper-5r4o", "circle-8", "crossing"]
    assert gate_scenes(Level(3, 2), validate) == ["paper-3r2o"]
    assert gate_scenes(Level(5, 4), validate) == ["paper-3r2o", "paper-5r4o"]
    assert gate_scenes(Level(8, 6), validate) == validate
    per_scene = {"paper-3r2o": {"success_rate": 0.9}, "paper-5r4o": {"success_rate": 0.7}}
    assert passed(Level(3, 2), per_scene, 0.8)
    assert not passed(Level(5, 4), per_scene, 0.8)  # the worst admitted scene decides
    assert passed(Level(5, 4), per_scene, 0.7)
    assert not passed(Level(3, 1), per_scene, 0.1)  # no gate scene: never passed


@pytest.mark.parametrize("slots", [2, 3, 4, 5, 7, 18, 100, 852, 853])
def test_fill_slots_fills_exactly_with_the_level_scenes_and_small_rooms(slots):
    names = Level(8, 6).scenes()
    chosen = fill_slots(names, slots)
    assert robots(chosen) == slots
    assert set(chosen) <= set(names)  # the top-up rooms belong to every level
    if slots >= robots(names):  # the level's every scene, before any repeats
        assert set(chosen) == set(names)


def test_bad_curricula_and_slots_are_refused_with_the_value():
    with pytest.raises(ValueError, match=r"pass_rate must be a number in \(0, 1\], got 0"):
        Curriculum(pass_rate=0)
    with pytest.raises(ValueError, match="a level's robots must be an integer >= 3, got 2"):
        Level(2, 1)
    with pytest.raises(ValueError, match="slots must be an integer >= 2, got 1"):
        fill_slots(["random-2r0o"], 1)
    with pytest.raises(ValueError, match="cannot fill 9 slots"):
        fill_slots(["circle-8"], 9)
    with pytest.raises(ValueError, match=r"level \(2-3 robots, 0-2 obstacles\) admits none of"):
        TrainConfig(curriculum=Curriculum(), validate=("circle-8",))


def test_replace_swaps_the_copies_for_as_many_robots():
    env = RobotSlotsVecEnv([presets.get("paper-5r4o")])
    env.replace([presets.get("random-2r0o"), presets.get("random-3r1o")])
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (5, *env.observation_space.shape)
    assert [v.scenario.name for v in env.envs] == ["random-2r0o", "random-3r1o"]
    with pytest.raises(ValueError, match="the new scenarios have 3 robots, the env 5 slots"):
        env.replace([presets.get("random-3r1o")])
    env.close()


def test_every_level_of_a_run_has_the_same_slots():
    config = TrainConfig(curriculum=Curriculum(), validate=("paper-3r2o", "paper-5r4o",
                                                            "circle-8"), copies=2)  # fmt: skip
    sizes = {robots(level_scenes(config, k)) for k in range(3)}
    assert sizes == {Curriculum().slots(2)}


def test_a_fine_tuned_start_that_passes_a_level_trains_on_the_next(tmp_path):
    start = checkpoints.load(checkpoints.shipped().parent / "generalist")
    shape = start.meta["training"]["config"]
    plan = Curriculum(levels=(Level(3, 1), Level(3, 2)), pass_rate=0.5)
    config = TrainConfig(
        curriculum=plan, validate=("random-3r1o", "paper-3r2o"), timesteps=100,
        copies=1, n_steps=8, batch_size=72, n_epochs=1, eval_every=10_000, eval_episodes=1,
        init=str(start.path), features=start.features, extractor=shape["extractor"],
        width=shape["width"], net_arch=tuple(shape["net_arch"]), seed=4,
    )  # fmt: skip
    train(config, tmp_path, command="curriculum", progress=False)
    curve = checkpoints.read_curve(tmp_path / checkpoints.CURVE)
    first, last = curve[-2], curve[-1]  # the start's evaluation, then the run's end
    assert first["timesteps"] == start.meta["training"]["total_timesteps"]
    assert (first["level"], last["level"]) == (0, 1)
    assert first["success_rate"] >= 0.5


def test_the_cli_refuses_a_curriculum_with_scenarios(capsys, tmp_path):
    with pytest.raises(SystemExit) as stop:
        ppo_main(["train", "--curriculum", "--scenario", "paper-3r2o", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert "--curriculum trains on its own levels: leave out --scenario" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ppo_main(["train", "--pass-rate", "0.9", "--out", str(tmp_path / "x")])
    assert "--pass-rate is the curriculum's" in capsys.readouterr().err
