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
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo.extractor import EXTRACTORS, NeighbourExtractor, extractor_of, policy_kwargs
from baselines.ppo.features import FeatureConfig
from baselines.ppo.shaping import Shaping
from baselines.ppo.vec_env import RobotSlotsVecEnv, SlotMonitor
from riskenv import RewardWeights, evaluate, registry, scenarios
from riskenv.checks import is_integer, is_number
from riskenv.episodes import EpisodeRecord
from riskenv.results import atomic_write

POLICY = "baselines.ppo.policy:PPOPolicy"  # by path: no entry point needed to train
EVAL_SEED = 1_000_000  # validation seeds: far from the harness's 7 … 106


@dataclass(frozen=True)
class TrainConfig:
    """Settings of a training run; a checkpoint stores them all. The defaults are the
    shipped checkpoint's first stage, but for its seed (1); its second stage
    fine-tunes that with ``init`` (the README gives both commands).

    scenarios: scenario names to train on; ``copies`` copies of each run side by side.
    eval_scenario: where the periodic evaluation runs (``None``: the first scenario).
    timesteps: total robot-steps (SB3's ``total_timesteps``; one per slot and step).
    seed: seeds PPO (torch, numpy) and, through ``VecEnv.seed``, every copy's stream.
    n_steps, batch_size, n_epochs, learning_rate, gamma, gae_lambda, clip_range,
    ent_coef, log_std_init, net_arch: PPO's hyperparameters (n_steps per slot;
        batch_size at most the rollout, n_steps × slots, and capped to it).
    anneal: decay the learning rate linearly to 0 over the run (else constant).
    normalize: ``VecNormalize`` the observations (statistics saved, loaded frozen).
    scale_reward: divide rewards by the running std of the discounted return
        (``VecNormalize``'s reward scaling; a collision costs 10 per step while the
        whole run to the goal earns about 18, and unscaled returns swamp the critic).
        Acting does not need it, so nothing is saved.
    collision_weight: the reward per step of contact while training (the
        environment's default is −10). Success needs every robot free of contact, but
        at −10 a robot that hurries and collides one time in ten earns more than one
        that takes its time, so training may raise the price.
    shaping: the training-only proximity term (:mod:`baselines.ppo.shaping`).
    eval_every / eval_episodes: steps between evaluations, episodes per evaluation.
    single_agent: train on ``riskenv/SingleRobotNav-v0`` (one ego robot, the others
        driven by ``others``, a registered policy) instead of every robot at once;
        ``others`` is unused otherwise.
    extractor: the features extractor under ``net_arch`` (:mod:`baselines.ppo.extractor`):
        ``"flat"`` (SB3's, the shipped checkpoint's) or the team-size-free
        ``"deepsets"`` / ``"attention"`` (which need at least one slot of each kind).
    width: the embeddings' width of those extractors (unused by ``"flat"``).
    init: a checkpoint directory whose network (and observation statistics) start the
        run instead of random weights, to fine-tune it; ``None``: from scratch. Its
        features, ``net_arch`` and ``normalize`` must match; the new checkpoint stores
        how the old one was trained.
    """

    scenarios: tuple[str, ...] = ("paper-3r2o",)
    eval_scenario: str | None = None
    timesteps: int = 6_000_000
    seed: int = 0
    copies: int = 12
    n_steps: int = 128
    batch_size: int = 1152
    n_epochs: int = 10
    learning_rate: float = 3e-4
    anneal: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float = -0.5
    net_arch: tuple[int, ...] = (128, 128)
    normalize: bool = False
    scale_reward: bool = True
    collision_weight: float = -10.0
    shaping: Shaping = field(default_factory=Shaping)
    eval_every: int = 250_000
    eval_episodes: int = 100
    single_agent: bool = False
    others: str = "rvo"
    features: FeatureConfig = field(default_factory=FeatureConfig)
    init: str | None = None
    extractor: str = "flat"
    width: int = 64

    def __post_init__(self) -> None:
        names = (self.scenarios,) if isinstance(self.scenarios, str) else tuple(self.scenarios)
        if not names:
            raise ValueError("give at least one scenario to train on")
        every = (*names, *([self.eval_scenario] if self.eval_scenario else []))
        v_max = {name: scenarios.get(name).v_max for name in every}  # "unknown scenario …"
        if len(set(v_max.values())) > 1:
            raise ValueError(f"every scenario must share one v_max (one action box), got {v_max}")
        registry.load(self.others)  # "unknown policy 'x'; known policies: …"
        if not (is_number(self.collision_weight) and self.collision_weight <= 0):
            raise ValueError(
                f"collision_weight must be a number <= 0, got {self.collision_weight!r}"
            )
        object.__setattr__(self, "scenarios", names)
        object.__setattr__(self, "net_arch", tuple(self.net_arch))
        for key in ("timesteps", "copies", "n_steps", "batch_size", "n_epochs", "eval_every",
                    "eval_episodes"):  # fmt: skip
            value = getattr(self, key)
            if not (is_integer(value) and value >= 1):
                raise ValueError(f"{key} must be an integer >= 1, got {value!r}")
        if not (is_integer(self.seed) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        for key in ("learning_rate", "gamma", "gae_lambda", "clip_range"):
            value = getattr(self, key)
            if not (is_number(value) and 0 < value <= 1):
                raise ValueError(f"{key} must be a number in (0, 1], got {value!r}")
        if not all(is_integer(n) and n >= 1 for n in self.net_arch) or not self.net_arch:
            raise ValueError(f"net_arch must be layer widths >= 1, got {self.net_arch!r}")
        if self.init is not None:
            object.__setattr__(self, "init", str(self.init))
        if not isinstance(self.features, FeatureConfig):
            raise ValueError(f"features must be a FeatureConfig, got {self.features!r}")
        if not (is_integer(self.width) and self.width >= 1):
            raise ValueError(f"width must be an integer >= 1, got {self.width!r}")
        if self.extractor not in EXTRACTORS:
            raise ValueError(f"extractor must be one of {EXTRACTORS}, got {self.extractor!r}")
        if self.extractor != "flat":  # the extractor's own checks, before any env is built
            f = self.features
            NeighbourExtractor(f.space(), f.nearest_obstacles, f.nearest_robots,
                               self.extractor, self.width)  # fmt: skip

    @property
    def evaluated_on(self) -> str:
        """The scenario of the periodic evaluation."""
        return self.eval_scenario or self.scenarios[0]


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
    copies = [scenarios.get(n) for n in config.scenarios for _ in range(config.copies)]
    weights = RewardWeights(collision=config.collision_weight)
    return SlotMonitor(RobotSlotsVecEnv(copies, config.features, weights, config.shaping))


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
        self.seeds = range(EVAL_SEED, EVAL_SEED + config.eval_episodes)
        self.best = -1.0
        self.next_eval = config.eval_every
        self.started = time.perf_counter()
        self.curve: list[dict[str, float]] = earlier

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
        records = evaluate.run(
            [POLICY], scenario=self.scenario, seed=self.seeds.start,
            episodes=len(self.seeds), options={"checkpoint": str(last)},
        ).episodes  # fmt: skip
        result = validation_summary(records)
        point = {"timesteps": self.total_timesteps,
                 "wall_time_s": self.seconds_before + time.perf_counter() - self.started,
                 **result, "stage": self.stage}  # fmt: skip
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
