"""The local process pool: N worker processes, each running one episode at a time.

Each worker is a fresh interpreter running :mod:`riskenv.backends.worker` (started with
``subprocess``, never forked or spawned from the harness's ``__main__``), so the pool
works the same from a script without an ``if __name__ == "__main__":`` guard, from
``python -c``, stdin or a notebook. Workers get this process's environment, with its
code directories (:func:`code_paths`) on ``PYTHONPATH`` and the working directory, so
``module:Class`` policies import as here. They run in their own session: a Ctrl-C in
the terminal reaches the harness only, which then kills them.

Faults, each recorded as the episode's ``error`` while the run goes on:

* an episode that runs longer than ``timeout`` seconds (counted from when its worker
  received it) is :class:`EpisodeTimeout`: its worker is killed and replaced;
* a worker that dies takes only its own episode with it, which is run once more in a
  fresh worker; a second death is :class:`WorkerDied`;
* once two episodes of a row (policy, α, scenario) have died twice and none of that
  row has finished, the row's remaining episodes are recorded as ``WorkerDied`` without
  being run, rather than killing a process each; other rows go on.

Any exception in the harness (Ctrl-C, SIGTERM) kills every worker before it propagates.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

from riskenv.episodes.records import EpisodeOutcome, EpisodeTask, failed_outcome

Finished = Callable[[int, EpisodeOutcome], Any]
"""Called with (task index, outcome) as each episode finishes."""

STOP_GRACE_S = 5.0
"""How long a worker told to stop may take to exit before it is killed (s)."""


class WorkerDied(RuntimeError):
    """The process running an episode died, and again when the episode was retried."""


class EpisodeTimeout(RuntimeError):
    """The episode ran longer than the episode timeout."""


def timeout_error(timeout: float) -> EpisodeTimeout:
    """The :class:`EpisodeTimeout` of a ``timeout``-second limit."""
    return EpisodeTimeout(
        f"the episode ran longer than the episode timeout of {timeout:g} s "
        "(--episode-timeout); it was stopped"
    )


def code_paths() -> list[str]:
    """The directories of ``sys.path`` outside the interpreter's own (``sys.prefix``):
    what a fresh interpreter would not have on its path by itself."""
    own = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    out: list[str] = []
    for entry in sys.path:
        path = os.path.realpath(entry or os.getcwd())
        inside = any(path == p or path.startswith(p + os.sep) for p in own)
        if os.path.isdir(path) and not inside and path not in out:
            out.append(path)
    return out


def worker_environment() -> dict[str, str]:
    """This process's environment with :func:`code_paths` first on ``PYTHONPATH``."""
    env = dict(os.environ)
    paths = [*code_paths(), *filter(None, env.get("PYTHONPATH", "").split(os.pathsep))]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    return env


