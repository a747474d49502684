"""Behaviour cloning: a warm start for PPO, regressed on an expert's recorded commands.

:func:`imitate` records a dataset (:mod:`baselines.ppo.recording`; ``mpc`` driving
scenes of the mix, or of given scenarios) or loads one, builds the same SB3 PPO model
that training builds (:func:`baselines.ppo.training.make_model`, with the team-size-free
extractor by default), fits its actor to the expert by :func:`fit` (the mean squared
error of the Gaussian's mean to the expert's goal-frame command; the critic and the
log-std are left alone) and writes a checkpoint in the format of
:mod:`baselines.ppo.checkpoint`, which ``python -m baselines.ppo train --init DIR``
fine-tunes and ``python -m riskenv.evaluate --policy ppo --checkpoint DIR`` runs.
Rows of the last ``validation`` fraction of episodes are held out of the fit; their
loss is reported per epoch beside the training loss.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO

from baselines.ppo import checkpoint as checkpoints
from baselines.ppo import recording
from baselines.ppo.features import FeatureConfig
from baselines.ppo.training import (
    EVAL_SEED,
    POLICY,
    TrainConfig,
    make_model,
    make_vec_env,
    validation_summary,
    versions,
)
from riskenv import evaluate, scenarios
from riskenv.checks import is_integer, is_number

WIDE = FeatureConfig(nearest_obstacles=6, nearest_robots=7)
"""Slots for every neighbour of the mix: up to 6 obstacles and 7 other robots."""


@dataclass(frozen=True)
class ImitateConfig:
    """Settings of a cloning run (stored in its checkpoint).

    steps: labelled robot-steps to record (whole episodes, so a few more).
    scenarios: scenario names to record on, in turn; empty: the mix of
        :func:`baselines.ppo.recording.mix_scenario`.
    expert: the policy imitated (a registered name or ``module:Class``).
    workers: recording processes.
    dataset: an ``.npz`` to fit on instead of recording (``None``: record).
    seed: seeds the episodes' plan, the network's initial weights and the minibatches.
    epochs, batch_size, learning_rate: the regression's Adam run.
    validation: the fraction of episodes held out (0: none).
    features, extractor, width, net_arch, log_std_init: the network (as
        :class:`~baselines.ppo.training.TrainConfig`'s).
    eval_scenario / eval_episodes: the harness's check of the result (0: none), on the
        validation seeds training uses.
    """

    steps: int = 20_000
    scenarios: tuple[str, ...] = ()
    expert: str = "mpc"
    workers: int = 2
    dataset: str | None = None
    seed: int = 0
    epochs: int = 20
    batch_size: int = 256
    learning_rate: float = 1e-3
    validation: float = 0.1
    features: FeatureConfig = field(default_factory=lambda: WIDE)
    extractor: str = "deepsets"
    width: int = 64
    net_arch: tuple[int, ...] = (128, 128)
    log_std_init: float = -0.5
    eval_scenario: str = "paper-3r2o"
    eval_episodes: int = 20

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        for name in (*self.scenarios, self.eval_scenario):
            scenarios.get(name)  # "unknown scenario …"
        for key, low in (("steps", 1), ("workers", 1), ("epochs", 1), ("batch_size", 1),
                         ("seed", 0), ("eval_episodes", 0)):  # fmt: skip
            value = getattr(self, key)
            if not (is_integer(value) and value >= low):
                raise ValueError(f"{key} must be an integer >= {low}, got {value!r}")
        if not (is_number(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be a number > 0, got {self.learning_rate!r}")
        if not (is_number(self.validation) and 0 <= self.validation < 1):
            raise ValueError(f"validation must be a number in [0, 1), got {self.validation!r}")
        if self.dataset is not None:
            object.__setattr__(self, "dataset", str(self.dataset))
        self.train_config()  # the network's own checks (extractor, slots, net_arch)

    def train_config(self) -> TrainConfig:
        """The :class:`TrainConfig` of the same network, for building the model (and
        the settings a ``train --init`` run must match)."""
        return TrainConfig(
            scenarios=(self.eval_scenario,), copies=1, seed=self.seed, features=self.features,
            extractor=self.extractor, width=self.width, net_arch=self.net_arch,
            log_std_init=self.log_std_init, scale_reward=False,
        )  # fmt: skip


def actor_parameters(model: PPO) -> list[torch.nn.Parameter]:
    """The parameters the action mean depends on: extractor, policy MLP, action head."""
    policy = model.policy
    modules = [policy.pi_features_extractor, policy.mlp_extractor.policy_net, policy.action_net]
    unique = {id(p): p for m in modules for p in m.parameters()}
    return list(unique.values())


def action_mean(model: PPO, features: torch.Tensor) -> torch.Tensor:
    """The mean of the policy's Gaussian for ``features`` (differentiable)."""
    return model.policy.get_distribution(features).distribution.mean


def fit(
    model: PPO,
    dataset: dict[str, np.ndarray],
    config: ImitateConfig,
    progress: Callable[[dict[str, float]], None] | None = None,
) -> list[dict[str, float]]:
    """Regress ``model``'s action mean on the dataset's actions; per epoch the mean
    training loss and the held-out loss (``nan`` without a held-out part)."""
    x = torch.as_tensor(dataset["features"], dtype=torch.float32)
    y = torch.as_tensor(dataset["actions"], dtype=torch.float32)
    episodes = np.unique(dataset["episode"])
    held = episodes[len(episodes) - round(config.validation * len(episodes)) :]
    test = torch.as_tensor(np.isin(dataset["episode"], held))
    train_x, train_y, test_x, test_y = x[~test], y[~test], x[test], y[test]
    if len(train_x) == 0:
        raise ValueError(f"no training rows: {len(episodes)} episode(s), validation "
                         f"{config.validation} holds them all out")  # fmt: skip
    optimiser = torch.optim.Adam(actor_parameters(model), lr=config.learning_rate)
    generator = torch.Generator().manual_seed(config.seed)
    model.policy.set_training_mode(True)
    curve = []
    for epoch in range(config.epochs):
        order = torch.randperm(len(train_x), generator=generator)
        total = 0.0
        for batch in order.split(config.batch_size):
            loss = torch.mean((action_mean(model, train_x[batch]) - train_y[batch]) ** 2)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(batch)
        point = {"epoch": epoch + 1, "train_loss": total / len(train_x),
                 "validation_loss": loss_on(model, test_x, test_y)}  # fmt: skip
        curve.append(point)
        if progress is not None:
            progress(point)
    model.policy.set_training_mode(False)
    return curve


def loss_on(model: PPO, x: torch.Tensor, y: torch.Tensor) -> float:
    """The mean squared error of ``model``'s action mean on (x, y); ``nan`` if empty."""
    if len(x) == 0:
        return float("nan")
    with torch.no_grad():
        return float(torch.mean((action_mean(model, x) - y) ** 2))


def imitate(
    config: ImitateConfig,
    out: str | Path,
    command: str = "",
    dataset_out: str | Path | None = None,
    log: Callable[[str], None] | None = None,
) -> Path:
    """Record (or load) the dataset, fit the network, write the checkpoint to ``out``
    (and the recorded dataset to ``dataset_out``, default ``out/dataset.npz``)."""
    out, say = Path(out), log or (lambda _: None)
    torch.set_num_threads(1)
    started = time.perf_counter()
    if config.dataset is not None:
        data = recording.load(config.dataset, config.features)
    else:
        data = recording.record(
            config.steps, config.seed, config.scenarios, config.expert, config.features,
            config.workers, lambda n: say(f"recorded {n} steps"),
        )  # fmt: skip
        recording.save(dataset_out or out / "dataset.npz", data)
    recorded = time.perf_counter() - started
    say(f"{len(data['actions'])} steps of {len(data['seeds'])} episodes "
        f"({np.mean(data['success']):.0%} expert success) in {recorded:.1f} s")  # fmt: skip
    train = config.train_config()
    env = make_vec_env(train)
    try:
        model = make_model(train, env)
    finally:
        env.close()
    curve = fit(
        model,
        data,
        config,
        lambda p: say(
            f"epoch {p['epoch']}: loss {p['train_loss']:.5f}, held out {p['validation_loss']:.5f}"
        ),
    )
    training = _meta(config, command, data, curve, recorded, time.perf_counter() - started)
    v_max = scenarios.get(config.eval_scenario).v_max
    checkpoints.save(out, model, config.features, v_max, None, training)
    if config.eval_episodes:
        training["evaluation"] = _evaluation(config, out)
        checkpoints.write_meta(out, config.features, v_max, False, training)
        say(f"{config.eval_scenario}: {training['evaluation']}")
    return out


def _meta(config: ImitateConfig, command: str, data: dict, curve: list, recorded: float,
          seconds: float) -> dict[str, Any]:  # fmt: skip
    """The checkpoint's ``training`` entry: how it was made (stage 0, no PPO steps)."""
    return {
        "command": command,
        "method": "behaviour cloning",
        "config": {**asdict(config.train_config()), "timesteps": 0},
        "imitation": {**asdict(config), "samples": len(data["actions"]),
                      "episodes": len(data["seeds"]),
                      "expert_success_rate": float(np.mean(data["success"])),
                      "scenarios": sorted(set(map(str, data["scenarios"]))),
                      "record_time_s": round(recorded, 1), "curve": curve},
        "stage": 0, "timesteps": 0, "wall_time_s": round(seconds, 1),
        "total_timesteps": 0, "total_wall_time_s": round(seconds, 1),
        "cpus": torch.get_num_threads(), "versions": versions(),
    }  # fmt: skip


def _evaluation(config: ImitateConfig, out: Path) -> dict[str, Any]:
    """The harness's success, collision rate and time on ``config.eval_scenario``."""
    records = evaluate.run(
        [POLICY], scenario=scenarios.get(config.eval_scenario), seed=EVAL_SEED,
        episodes=config.eval_episodes, options={"checkpoint": str(out)},
    ).episodes  # fmt: skip
    seeds = [EVAL_SEED, EVAL_SEED + config.eval_episodes - 1]
    return {"scenario": config.eval_scenario, "seeds": seeds, **validation_summary(records)}
