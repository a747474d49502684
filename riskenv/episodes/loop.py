"""One evaluation episode: the closed loop every controller is judged by.

:func:`run_episode` builds a fresh environment and a fresh policy per episode, so that
an episode depends only on its :class:`~riskenv.episodes.records.EpisodeTask` (and runs
the same in any worker process). It is module-level and takes plain, picklable data, so
a spawned process pool or a Ray task can call it (:mod:`riskenv.backends`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from riskenv.envs import registry
from riskenv.envs.navigation import RiskNavEnv
from riskenv.envs.policy import Predictions, obstacle_predictions, overlays, statistics
from riskenv.episodes import columns
from riskenv.episodes.records import (
    EpisodeOutcome,
    EpisodeRecord,
    EpisodeTask,
    failed_record,
    record_problem,
)
from riskenv.episodes.video import captioned, title_card
from riskenv.sim.overlays import Shape

BLAS_THREAD_VARIABLES: tuple[str, ...] = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
)
"""Thread-count variables of the BLAS libraries, pinned to 1 in worker processes."""


class StopEpisode(BaseException):
    """Raised by the harness itself to end an episode (an alarm that rang twice); never
    recorded as the policy's error, unlike any other exception."""


def run_episode(
    task: EpisodeTask, on_frame: Callable[[np.ndarray], None] | None = None
) -> EpisodeOutcome:
    """Run ``task`` to the end; an exception becomes a failed record, never propagates.

    ``on_frame`` receives every (H, W, 3) frame when ``task.render_mode == "rgb_array"``.
    """
    env: RiskNavEnv | None = None
    start: tuple[Shape, ...] = ()
    predicted: list[tuple[int, Predictions]] = []
    try:
        env = RiskNavEnv(task.scenario, render_mode=task.render_mode)
        alpha = {} if task.alpha is None else {"alpha": task.alpha}
        policy = registry.make(task.policy, **dict(task.options), **alpha)
        start = _closed_loop(env, policy, task, on_frame, predicted)
        record = _record(task, env, policy)
        return EpisodeOutcome(record, env.recorder.trajectory(), start, tuple(predicted))
    except (KeyboardInterrupt, GeneratorExit, StopEpisode):  # the harness's own: pass on
        raise
    except BaseException as err:  # sys.exit or any BaseException of a policy: its episode only
        trajectory = _partial_trajectory(env)
        return EpisodeOutcome(failed_record(task, err), trajectory, start)
    finally:
        if env is not None:
            env.close()


def _closed_loop(
    env: RiskNavEnv,
    policy: Any,
    task: EpisodeTask,
    on_frame: Callable[[np.ndarray], None] | None,
    predicted: list[tuple[int, Predictions]],
) -> tuple[Shape, ...]:
    """reset, then act and step until no agent is left; returns the first overlays.
    With ``task.predictions``, appends (step, predictions) of every act to ``predicted``."""
    obs, _ = env.reset(seed=task.seed)
    policy.reset(env, task.seed)
    frames = task.render_mode == "rgb_array" and on_frame is not None
    if frames:
        first = env.render()
        card = title_card(first.shape, task)
        for _ in range(env.metadata["render_fps"]):  # one second between episodes
            on_frame(card)
        on_frame(captioned(first, task, env))
    start: tuple[Shape, ...] | None = None
    while env.agents:
        # The env returns observations for the agents that just finished too (PettingZoo);
        # a policy acts for the live ones only.
        actions = policy.act({a: obs[a] for a in env.agents})
        if task.predictions:
            predicted.append((env.simulation.steps, obstacle_predictions(policy, task.name)))
        if start is None:
            start = tuple(overlays(policy))
        if task.render_mode is not None:
            env.set_overlays(overlays(policy))
        obs, *_ = env.step(actions)
        if frames:
            on_frame(captioned(env.render(), task, env))
    return start or ()


def _record(task: EpisodeTask, env: RiskNavEnv, policy: Any) -> EpisodeRecord:
    metrics = env.episode_metrics()
    info = statistics(policy)
    times = np.asarray(info.get("solve_times_s", ()), dtype=float)
    if times.size and not (np.isfinite(times).all() and (times >= 0).all()):
        bad = float(times[~(np.isfinite(times) & (times >= 0))][0])
        raise ValueError(
            f"policy {task.policy!r}: statistics() gave a solve time of {bad!r} s; "
            "solve_times_s must be finite numbers >= 0"
        )
    values = columns.read_episode(metrics, info)
    record = EpisodeRecord(
        policy=task.name,
        alpha=task.alpha,
        scenario=task.scenario.name,
        seed=task.seed,
        success=bool(metrics.success) and values["solver_failures"] == 0,
        **values,
    )
    if (problem := record_problem(record)) is not None:  # before it is written anywhere
        raise ValueError(f"policy {task.policy!r}: its statistics() cannot be recorded: {problem}")
    return record


def _partial_trajectory(env: RiskNavEnv | None) -> dict[str, np.ndarray] | None:
    """The ground truth up to the failure, if the episode got as far as a reset."""
    if env is None or env.simulation.world is None:
        return None
    try:
        return env.recorder.trajectory()
    except Exception:  # a recorder left half-reset by the failure: keep the record only
        return None


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run BLAS on one thread inside the block: in this process if threadpoolctl is
    installed, and in processes started inside it (:data:`BLAS_THREAD_VARIABLES` set to
    1 unless already set, read when BLAS loads at spawn). Restored after.

    Why: multi-threaded OpenBLAS slows the MPC's small solves many times over (seen on
    2 cores: 1.4 ms → 6–80 ms per solve in one process, → 150 ms with 2 workers), and
    one thread everywhere keeps ``workers=1`` and ``workers=N`` numerically alike.
    """
    saved = {name: os.environ.get(name) for name in BLAS_THREAD_VARIABLES}
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    limits = threadpool_limits(limits=1, user_api="blas")
    try:
        with limits:
            yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
