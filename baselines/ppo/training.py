"""Training PPO on riskenv: one network shared by every robot (parameter sharing).

:func:`train` builds the vectorised env (:mod:`baselines.ppo.vec_env`: one slot per
robot of every copy, copies of each scenario given, each copy with its own seed
stream, so starts, goals and obstacle motion differ every episode), wraps it in a
:class:`~baselines.ppo.vec_env.SlotMonitor` (and ``VecNormalize`` with
``normalize=True``), and runs ``stable_baselines3.PPO``. Every ``eval_every`` steps it
saves the network to ``out/last``, runs it through the harness
(:func:`riskenv.evaluate.run`) on validation seeds (``EVAL_SEED`` onward, apart from
the harness's 7 …), and keeps the best as the checkpoint in ``out``;
``out/curve.csv`` holds the curve.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.config import TrainConfig
from baselines.ppo.curriculum import fill_slots, passed
from baselines.ppo.extractor import extractor_of, policy_kwargs
from baselines.ppo.vec_env import RobotSlotsVecEnv, SlotMonitor
from riskenv import RewardWeights
from riskenv.episodes.records import EpisodeRecord
from riskenv.evaluate import execution as evaluate
from riskenv.results.files import atomic_write
from riskenv.scenarios import presets as scenarios

POLICY = "baselines.ppo.policy:PPOPolicy"  # by path: no entry point needed to train
EVAL_SEED = 1_000_000  # validation seeds: far from the harness's 7 … 106


@dataclass(frozen=True)
class LinearDecay:
    """SB3's learning-rate schedule ``start`` · progress_remaining (1 → 0 over the run)."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining


def make_vec_env(config: TrainConfig) -> VecEnv:
    """The monitored training env of ``config`` (not yet seeded, not normalised)."""
    if config.single_agent:
        from baselines.ppo.single import make_single_agent_vec_env

        return make_single_agent_vec_env(config)
    if config.curriculum is not None:
        names = level_scenes(config, 0)
    else:
        names = [n for n in config.scenarios for _ in range(config.copies)]
    copies = [scenarios.get(n) for n in names]
    weights = RewardWeights(collision=config.collision_weight)
    return SlotMonitor(RobotSlotsVecEnv(copies, config.features, weights, config.shaping))


def level_scenes(config: TrainConfig, level: int) -> list[str]:
    """The copies of the curriculum's ``level``: its scenes filling the run's slots."""
    plan = config.curriculum
    return fill_slots(plan.levels[level].scenes(), plan.slots(config.copies))


