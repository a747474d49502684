"""One evaluation episode, and the aggregation of episodes into a table row (paper §3.6).

:func:`run_episode` is the closed loop every controller is judged by: a fresh
environment and a fresh policy per episode, so that an episode depends only on its
:class:`EpisodeTask` (and runs the same in any worker process). It is module-level and
takes plain, picklable data, so a spawned process pool or a Ray task can call it
(:mod:`riskenv.backends`).

:func:`aggregate` turns the episodes of one (policy, α, scenario) into a row: the
success rate and the NaN-aware mean of every numeric column, with a Student-t 95%
half-width when there are several episodes.
"""

from __future__ import annotations

import math
import os
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, make_dataclass
from typing import Any

import numpy as np
from scipy import stats
from threadpoolctl import threadpool_limits

from riskenv import columns, registry
from riskenv.checks import is_integer, is_number
from riskenv.env import RiskNavEnv
from riskenv.overlays import Shape
from riskenv.policy import Predictions, obstacle_predictions, overlays, statistics
from riskenv.render import caption, title_card
from riskenv.scenario import Scenario

NUMERIC_COLUMNS: tuple[str, ...] = columns.KEYS
"""The per-episode numbers a row averages, from the metric spec (:mod:`riskenv.columns`):
the paper's columns in its order, then the collisions (in all and by kind), solver
failures, safety interventions and the mean path length of a robot."""

BLAS_THREAD_VARIABLES: tuple[str, ...] = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
)
"""Thread-count variables of the BLAS libraries, pinned to 1 in worker processes."""

ROW_KEYS: tuple[str, ...] = (
    "policy",
    "alpha",
    "scenario",
    "episodes",
    "success_rate",
    *NUMERIC_COLUMNS,
)
"""Keys of every row; rows over several episodes add ``<column>_ci95`` per numeric column."""


def check_alpha(alpha: Any) -> float:
    """``alpha`` as a float if it lies in the open interval (0, 1), else ``ValueError``."""
    if not (is_number(alpha) and 0 < alpha < 1):
        raise ValueError(f"alpha must lie in (0, 1), got {alpha!r}")
    return float(alpha)


def check_count(name: str, value: Any, low: int = 1) -> int:
    """``value`` as an int if it is an integer >= ``low``, else ``ValueError``."""
    if not is_integer(value) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class EpisodeTask:
    """Everything one episode depends on; plain data, so it can go to another process.

    policy: a registered name or ``"package.module:ClassName"`` (see :mod:`riskenv.registry`).
    alpha: the risk coefficient α passed as ``alpha=`` to the policy, or ``None`` for a
        policy that takes no α.
    scenario: the scenario, overrides already applied.
    seed: the seed of ``env.reset`` and ``policy.reset``.
    render_mode: ``None``, ``"human"`` or ``"rgb_array"`` (frames go to ``on_frame``).
    options: keyword options of ``registry.make(policy, **options)``, as (key, value)
        pairs (e.g. ``(("horizon", 8),)`` from a sweep file).
    label: the row's name for the policy, recorded as the record's ``policy``; ``""``
        means ``policy`` itself (a sweep names ``mpc`` with options ``mpc[horizon=8]``).
    predictions: also collect the policy's obstacle predictions after every ``act``
        (:func:`riskenv.policy.obstacle_predictions`, for :mod:`riskenv.calibrate`).
    """

    policy: str
    alpha: float | None
    scenario: Scenario
    seed: int
    render_mode: str | None = None
    options: tuple[tuple[str, Any], ...] = ()
    label: str = ""
    predictions: bool = False

    @property
    def name(self) -> str:
        """The policy's name in records and rows: ``label``, else ``policy``."""
        return self.label or self.policy

    @property
    def key(self) -> tuple[str, float | None, str, int]:
        """(policy name, α, scenario name, seed): what identifies the episode in a dataset."""
        return (self.name, self.alpha, self.scenario.name, self.seed)


def _record_doc() -> str:
    described = "\n".join(f"    {c.key}: {c.doc}." for c in columns.COLUMNS)
    return (
        "One episode's columns; ``nan`` where undefined (e.g. time to finish of a failure).\n\n"
        "    success: the environment's success (every robot arrived, no collision), no\n"
        "        solver failure, and no exception.\n"
        f"{described}\n"
        '    error: ``"ExceptionType: message"`` if the episode raised, else ``""``; every\n'
        "        number is then ``nan``.\n\n"
        "    The numbers are the columns of :data:`riskenv.columns.COLUMNS`, in order, each\n"
        "    ``nan`` unless given.\n"
    )


class _RecordMethods:
    def as_dict(self) -> dict[str, Any]:
        """A plain dict in field order."""
        return asdict(self)  # type: ignore[call-overload]

    @property
    def key(self) -> tuple[str, float | None, str, int]:
        """(policy, α, scenario, seed), as :attr:`EpisodeTask.key`."""
        return (self.policy, self.alpha, self.scenario, self.seed)  # type: ignore[attr-defined]


# The fields come from the metric spec, so that a new column is one entry there.
EpisodeRecord = make_dataclass(
    "EpisodeRecord",
    [
        ("policy", str),
        ("alpha", "float | None"),
        ("scenario", str),
        ("seed", int),
        ("success", bool),
        *((c.key, float, field(default=math.nan)) for c in columns.COLUMNS),
        ("error", str, field(default="")),
    ],
    bases=(_RecordMethods,),
    frozen=True,
    namespace={"__doc__": _record_doc()},
)
EpisodeRecord.__module__ = __name__  # pickled by reference, for worker processes


