"""Where episodes run: this process, a local process pool, or Ray tasks.

A backend runs a list of :class:`~riskenv.episodes.records.EpisodeTask` and hands each outcome,
with the task's index, to a callback as soon as the episode finishes, so that the
harness writes it down at once. An episode depends only on its task
(:func:`~riskenv.episodes.loop.run_episode`), so every backend and worker count gives the
same outcomes, bar the solve times. BLAS runs on one thread everywhere
(:func:`~riskenv.episodes.loop.one_blas_thread`).

``local``, one worker
    In this process, in task order; the only backend that renders or records a video
    (imageio, every episode into one file). A policy that kills the process kills the
    run (``os._exit`` is caught: :mod:`riskenv.backends.alarm`). The episode timeout is
    a ``SIGALRM`` (main thread only, :mod:`riskenv.backends.alarm`): it stops Python code
    and sleeps, but not a C call that never returns; for such policies use 2 or more
    workers, whose timeout kills the process. Ctrl-C and SIGTERM still end such a run
    within seconds (:mod:`riskenv.backends.watchdog`), losing only the stuck episode.
``local``, N workers
    :class:`riskenv.backends.pool.Pool`: N fresh worker processes
    (``python -m riskenv.backends.worker``,
    no re-import of ``__main__``, so any script, ``python -c``, stdin or a notebook
    works), one episode each at a time. An episode past the timeout is recorded as
    :class:`EpisodeTimeout` and its worker replaced; a worker that dies is retried once,
    then recorded as :class:`WorkerDied`; a row whose episodes kill their process every
    time has its remaining episodes recorded without being run. On Linux the workers
    end with the harness even when it is killed (SIGKILL).
``ray``
    One Ray task per episode, ``max_retries=1``: a task whose worker dies is retried
    once by Ray, then recorded as failed (:class:`WorkerDied`; other Ray errors are
    recorded as themselves); a task past the timeout (counted from its submission, at
    most one task per CPU in flight) is cancelled and recorded as :class:`EpisodeTimeout`.
    It runs on the cluster at ``address`` (which must answer a TCP connection within
    :data:`RAY_CONNECT_TIMEOUT_S`, else :class:`BackendUnavailable`); else on
    the Ray this process has already initialised; else on a new local Ray started for
    the run (``ray.init(address="local")``, also for ``address="local"``: never a
    cluster that ``RAY_ADDRESS`` or ``ray start`` names) with ``workers`` CPUs
    (default: all), shut down afterwards and watched by :mod:`riskenv.backends.reaper`
    (Linux), which kills its processes if this one is killed; SIGTERM keeps this
    process's handler (not Ray's). Tasks get
    :data:`~riskenv.episodes.loop.BLAS_THREAD_VARIABLES` = 1 and this process's code
    directories (the working directory, a script's, the tests') on ``PYTHONPATH``
    (runtime_env env_vars), so that ``module:Class`` policies import as in a spawned
    process; on other machines of a cluster they must be installed.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any, Protocol

from tqdm import tqdm

from riskenv.backends.alarm import timed_episode
from riskenv.backends.pool import (
    EpisodeTimeout,
    Finished,
    Pool,
    WorkerDied,
    code_paths,
    timeout_error,
)
from riskenv.backends.reaper import marking
from riskenv.backends.reaper import start as start_reaper
from riskenv.backends.watchdog import signals_end_stuck_episodes
from riskenv.episodes.loop import BLAS_THREAD_VARIABLES, one_blas_thread, run_episode
from riskenv.episodes.records import EpisodeOutcome, EpisodeTask, failed_outcome

__all__ = ["EpisodeTimeout", "WorkerDied", "code_paths", "start_reaper"]  # re-exported

BACKENDS: tuple[str, ...] = ("local", "ray")
RAY_HINT = "pip install 'riskenv[ray]'"
VIDEO_HINT = "install imageio: pip install 'riskenv[video]'"

DEFAULT_EPISODE_TIMEOUT_S = 600.0
"""The default episode timeout (s); ``None`` or 0 means no limit."""
RAY_CONNECT_TIMEOUT_S = 10.0
"""How long the Ray address may take to accept a TCP connection (s)."""


class BackendUnavailable(ValueError):
    """The backend cannot run anything (an unreachable Ray address)."""


class Backend(Protocol):
    """Runs episodes somewhere; see the module docstring."""

    def run(self, tasks: Iterable[EpisodeTask], finished: Finished) -> None:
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
    timeout: float | None = None,
) -> Backend:
    """The backend ``name`` (:data:`BACKENDS`); ``ValueError`` or ``ImportError`` (Ray
    missing) naming the fix. ``workers``: processes (local, default 1) or the CPUs of
    a local Ray started for the run (default: the machine's); not with ``address``.
    ``video``: a file the local backend records every episode into at ``fps``.
    ``timeout``: the episode timeout in seconds (``None``: none)."""
    if name == "local":
        if address is not None:
            raise ValueError(f"address {address!r} needs the ray backend, not 'local'")
        return LocalBackend(workers or 1, video, fps, timeout)
    if name == "ray":
        if video is not None:
            raise ValueError("video needs the local backend, not 'ray'")
        if address not in (None, "local") and workers is not None:
            raise ValueError(
                f"workers={workers} sets the CPUs of a Ray started for the run; "
                f"with address {address!r} the cluster's CPUs are used"
            )
        require_ray()
        return RayBackend(address, workers, timeout)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {name!r}")


def run_tasks(
    backend: Backend,
    tasks: Iterable[EpisodeTask],
    finished: Callable[[EpisodeOutcome], Any],
    *,
    progress: bool = False,
    skipped: int = 0,
    total: int | None = None,
    keep: Callable[[EpisodeOutcome], EpisodeOutcome] | None = None,
) -> list[EpisodeOutcome]:
    """Run ``tasks`` (read lazily) on ``backend`` under one tqdm bar on stderr
    (``progress``, with more than one episode of ``total``, default ``len(tasks)`` +
    ``skipped``; ``skipped`` episodes count as done), calling ``finished`` with each
    outcome as it ends; returns the outcomes in task order, each as ``keep`` returns it
    (e.g. without its trajectory, once written to disk)."""
    found: dict[int, EpisodeOutcome] = {}
    if total is None:
        tasks = list(tasks)
        total = len(tasks) + skipped
    bar = tqdm(total=total, initial=skipped, desc="episodes", unit="ep", file=sys.stderr,
               disable=not progress or total < 2)  # fmt: skip

    def done(i: int, outcome: EpisodeOutcome) -> None:
        finished(outcome)
        found[i] = keep(outcome) if keep is not None else outcome
        bar.update()

    try:
        backend.run(tasks, done)
    finally:
        bar.close()
    return [found[i] for i in sorted(found)]


# ------------------------------------------------------------------------------ local


@dataclass(frozen=True)
class LocalBackend:
    """This process (``workers == 1``) or a :class:`~riskenv.backends.pool.Pool` of processes."""

    workers: int = 1
    video: str | os.PathLike[str] | None = None
    fps: int = 5
    timeout: float | None = None

    def run(self, tasks: Iterable[EpisodeTask], finished: Finished) -> None:
        with one_blas_thread():  # workers inherit the pinned variables
            if self.workers == 1:
                self._here(tasks, finished)
            else:
                Pool(self.workers, self.timeout, finished).run(tasks)

    def _here(self, tasks: Iterable[EpisodeTask], finished: Finished) -> None:
        """In this process, frames to the video writer if there is one."""
        writer = None
        if self.video is not None:
            writer = require_imageio().get_writer(os.fspath(self.video), fps=self.fps)
        try:
            with signals_end_stuck_episodes():
                for i, task in enumerate(tasks):
                    finished(i, timed_episode(task, writer.append_data if writer else None,
                                              self.timeout))  # fmt: skip
        finally:
            if writer is not None:
                writer.close()


# -------------------------------------------------------------------------------- Ray


@dataclass(frozen=True)
class RayBackend:
    """One Ray task per episode; see the module docstring."""

    address: str | None = None
    workers: int | None = None
    timeout: float | None = None

    def run(self, tasks: Iterable[EpisodeTask], finished: Finished) -> None:
        ray = require_ray()
        local = self.address in (None, "local") and not ray.is_initialized()
        reaper = start_reaper() if local else None  # before ray.init: it watches it too
        try:
            with marking() if local else nullcontext(), _own_sigterm():
                started = self._connect(ray)
            try:
                _run_ray_tasks(ray, tasks, finished, self.timeout)
            finally:
                if started:
                    ray.shutdown()
        finally:
            if reaper is not None:
                reaper.kill()
                reaper.wait()

    def _connect(self, ray: Any) -> bool:
        """Connect unless this process already has; whether we did (and must disconnect)."""
        if ray.is_initialized():
            return False
        quiet = {"logging_level": logging.WARNING}
        if self.address in (None, "local"):  # a new Ray, even if RAY_ADDRESS or another is set
            if os.environ.get("RAY_ADDRESS"):
                named = os.environ["RAY_ADDRESS"]
                print(f"RAY_ADDRESS={named} is not used: without --address the run starts "
                      "a local Ray of its own", file=sys.stderr)  # fmt: skip
            ray.init(address="local", num_cpus=self.workers, include_dashboard=False, **quiet)
        else:
            check_reachable(self.address)
            ray.init(address=self.address, **quiet)
        return True


@contextmanager
def _own_sigterm() -> Iterator[None]:
    """Keep this process's SIGTERM handler across ``ray.init``, which installs Ray's
    (drain the node for up to 30 s, then exit 1), so that SIGTERM still stops the run
    as the caller chose (the CLI: exit 143, keeping the finished episodes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def check_reachable(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """:class:`BackendUnavailable` unless ``address`` (``host:port`` or
    ``ray://host:port``; ``auto`` and ``local`` are left to Ray) accepts a TCP
    connection within ``timeout`` s, so that a wrong address fails in seconds."""
    if address in ("auto", "local"):
        return
    where = address.removeprefix("ray://")
    host, _, port = where.rpartition(":")
    if not host or not port.isdigit():
        raise BackendUnavailable(
            f"Ray address must be host:port or ray://host:port, got {address!r}"
        )
    try:
        conn = socket.create_connection((host, int(port)), timeout=timeout)
    except OSError as err:
        raise BackendUnavailable(
            f"cannot reach the Ray cluster at {address!r} within {timeout:g} s: {err}"
        ) from None
    with conn:
        speaks = _speaks_grpc(conn)
    if not speaks:
        raise BackendUnavailable(
            f"{address!r} accepts a connection but does not answer as a Ray cluster does "
            f"(gRPC over HTTP/2) within {timeout:g} s: is it the address of Ray's head "
            "node (ray start --head prints it)?"
        )


HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
"""The HTTP/2 client preface and an empty SETTINGS frame: what a gRPC client sends first."""


def _speaks_grpc(conn: socket.socket) -> bool:
    """Whether the server on ``conn`` answers the HTTP/2 preface with a SETTINGS frame,
    as every gRPC server (Ray's GCS, the Ray client server) does; ``False`` for one
    that stays silent, closes, or answers otherwise (an HTTP/1 server, not Ray)."""
    head = b""
    try:
        conn.sendall(HTTP2_PREFACE)
        while len(head) < 9:
            chunk = conn.recv(9 - len(head))
            if not chunk:
                return False
            head += chunk
    except OSError:  # silent past the timeout, or it reset the connection
        return False
    return head[3] == 4  # the frame type: SETTINGS


def ray_episode(task: EpisodeTask) -> EpisodeOutcome:
    """:func:`~riskenv.episodes.loop.run_episode` with BLAS on one thread (a Ray task)."""
    with one_blas_thread():
        return run_episode(task)


def ray_runtime_env() -> dict[str, Any]:
    """The tasks' runtime_env: BLAS on one thread, this process's code on PYTHONPATH."""
    env = {name: os.environ.get(name, "1") for name in BLAS_THREAD_VARIABLES}
    paths = code_paths()
    if paths:
        env["PYTHONPATH"] = os.pathsep.join(paths)
    return {"env_vars": env}


def _run_ray_tasks(
    ray: Any, tasks: Iterable[EpisodeTask], finished: Finished, timeout: float | None = None
) -> None:
    """Submit up to twice the cluster's CPUs at a time (once with a ``timeout``); hand
    on each result as it comes; cancel a task past its ``timeout``."""
    remote = ray.remote(ray_episode).options(
        num_cpus=1, max_retries=1, retry_exceptions=True, runtime_env=ray_runtime_env()
    )
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    window = cpus if timeout else 2 * cpus
    source = iter(enumerate(tasks))
    flying: dict[Any, tuple[int, EpisodeTask, float]] = {}
    try:
        while True:
            while len(flying) < window and (item := next(source, None)) is not None:
                deadline = time.monotonic() + timeout if timeout else float("inf")
                flying[remote.remote(item[1])] = (*item, deadline)
            if not flying:
                return
            soonest = min(d for *_, d in flying.values())
            left = None if soonest == float("inf") else max(0.0, soonest - time.monotonic())
            bounded = {} if left is None else {"timeout": left}
            done, _ = ray.wait(list(flying), num_returns=1, **bounded)
            for ref in done:
                i, task, _ = flying.pop(ref)
                finished(i, _ray_outcome(ray, ref, task))
            now = time.monotonic()
            for ref in [r for r, (*_, d) in flying.items() if d <= now]:
                i, task, _ = flying.pop(ref)
                ray.cancel(ref, force=True)
                finished(i, failed_outcome(task, timeout_error(timeout or 0.0)))
    except BaseException:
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