def validation_summary(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """Success rate, collision rate (episodes with any) and mean time to finish (s) of
    the harness's records; an episode that raised stops training with its error."""
    failed = [r for r in records if r.error]
    if failed:
        raise RuntimeError(f"validation episode seed {failed[0].seed} failed: {failed[0].error}")
    times = [r.time_to_finish_s for r in records if r.success]
    return {
        "success_rate": float(np.mean([r.success for r in records])),
        "collision_rate": float(np.mean([r.collisions > 0 for r in records])),
        "mean_time_s": float(np.mean(times)) if times else float("nan"),
    }


def worst_of(per_scene: dict[str, dict[str, float]]) -> dict[str, float]:
    """Model selection's figures over several validation scenes: the worst success and
    collision rates, the mean of the mean times, and which scene was worst."""
    worst = min(per_scene, key=lambda name: per_scene[name]["success_rate"])
    times = [s["mean_time_s"] for s in per_scene.values() if not np.isnan(s["mean_time_s"])]
    return {
        "success_rate": per_scene[worst]["success_rate"],
        "collision_rate": max(s["collision_rate"] for s in per_scene.values()),
        "mean_time_s": float(np.mean(times)) if times else float("nan"),
    }


class InitError(ValueError):
    """``TrainConfig.init`` names a checkpoint this run cannot start from."""


def warm_start(model: PPO, env: VecEnv, config: TrainConfig) -> checkpoints.Checkpoint:
    """Load ``config.init``'s network (and observation statistics) into ``model``;
    returns that checkpoint. Errors name it."""
    try:
        start = checkpoints.load(config.init)  # "PPO checkpoint '…' does not exist", …
    except ValueError as err:
        raise InitError(f"--init: {err}") from err
    name = f"--init checkpoint {config.init!r}"
    if start.features != config.features:
        raise InitError(f"{name} has features {start.features}, this run {config.features}")
    if extractor_of(start.model.policy) != config.extractor:
        raise InitError(f"{name} has extractor {extractor_of(start.model.policy)!r}, "
                         f"this run {config.extractor!r}")  # fmt: skip
    if (start.normalizer is not None) != config.normalize:
        raise InitError(f"{name} has normalize={start.normalizer is not None}, "
                         f"this run normalize={config.normalize}")  # fmt: skip
    try:
        model.policy.load_state_dict(start.model.policy.state_dict())
    except RuntimeError as err:  # another net_arch: missing or mis-shaped tensors
        raise InitError(f"{name} has another network than net_arch "
                         f"{list(config.net_arch)}: {err}") from err  # fmt: skip
    if start.normalizer is not None and isinstance(env, VecNormalize):
        env.obs_rms = start.normalizer.obs_rms.copy()
    return start


def versions() -> dict[str, str]:
    """Versions of the libraries a checkpoint depends on."""
    names = ("riskenv", "stable-baselines3", "torch", "gymnasium", "pettingzoo", "numpy", "pymunk")
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:  # pragma: no cover - a source checkout
            found[name] = "not installed"
    return found


class EvalAndCheckpoint(BaseCallback):
    """Every ``config.eval_every`` steps: evaluate, append to the curve, save last and best."""

    def __init__(
        self,
        config: TrainConfig,
        out: Path,
        command: str,
        start: checkpoints.Checkpoint | None = None,
    ) -> None:
        super().__init__()
        self.config, self.out, self.command = config, out, command
        # a fine-tuning run continues its start's curve and counts on from its totals
        self.init = start.meta["training"] if start is not None else None
        done = self.init or {}
        self.stage = int(done.get("stage", 0)) + 1 if start is not None else 0
        self.steps_before = int(done.get("total_timesteps", done.get("timesteps", 0)))
        self.seconds_before = float(done.get("total_wall_time_s", done.get("wall_time_s", 0)))
        curve = start.path / checkpoints.CURVE if start is not None else None
        earlier = checkpoints.read_curve(curve, self.steps_before) if curve is not None else []
        self.scenario = scenarios.get(config.evaluated_on)
        self.scenes = {name: scenarios.get(name) for name in config.validation_scenes}
        self.seeds = range(EVAL_SEED, EVAL_SEED + config.eval_episodes)
        self.best = -1.0
        self.level = 0  # the curriculum's level being trained on
        self.widened = False  # the level changed: the next rollout starts on new copies
        self.next_eval = config.eval_every
        self.started = time.perf_counter()
        self.curve: list[dict[str, float]] = earlier

    def _on_training_start(self) -> None:
        if self.config.curriculum is not None and self.init is not None:
            self.evaluate()  # a fine-tuned start may pass levels at once
            if self.widened:  # before any rollout: start on the widened level
                self.model._last_obs = self.training_env.reset()
                self.widened = False

    def _on_rollout_end(self) -> None:
        if self.widened:
            self.model._last_obs = self.training_env.reset()
            self.model._last_episode_starts = np.ones(self.training_env.num_envs, dtype=bool)
            self.widened = False

    def widen(self, per_scene: dict[str, dict[str, float]]) -> None:
        """Move to the first level not yet passed; the copies change at the rollout's end."""
        plan = self.config.curriculum
        level = self.level
        while level + 1 < len(plan.levels) and passed(plan.levels[level], per_scene,
                                                      plan.pass_rate):  # fmt: skip
            level += 1
        if level != self.level:
            self.level = level
            inner = self.training_env.unwrapped
            inner.replace([scenarios.get(n) for n in level_scenes(self.config, level)])
            inner.seed(int(np.random.SeedSequence([self.config.seed, level]).generate_state(1)[0]))
            self.widened = True

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            while self.next_eval <= self.num_timesteps:  # one evaluation per crossing
                self.next_eval += self.config.eval_every
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if not self.curve or self.curve[-1]["timesteps"] != self.total_timesteps:
            self.evaluate()

    @property
    def total_timesteps(self) -> int:
        """Robot-steps since the first stage's start."""
        return self.steps_before + self.num_timesteps

    def evaluate(self) -> dict[str, float]:
        """Save the network to ``out/last`` and run it through the harness itself."""
        last = self.out / "last"
        self._save(last, {})
        per_scene = {
            name: validation_summary(evaluate.run(
                [POLICY], scenario=scene, seed=self.seeds.start, episodes=len(self.seeds),
                options={"checkpoint": str(last)}, workers=min(2, len(self.seeds)),
            ).episodes)
            for name, scene in self.scenes.items()
        }  # fmt: skip
        result = worst_of(per_scene)
        point = {"timesteps": self.total_timesteps,
                 "wall_time_s": self.seconds_before + time.perf_counter() - self.started,
                 **result, "stage": self.stage, "level": self.level}  # fmt: skip
        if self.config.curriculum is not None:
            self.widen(per_scene)  # the point keeps the level it was trained on
        if len(per_scene) > 1:
            point["scenes"] = per_scene
        self.curve.append(point)
        for key, value in result.items():
            self.logger.record(f"eval/{key}", value)
        self._write_curve()
        self._save(last, point, model=False)  # its model is the one just evaluated
        if result["success_rate"] > self.best:
            self.best = result["success_rate"]
            self._save(self.out, point)
        return point

    def _save(self, directory: Path, point: dict[str, float], model: bool = True) -> None:
        """The checkpoint in ``directory``, with ``point``, its validation, in its meta
        (``model=False``: the meta alone, the model being saved there already)."""
        seconds = time.perf_counter() - self.started
        training = {
            "command": self.command,
            "config": asdict(self.config),
            "stage": self.stage,
            "timesteps": self.num_timesteps,
            "wall_time_s": round(seconds, 1),
            "total_timesteps": self.total_timesteps,
            "total_wall_time_s": round(self.seconds_before + seconds, 1),
            "cpus": torch.get_num_threads(),
            "versions": versions(),
            "evaluation": {"scenario": self.config.evaluated_on,
                           "scenes": list(self.scenes),
                           "seeds": [self.seeds.start, self.seeds.stop - 1], **point},
        }  # fmt: skip
        if self.init is not None:
            training["init"] = self.init  # how the starting checkpoint was trained
        normalizer = self._normalizer()
        v_max, features = self.scenario.v_max, self.config.features
        if model:
            checkpoints.save(directory, self.model, features, v_max, normalizer, training)
        else:
            checkpoints.write_meta(directory, features, v_max, normalizer is not None, training)

    def _normalizer(self) -> VecNormalize | None:
        """The observation normaliser acting needs (none when only rewards are scaled)."""
        return self.model.get_vec_normalize_env() if self.config.normalize else None

    def _write_curve(self) -> None:
        def write(f: Any) -> None:
            writer = csv.DictWriter(f, checkpoints.CURVE_FIELDS)
            writer.writeheader()
            writer.writerows({k: p[k] for k in checkpoints.CURVE_FIELDS} for p in self.curve)

        atomic_write(self.out / checkpoints.CURVE, write)


def make_model(config: TrainConfig, env: VecEnv, tensorboard: str | Path | None = None) -> PPO:
    """``stable_baselines3.PPO`` with ``config``'s hyperparameters on ``env``."""
    return PPO(
        "MlpPolicy", env, seed=config.seed, device="cpu",
        n_steps=config.n_steps, n_epochs=config.n_epochs,
        batch_size=min(config.batch_size, config.n_steps * env.num_envs),
        learning_rate=LinearDecay(config.learning_rate) if config.anneal else config.learning_rate,
        gamma=config.gamma, gae_lambda=config.gae_lambda,
        clip_range=config.clip_range, ent_coef=config.ent_coef,
        policy_kwargs={"net_arch": list(config.net_arch), "log_std_init": config.log_std_init,
                       **policy_kwargs(config.extractor, config.features, config.width)},
        tensorboard_log=None if tensorboard is None else str(tensorboard), verbose=0,
    )  # fmt: skip


def train(
    config: TrainConfig,
    out: str | Path,
    command: str = "",
    progress: bool = True,
    tensorboard: str | Path | None = None,
) -> Path:
    """Train with ``config``; the best checkpoint goes to ``out`` (see the module doc)."""
    out = Path(out)
    torch.set_num_threads(1)  # a 128-wide MLP: threads cost more than they give
    env = make_vec_env(config)
    if config.normalize or config.scale_reward:
        env = VecNormalize(env, norm_obs=config.normalize, norm_reward=config.scale_reward,
                           gamma=config.gamma)  # fmt: skip
    model = make_model(config, env, tensorboard)
    try:
        start = None if config.init is None else warm_start(model, env, config)
    except InitError:
        env.close()
        raise
    callback = EvalAndCheckpoint(config, out, command, start)
    try:
        model.learn(config.timesteps, callback=CallbackList([callback]), progress_bar=progress)
    finally:
        env.close()
    from baselines.ppo.plots import plot_curve

    plot_curve(out / checkpoints.CURVE, out / "curve.png")
    return out