@dataclass(frozen=True)
class EpisodeOutcome:
    """An episode's record, its ground-truth trajectory and the shapes offered at the start.

    trajectory: :meth:`riskenv.metrics.EpisodeRecorder.trajectory` arrays, ``None`` if
        the episode raised before the environment was reset.
    start_overlays: what :func:`riskenv.policy.overlays` returned after the first
        ``act`` (the inflated safety discs of paper Fig. 2).
    predictions: with ``task.predictions``, per ``act`` the control step t it acted at
        and the policy's :data:`~riskenv.policy.Predictions`; else empty.
    """

    record: EpisodeRecord
    trajectory: dict[str, np.ndarray] | None = None
    start_overlays: tuple[Shape, ...] = field(default_factory=tuple)
    predictions: tuple[tuple[int, Predictions], ...] = ()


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
    except (Exception, SystemExit) as err:  # a policy calling sys.exit fails its episode only
        trajectory = _partial_trajectory(env)
        return EpisodeOutcome(_failed(task, err), trajectory, start)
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
        card = title_card(first.shape, title_lines(task))
        for _ in range(env.metadata["render_fps"]):  # one second between episodes
            on_frame(card)
        on_frame(_captioned(first, task, env))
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
            on_frame(_captioned(env.render(), task, env))
    return start or ()


def title_lines(task: EpisodeTask) -> list[str]:
    """The title card of an episode in a video: the row, then scenario and seed."""
    alpha = "" if task.alpha is None else f", α {task.alpha:g}"
    return [f"{task.name}{alpha}", f"{task.scenario.name}, seed {task.seed}"]


def frame_caption(task: EpisodeTask, time_s: float, collisions: int) -> str:
    """``mpc · α 0.95 · seed 7 · t 3.2 s · 1 collision``: what every video frame says."""
    alpha = "" if task.alpha is None else f" · α {task.alpha:g}"
    plural = "" if collisions == 1 else "s"
    return (
        f"{task.name}{alpha} · seed {task.seed} · t {time_s:.1f} s · {collisions} collision{plural}"
    )


def _captioned(image: np.ndarray, task: EpisodeTask, env: RiskNavEnv) -> np.ndarray:
    return caption(image, frame_caption(task, env.simulation.world.time, len(env.recorder.events)))


def _record(task: EpisodeTask, env: RiskNavEnv, policy: Any) -> EpisodeRecord:
    metrics = env.episode_metrics()
    info = statistics(policy)
    values = columns.read_episode(metrics, info)
    return EpisodeRecord(
        policy=task.name,
        alpha=task.alpha,
        scenario=task.scenario.name,
        seed=task.seed,
        success=bool(metrics.success) and values["solver_failures"] == 0,
        **values,
    )


def _failed(task: EpisodeTask, err: BaseException) -> EpisodeRecord:
    where = traceback.extract_tb(err.__traceback__)[-1:] if err.__traceback__ else []
    at = f" (at {where[0].filename}:{where[0].lineno})" if where else ""
    error = " ".join(f"{type(err).__name__}: {err}{at}".split())  # one line, for the CSV
    return EpisodeRecord(task.name, task.alpha, task.scenario.name, task.seed, False, error=error)


def failed_outcome(task: EpisodeTask, err: BaseException) -> EpisodeOutcome:
    """The outcome of an episode that could not run at all (e.g. a worker process died)."""
    return EpisodeOutcome(_failed(task, err))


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


def group_records(
    episodes: Iterable[EpisodeOutcome | EpisodeRecord],
) -> list[list[EpisodeRecord]]:
    """The records (of outcomes, or records themselves) grouped by (policy, α,
    scenario), groups and records in the order given."""
    groups: dict[tuple[Any, ...], list[EpisodeRecord]] = {}
    for episode in episodes:
        r = episode.record if isinstance(episode, EpisodeOutcome) else episode
        groups.setdefault((r.policy, r.alpha, r.scenario), []).append(r)
    return list(groups.values())


# ------------------------------------------------------------------------ aggregation


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """NaN-aware mean and Student-t 95% half-width of ``values``.

    NaN values (a failed episode's time to finish, a policy without solve times) are
    left out; the half-width is ``nan`` with fewer than two values left, the mean with
    none. Half-width = t₀.₉₇₅(k−1) · s / √k, with s the sample standard deviation.
    """
    x = np.asarray(values, dtype=float)
    x = x[~np.isnan(x)]
    if x.size == 0:
        return math.nan, math.nan
    mean = float(x.mean())
    if x.size < 2:
        return mean, math.nan
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return mean, float(half)


def aggregate(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """One row (keys :data:`ROW_KEYS`, plus ``*_ci95`` when there are several episodes).

    ``success_rate`` counts failed and crashed episodes as failures; every other number
    is the NaN-aware mean over episodes (:func:`mean_ci95`), so e.g. the time to finish
    averages the successful episodes only. Solve times are means of per-episode values.
    """
    if not records:
        raise ValueError("aggregate() needs at least one episode record")
    first = records[0]
    row: dict[str, Any] = {
        "policy": first.policy,
        "alpha": first.alpha,
        "scenario": first.scenario,
        "episodes": len(records),
        "success_rate": sum(r.success for r in records) / len(records),
    }
    for column in NUMERIC_COLUMNS:
        mean, half = mean_ci95([getattr(r, column) for r in records])
        row[column] = mean
        if len(records) > 1:
            row[f"{column}_ci95"] = half
    return row
