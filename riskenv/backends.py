"""Where episodes run: this process, a local process pool, or Ray tasks.

A backend runs a list of :class:`~riskenv.episodes.EpisodeTask` and hands each outcome,
with the task's index, to a callback as soon as the episode finishes, so that the
harness writes it down at once. An episode depends only on its task
(:func:`~riskenv.episodes.run_episode`), so every backend and worker count gives the
same outcomes, bar the solve times. BLAS runs on one thread everywhere
(:func:`~riskenv.episodes.one_blas_thread`).

``local``, one worker
    In this process, in task order; the only backend that renders or records a video
    (imageio, every episode into one file).
    A policy that kills the process kills the run.
``local``, N workers
    A ``ProcessPoolExecutor`` of N spawned processes, fed 2N tasks at a time. A process
    that dies breaks the pool and takes the episodes in flight with it: each of them
    is run once more, alone in a fresh process, and if that process dies too the
    episode is recorded as failed (:class:`WorkerDied`); the others go on in a new pool.
    If every one of them dies alone too, processes cannot run these episodes at all
    (a crash on import, a ``__main__`` a child cannot import): the episodes left are
    recorded as failed without being run, rather than killing a process each. On
    Linux the workers end with the harness even when it is killed (SIGKILL).
``ray``
    One Ray task per episode, ``max_retries=1``: a task whose worker dies is retried
    once by Ray, then recorded as failed (:class:`WorkerDied`; other Ray errors are
    recorded as themselves). It runs on the cluster at ``address``; else on
    the Ray this process has already initialised; else on a local Ray started for the
    run with ``workers`` CPUs (default: all), shut down afterwards. Tasks get
    :data:`~riskenv.episodes.BLAS_THREAD_VARIABLES` = 1 and this process's code
    directories (the working directory, a script's, the tests') on ``PYTHONPATH``
    (runtime_env env_vars), so that ``module:Class`` policies import as in a spawned
    process; on other machines of a cluster they must be installed.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol

from tqdm import tqdm

from riskenv.episodes import (
    BLAS_THREAD_VARIABLES,
    EpisodeOutcome,
    EpisodeTask,
    failed_outcome,
    one_blas_thread,
    run_episode,
)

BACKENDS: tuple[str, ...] = ("local", "ray")
RAY_HINT = "pip install 'riskenv[ray]'"
VIDEO_HINT = "install imageio: pip install 'riskenv[video]'"

Finished = Callable[[int, EpisodeOutcome], Any]
"""Called with (task index, outcome) as each episode finishes."""


class WorkerDied(RuntimeError):
    """The process running an episode died, and again when the episode was retried."""


class Backend(Protocol):
    """Runs episodes somewhere; see the module docstring."""

    def run(self, tasks: Sequence[EpisodeTask], finished: Finished) -> None:
        """Run every task, calling ``finished(index, outcome)`` as each one ends."""


def require_ray() -> Any:
    """The ``ray`` module, or ``ImportError`` with the command that installs it."""
    try:
        import ray
    except ImportError as err:
        raise ImportError(f"the ray backend needs Ray: {RAY_HINT}") from err
    return ray


def require_imageio() -> Any:
    """The ``imageio.v2`` module, or ``ImportError`` naming the extra to install."""
    try:
        import imageio.v2 as imageio
    except ImportError as err:
        raise ImportError(f"--video needs imageio; {VIDEO_HINT}") from err
    return imageio


def make_backend(
    name: str = "local",
    workers: int | None = None,
    address: str | None = None,
    video: str | os.PathLike[str] | None = None,
    fps: int = 5,
) -> Backend:
    """The backend ``name`` (:data:`BACKENDS`); ``ValueError`` or ``ImportError`` (Ray
    missing) naming the fix. ``workers``: processes (local, default 1) or the CPUs of
    a local Ray started for the run (default: the machine's); not with ``address``.
    ``video``: a file the local backend records every episode into at ``fps``."""
    if name == "local":
        if address is not None:
            raise ValueError(f"address {address!r} needs the ray backend, not 'local'")
        return LocalBackend(workers or 1, video, fps)
    if name == "ray":
        if video is not None:
            raise ValueError("video needs the local backend, not 'ray'")
        if address is not None and workers is not None:
            raise ValueError(
                f"workers={workers} sets the CPUs of a Ray started for the run; "
                f"with address {address!r} the cluster's CPUs are used"
            )
        require_ray()
        return RayBackend(address, workers)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {name!r}")


def run_tasks(
    backend: Backend,
    tasks: Sequence[EpisodeTask],
    finished: Callable[[EpisodeOutcome], Any],
    *,
    progress: bool = False,
    skipped: int = 0,
) -> list[EpisodeOutcome]:
    """Run ``tasks`` on ``backend`` under one tqdm bar on stderr (``progress``, with more
    than one episode; ``skipped`` episodes count as done), calling ``finished`` with
    each outcome as it ends; returns the outcomes in task order."""
    found: dict[int, EpisodeOutcome] = {}
    total = len(tasks) + skipped
    bar = tqdm(total=total, initial=skipped, desc="episodes", unit="ep", file=sys.stderr,
               disable=not progress or total < 2)  # fmt: skip

    def done(i: int, outcome: EpisodeOutcome) -> None:
        found[i] = outcome
        finished(outcome)
        bar.update()

    try:
        backend.run(tasks, done)
    finally:
        bar.close()
    return [found[i] for i in sorted(found)]


# ------------------------------------------------------------------------------ local


@dataclass(frozen=True)
class LocalBackend:
    """This process (``workers == 1``) or a pool of spawned processes."""

    workers: int = 1
    video: str | os.PathLike[str] | None = None
    fps: int = 5

    def run(self, tasks: Sequence[EpisodeTask], finished: Finished) -> None:
        with one_blas_thread():  # spawned workers inherit the pinned variables
            if self.workers == 1:
                self._here(tasks, finished)
                return
            queue = deque(range(len(tasks)))
            while queue:
                suspects = _pool_pass(tasks, queue, self.workers, finished)
                survivors = _retry_alone(tasks, suspects, finished)
                if len(suspects) > 1 and survivors == 0:  # no process lives through any
                    _give_up(tasks, queue, suspects, finished)

    def _here(self, tasks: Sequence[EpisodeTask], finished: Finished) -> None:
        """In this process, frames to the video writer if there is one."""
        writer = None
        if self.video is not None:
            writer = require_imageio().get_writer(os.fspath(self.video), fps=self.fps)
        try:
            for i, task in enumerate(tasks):
                finished(i, run_episode(task, writer.append_data if writer else None))
        finally:
            if writer is not None:
                writer.close()


def _spawn_pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("spawn"),
        initializer=die_with_parent, initargs=(os.getpid(),),
    )  # fmt: skip


def die_with_parent(parent: int) -> None:
    """In a pool worker: ask Linux to send SIGTERM when the harness dies, so that a
    harness killed with SIGKILL leaves no workers running episodes for nobody (the
    pool's own shutdown covers every other exit). Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:  # pragma: no cover
        return  # refused: a killed harness's workers end after the episode in hand
    if os.getppid() != parent:  # the harness died before the request took effect
        os._exit(1)


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _result(future: Future[EpisodeOutcome], task: EpisodeTask) -> EpisodeOutcome | None:
    """The future's outcome; ``None`` if its process died (the pool broke)."""
    try:
        return future.result()
    except BrokenProcessPool:
        return None
    except (Exception, SystemExit) as err:  # the task or its result did not pickle
        return failed_outcome(task, err)


def _pool_pass(
    tasks: Sequence[EpisodeTask], queue: deque[int], workers: int, finished: Finished
) -> list[int]:
    """Run tasks from ``queue`` in one pool until it is empty or the pool breaks; returns
    the indices that were in flight when it broke (the rest stay in ``queue``)."""
    suspects: list[int] = []
    with _spawn_pool(min(workers, len(queue))) as pool:
        flying: dict[Future[EpisodeOutcome], int] = {}
        try:
            while True:
                while queue and not suspects and len(flying) < 2 * workers:
                    try:
                        future = pool.submit(run_episode, tasks[queue[0]])
                    except BrokenProcessPool:
                        break
                    flying[future] = queue.popleft()
                if not flying:
                    return suspects
                done, _ = wait(flying, return_when=FIRST_COMPLETED)
                for future in done:
                    i = flying.pop(future)
                    outcome = _result(future, tasks[i])
                    if outcome is None:
                        suspects.append(i)
                    else:
                        finished(i, outcome)
        except KeyboardInterrupt:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _retry_alone(tasks: Sequence[EpisodeTask], suspects: list[int], finished: Finished) -> int:
    """Run each suspect again alone in a process; a second death is a failed record.
    Returns how many lived through it."""
    pool: ProcessPoolExecutor | None = None
    survivors = 0
    try:
        for i in suspects:
            pool = pool or _spawn_pool(1)
            outcome = _result(pool.submit(run_episode, tasks[i]), tasks[i])
            if outcome is None:
                pool.shutdown()
                pool = None
                died = WorkerDied("the process running this episode died, also when retried")
                outcome = failed_outcome(tasks[i], died)
            else:
                survivors += 1
            finished(i, outcome)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return survivors


def _give_up(
    tasks: Sequence[EpisodeTask], queue: deque[int], suspects: list[int], finished: Finished
) -> None:
    """Record the queued tasks of the suspects' rows (policy, α, scenario) as failed,
    unrun: their processes died on every episode they were given, also alone. Other
    rows go on; if they die the same way (say, ``__main__`` cannot be imported in a
    child), each row is given up after its own first failures."""
    rows = {tasks[i].key[:3] for i in suspects}
    why = WorkerDied(
        f"not run: {len(suspects)} episodes of this row killed their process, also alone"
    )
    keep = deque(i for i in queue if tasks[i].key[:3] not in rows)
    for i in queue:
        if tasks[i].key[:3] in rows:
            finished(i, failed_outcome(tasks[i], why))
    queue.clear()
    queue.extend(keep)


# -------------------------------------------------------------------------------- Ray


@dataclass(frozen=True)
class RayBackend:
    """One Ray task per episode; see the module docstring."""

    address: str | None = None
    workers: int | None = None

    def run(self, tasks: Sequence[EpisodeTask], finished: Finished) -> None:
        if not tasks:
            return
        ray = require_ray()
        started = self._connect(ray)
        try:
            _run_ray_tasks(ray, tasks, finished)
        finally:
            if started:
                ray.shutdown()

    def _connect(self, ray: Any) -> bool:
        """Connect unless this process already has; whether we did (and must disconnect)."""
        if ray.is_initialized():
            return False
        quiet = {"logging_level": logging.WARNING}
        if self.address is not None:
            ray.init(address=self.address, **quiet)
        else:
            ray.init(num_cpus=self.workers, include_dashboard=False, **quiet)
        return True


def ray_episode(task: EpisodeTask) -> EpisodeOutcome:
    """:func:`~riskenv.episodes.run_episode` with BLAS on one thread (a Ray task)."""
    with one_blas_thread():
        return run_episode(task)


def ray_runtime_env() -> dict[str, Any]:
    """The tasks' runtime_env: BLAS on one thread, this process's code on PYTHONPATH."""
    env = {name: os.environ.get(name, "1") for name in BLAS_THREAD_VARIABLES}
    paths = code_paths()
    if paths:
        env["PYTHONPATH"] = os.pathsep.join(paths)
    return {"env_vars": env}


def code_paths() -> list[str]:
    """The directories of ``sys.path`` outside the interpreter's own (``sys.prefix``):
    what a spawned process inherits and a Ray worker does not."""
    own = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    out: list[str] = []
    for entry in sys.path:
        path = os.path.realpath(entry or os.getcwd())
        inside = any(path == p or path.startswith(p + os.sep) for p in own)
        if os.path.isdir(path) and not inside and path not in out:
            out.append(path)
    return out


def _run_ray_tasks(ray: Any, tasks: Sequence[EpisodeTask], finished: Finished) -> None:
    """Submit up to twice the cluster's CPUs at a time; hand on each result as it comes."""
    remote = ray.remote(ray_episode).options(
        num_cpus=1, max_retries=1, retry_exceptions=True, runtime_env=ray_runtime_env()
    )
    window = 2 * max(1, int(ray.cluster_resources().get("CPU", 1)))
    queue = deque(range(len(tasks)))
    flying: dict[Any, int] = {}
    try:
        while queue or flying:
            while queue and len(flying) < window:
                i = queue.popleft()
                flying[remote.remote(tasks[i])] = i
            done, _ = ray.wait(list(flying), num_returns=1)
            for ref in done:
                i = flying.pop(ref)
                finished(i, _ray_outcome(ray, ref, tasks[i]))
    except KeyboardInterrupt:
        for ref in flying:
            ray.cancel(ref, force=True)
        raise


def _ray_outcome(ray: Any, ref: Any, task: EpisodeTask) -> EpisodeOutcome:
    """The task's outcome; a failed record naming Ray's error when there is none: the
    worker died twice (max_retries=1), as :class:`WorkerDied`, or another Ray error
    (a runtime_env that cannot be set up, an object lost, a cancelled task) as itself."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayError as err:
        deaths = tuple(getattr(ray.exceptions, n) for n in RAY_DEATHS if hasattr(ray.exceptions, n))
        if not (deaths and isinstance(err, deaths)):
            return failed_outcome(task, err)
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        died = WorkerDied(f"the Ray task failed, also when retried: {type(err).__name__}: {first}")
        return failed_outcome(task, died)


RAY_DEATHS = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError")
"""The ``ray.exceptions`` that mean the process running the episode died."""