@dataclass
class Worker:
    """One worker process, its connection, and the job it runs (index, task, attempt)."""

    process: subprocess.Popen[bytes]
    conn: Connection
    job: tuple[int, EpisodeTask, int] | None = None
    deadline: float = math.inf

    @classmethod
    def start(cls) -> Worker:
        """A fresh ``python -m riskenv.backends.worker`` connected to this process."""
        ours, theirs = multiprocessing.Pipe()
        fd = theirs.fileno()
        process = subprocess.Popen(
            [sys.executable, "-m", "riskenv.backends.worker", str(fd), str(os.getpid())],
            pass_fds=(fd,), stdin=subprocess.DEVNULL, env=worker_environment(),
            start_new_session=True,
        )  # fmt: skip
        theirs.close()
        return cls(process, ours)

    def stop(self, kill: bool = False) -> None:
        """Close the connection (the worker then exits); ``kill``: SIGKILL it at once."""
        self.conn.close()
        if kill:
            self._kill()
        try:
            self.process.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            self._kill()
            self.process.wait()

    def _kill(self) -> None:
        try:  # its own session: the group holds whatever the policy started too
            os.killpg(self.process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            self.process.kill()

    def how_it_ended(self) -> str:
        """'exit code N' or 'signal N' of the process, which has closed its connection."""
        try:
            code = self.process.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            return "connection lost"
        return f"signal {-code}" if code < 0 else f"exit code {code}"


class Pool:
    """Runs tasks on up to ``size`` workers; see the module docstring."""

    def __init__(self, size: int, timeout: float | None, finished: Finished) -> None:
        self.size, self.timeout, self.finished = size, timeout, finished
        self.idle: list[Worker] = []
        self.busy: dict[Connection, Worker] = {}
        self.retry: deque[tuple[int, EpisodeTask]] = deque()
        self.died_twice: Counter[tuple[Any, ...]] = Counter()
        self.lived: set[tuple[Any, ...]] = set()

    def run(self, tasks: Iterable[EpisodeTask]) -> None:
        """Run every task (read lazily), calling ``finished`` as each one ends."""
        source = iter(enumerate(tasks))
        try:
            while True:
                while len(self.busy) < self.size and (job := self._next(source)) is not None:
                    self._dispatch(job)
                if not self.busy:
                    break
                self._wait()
        except BaseException:
            self._close(kill=True)
            raise
        self._close(kill=False)

    def _given_up(self, task: EpisodeTask) -> bool:
        row = task.key[:3]
        return self.died_twice[row] >= 2 and row not in self.lived

    def _next(
        self, source: Iterator[tuple[int, EpisodeTask]]
    ) -> tuple[int, EpisodeTask, int] | None:
        """The next job: a retry first, then the next task; given-up rows are recorded."""
        while True:
            if self.retry:
                (i, task), attempt = self.retry.popleft(), 1
            elif (item := next(source, None)) is not None:
                (i, task), attempt = item, 0
            else:
                return None
            if not self._given_up(task):
                return i, task, attempt
            n = self.died_twice[task.key[:3]]
            why = WorkerDied(
                f"not run: {n} episodes of this row killed their process, also when retried"
            )
            self.finished(i, failed_outcome(task, why))

    def _dispatch(self, job: tuple[int, EpisodeTask, int]) -> None:
        i, task, _ = job
        worker = self.idle.pop() if self.idle else Worker.start()
        try:
            worker.conn.send(task)
        except (OSError, EOFError):  # it died while idle: a fresh one takes the job
            worker.stop(kill=True)
            worker = Worker.start()
            worker.conn.send(task)
        except Exception as err:  # the task does not pickle (an option of the API)
            self.idle.append(worker)
            self.finished(i, failed_outcome(task, err))
            return
        worker.job, worker.deadline = job, math.inf
        self.busy[worker.conn] = worker

    def _wait(self) -> None:
        """Wait for a message, a death or the nearest deadline, and handle what came."""
        soonest = min(w.deadline for w in self.busy.values())
        left = None if soonest == math.inf else max(0.0, soonest - time.monotonic())
        for conn in wait(list(self.busy), timeout=left):
            self._receive(self.busy[conn])
        now = time.monotonic()
        for worker in [w for w in self.busy.values() if w.deadline <= now]:
            del self.busy[worker.conn]
            worker.stop(kill=True)
            i, task, _ = worker.job  # type: ignore[misc]
            self.finished(i, failed_outcome(task, timeout_error(self.timeout or 0.0)))

    def _receive(self, worker: Worker) -> None:
        i, task, _ = worker.job  # type: ignore[misc]
        try:
            message = worker.conn.recv()
        except (EOFError, OSError):
            del self.busy[worker.conn]
            self._died(worker)
            return
        except Exception as err:  # the outcome does not unpickle here
            message = failed_outcome(task, err)
        if message is None:  # the worker started the episode: its clock starts now
            worker.deadline = time.monotonic() + self.timeout if self.timeout else math.inf
            return
        del self.busy[worker.conn]
        worker.job = None
        self.idle.append(worker)
        self.lived.add(task.key[:3])
        self.finished(i, message)

    def _died(self, worker: Worker) -> None:
        i, task, attempt = worker.job  # type: ignore[misc]
        ended = worker.how_it_ended()
        worker.stop(kill=True)
        if attempt == 0:
            self.retry.append((i, task))
            return
        self.died_twice[task.key[:3]] += 1
        died = WorkerDied(f"the process running this episode died ({ended}), also when retried")
        self.finished(i, failed_outcome(task, died))

    def _close(self, kill: bool) -> None:
        workers = [*self.idle, *self.busy.values()]
        self.idle, self.busy = [], {}
        for worker in workers:
            worker.stop(kill=kill)
