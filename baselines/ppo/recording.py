"""Demonstrations for behaviour cloning: an expert's commands in the closed loop, as features.

An expert policy (``mpc`` by default) drives every robot of an episode through the
environment as the harness does (reset, then act and step until no robot is left);
:class:`ExpertRecorder` sits between it and the environment and keeps, for every robot
and step, the robot's :mod:`features <baselines.ppo.features>` and the expert's
command turned into the robot's goal frame (clipped into the action box), which is
what the PPO network outputs. Episodes run in a process pool (``workers``), and the
dataset is the shortest prefix of episodes 0, 1, … that holds ``steps`` labelled steps,
so it does not depend on the number of workers.

Episode i draws its scene and seed from ``(seed, i)``: a named scenario, or from the
*mix* (:func:`mix_scenario`): uniformly a family among ``random-NrMo`` (N 2–8 robots,
M 0–6 obstacles), ``circle-N`` (N 2–8) and ``crossing`` (6 robots, 2 obstacles).

A dataset is an ``.npz`` (:func:`save` / :func:`load`): ``features`` (n, size) float32,
``actions`` (n, 2) float32, ``episode`` (n,) the episode of each row, per episode its
``scenarios``, ``seeds``, ``success``, and ``meta``: the features' config (JSON), the
expert, v_max.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.ppo.features import FeatureConfig, FeatureEncoder, robot_index
from riskenv import RiskNavEnv, scenarios
from riskenv.envs import registry
from riskenv.episodes.loop import one_blas_thread

FAMILIES = ("random", "circle", "crossing")
ROBOTS, OBSTACLES = (2, 8), (0, 6)  # inclusive ranges of the mix


def mix_scenario(rng: np.random.Generator) -> str:
    """A scenario name drawn from the mix (module doc)."""
    family = FAMILIES[int(rng.integers(len(FAMILIES)))]
    n = int(rng.integers(ROBOTS[0], ROBOTS[1] + 1))
    if family == "random":
        return f"random-{n}r{int(rng.integers(OBSTACLES[0], OBSTACLES[1] + 1))}o"
    return f"circle-{n}" if family == "circle" else "crossing"


def episode_plan(seed: int, index: int, names: Sequence[str] = ()) -> tuple[str, int]:
    """(scenario name, environment seed) of episode ``index``: from ``names`` in turn,
    or from the mix when ``names`` is empty."""
    rng = np.random.default_rng((seed, index))
    name = names[index % len(names)] if names else mix_scenario(rng)
    return name, int(rng.integers(2**31))


class ExpertRecorder:
    """A policy that acts as ``expert`` and keeps (features, goal-frame command) pairs."""

    def __init__(self, expert: Any, config: FeatureConfig) -> None:
        self.expert, self.config = expert, config
        self.features: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []

    def reset(self, env: Any, seed: int | None = None) -> None:
        self.expert.reset(env, seed)
        scenario = env.unwrapped.scenario
        self._encoder = FeatureEncoder(scenario, self.config)
        self._v_max = float(scenario.v_max)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        self.features.append(self._encoder.encode_all(observations))
        commands = self.expert.act(observations)
        labels = [
            self._encoder.frame(robot_index(a)) @ np.asarray(commands[a], dtype=float)
            for a in observations
        ]
        self.actions.append(np.clip(labels, -self._v_max, self._v_max).astype(np.float32))
        return commands


@dataclass(frozen=True)
class EpisodeDemo:
    """One recorded episode: its rows and whether the expert succeeded."""

    index: int
    scenario: str
    seed: int
    features: np.ndarray
    actions: np.ndarray
    success: bool


def record_episode(
    index: int, seed: int, names: Sequence[str], expert: str, features: dict[str, Any]
) -> EpisodeDemo:
    """Episode ``index`` of the plan (:func:`episode_plan`) driven by ``expert``."""
    name, env_seed = episode_plan(seed, index, names)
    env = RiskNavEnv(scenarios.get(name))
    recorder = ExpertRecorder(registry.make(expert), FeatureConfig(**features))
    try:
        obs, _ = env.reset(seed=env_seed)
        recorder.reset(env, env_seed)
        while env.agents:
            obs, *_ = env.step(recorder.act({a: obs[a] for a in env.agents}))
        success = bool(env.episode_metrics().success)
    finally:
        env.close()
    size = recorder.config.size
    rows = np.concatenate(recorder.features) if recorder.features else np.zeros((0, size))
    acts = np.concatenate(recorder.actions) if recorder.actions else np.zeros((0, 2))
    return EpisodeDemo(index, name, env_seed, rows.astype(np.float32), acts, success)


def record(
    steps: int,
    seed: int = 0,
    names: Sequence[str] = (),
    expert: str = "mpc",
    config: FeatureConfig | None = None,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
) -> dict[str, np.ndarray]:
    """A dataset (the arrays of the module doc) of at least ``steps`` labelled robot-steps;
    ``progress`` gets the number of steps recorded so far."""
    config = FeatureConfig() if config is None else config
    for key, value, low in (("steps", steps, 1), ("workers", workers, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{key} must be an integer >= {low}, got {value!r}")
    for name in names:
        scenarios.get(name)  # "unknown scenario …" before any episode runs
    registry.load(expert)  # "unknown policy …"
    args = (seed, tuple(names), expert, config.as_dict())
    if workers == 1:
        demos = _serial(steps, args, progress)
    else:
        demos = _pooled(steps, args, workers, progress)
    return _dataset(demos, config, expert)


def _serial(steps: int, args: tuple, progress: Callable[[int], None] | None) -> list[EpisodeDemo]:
    demos, total = [], 0
    while total < steps:
        demos.append(record_episode(len(demos), *args))
        total += len(demos[-1].actions)
        if progress is not None:
            progress(total)
    return demos


def _pooled(
    steps: int, args: tuple, workers: int, progress: Callable[[int], None] | None
) -> list[EpisodeDemo]:
    """Episodes in ``workers`` processes, ``2·workers`` in flight, until the finished
    prefix 0 … k holds ``steps`` rows."""
    done: dict[int, EpisodeDemo] = {}
    context = multiprocessing.get_context("spawn")  # torch's threads do not fork safely
    with one_blas_thread(), ProcessPoolExecutor(workers, mp_context=context) as pool:
        running: set[Future] = set()
        submitted = 0
        while _prefix_steps(done) < steps:
            while len(running) < 2 * workers:
                running.add(pool.submit(record_episode, submitted, *args))
                submitted += 1
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                demo = future.result()
                done[demo.index] = demo
            if progress is not None:
                progress(sum(len(d.actions) for d in done.values()))
        for future in running:
            future.cancel()
    demos, total = [], 0
    for index in range(len(done)):
        if total >= steps:
            break
        demos.append(done[index])
        total += len(done[index].actions)
    return demos


def _prefix_steps(done: Mapping[int, EpisodeDemo]) -> int:
    """Rows in the episodes 0 … k − 1 finished without a gap."""
    total, k = 0, 0
    while k in done:
        total += len(done[k].actions)
        k += 1
    return total


def _dataset(demos: Sequence[EpisodeDemo], config: FeatureConfig, expert: str) -> dict:
    meta = {"features": config.as_dict(), "expert": expert}
    return {
        "features": np.concatenate([d.features for d in demos]),
        "actions": np.concatenate([d.actions for d in demos]),
        "episode": np.concatenate([np.full(len(d.actions), d.index) for d in demos]),
        "scenarios": np.array([d.scenario for d in demos]),
        "seeds": np.array([d.seed for d in demos]),
        "success": np.array([d.success for d in demos]),
        "meta": np.array(json.dumps(meta)),
    }


def save(path: str | os.PathLike[str], dataset: Mapping[str, np.ndarray]) -> Path:
    """Write ``dataset`` to ``path`` (``.npz``, compressed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **dataset)
    return path


def load(path: str | os.PathLike[str], config: FeatureConfig | None = None) -> dict:
    """The dataset at ``path``; ``ValueError`` naming it if it is not one, or if its
    features are not ``config``'s."""
    try:
        with np.load(path, allow_pickle=False) as data:
            dataset = {key: data[key] for key in data.files}
        meta = json.loads(str(dataset["meta"]))
        features = FeatureConfig(**meta["features"])
    except Exception as err:  # missing file or key, bad JSON, another feature version
        raise ValueError(
            f"dataset {str(path)!r} cannot be loaded: {type(err).__name__}: {err}"
        ) from err
    if config is not None and features != config:
        raise ValueError(f"dataset {str(path)!r} has features {features}, expected {config}")
    if dataset["features"].shape != (len(dataset["actions"]), features.size):
        raise ValueError(
            f"dataset {str(path)!r}: features {dataset['features'].shape} for "
            f"{len(dataset['actions'])} actions of size {features.size}"
        )
    return dataset
