"""One episode in this process under a ``SIGALRM`` timeout (the local backend, one
worker): it stops Python code and sleeps, but not a C call that never returns. A
policy calling ``os._exit`` there fails its episode (:class:`ProcessExit`) instead of
ending the harness. :func:`time_limit` bounds other work of a policy done in the
harness's process, such as building it once to check its options."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

from riskenv.backends.pool import EpisodeTimeout, timeout_error
from riskenv.episodes.loop import StopEpisode, run_episode
from riskenv.episodes.records import EpisodeOutcome, EpisodeTask, failed_outcome


class _Overdue(StopEpisode):
    """The repeated alarm of an episode that swallowed its :class:`EpisodeTimeout`."""


class ProcessExit(RuntimeError):
    """A policy called ``os._exit`` in the harness's own process (one worker);
    ``raised_at`` is the caller's ``file:line``, which the episode's error names."""

    def __init__(self, message: str, raised_at: str) -> None:
        super().__init__(message)
        self.raised_at = raised_at


class _Late(StopEpisode):
    """The alarm of :func:`time_limit`."""


@contextlib.contextmanager
def no_process_exit() -> Iterator[None]:
    """Within the block, ``os._exit(code)`` raises :class:`ProcessExit` rather than end
    the process without a word (a policy calling it would end the run with its exit
    code, and no output)."""
    real = os._exit

    def refuse(code: int) -> None:
        caller = sys._getframe(1)
        raise ProcessExit(
            f"the policy called os._exit({code}), which would end the harness itself (the "
            "episode runs in its process with one worker); the episode is failed instead",
            f"{caller.f_code.co_filename}:{caller.f_lineno}",
        )

    os._exit = refuse  # type: ignore[assignment]
    try:
        yield
    finally:
        os._exit = real


@contextlib.contextmanager
def time_limit(seconds: float | None, what: str) -> Iterator[None]:
    """Run the block for at most ``seconds`` (``None``: no limit; main thread only, a
    ``SIGALRM`` repeated every 0.1 s), else ``ValueError`` saying that ``what`` took
    longer than the episode timeout."""
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not seconds or not usable:
        yield
        return

    def ring(signum: int, frame: Any) -> None:
        signal.setitimer(signal.ITIMER_REAL, 0.1)
        raise _Late

    previous = signal.signal(signal.SIGALRM, ring)
    try:
        signal.setitimer(signal.ITIMER_REAL, seconds)
        yield
    except _Late:
        raise ValueError(
            f"{what} took longer than the episode timeout of {seconds:g} s (--episode-timeout)"
        ) from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def timed_episode(
    task: EpisodeTask, on_frame: Callable[[Any], None] | None, timeout: float | None
) -> EpisodeOutcome:
    """:func:`run_episode` in this process, recorded as :class:`EpisodeTimeout` if it
    runs longer than ``timeout`` s (a ``SIGALRM``, repeated every 0.1 s until the
    episode ends, then as a ``BaseException``, so that a policy swallowing the
    exception does not outlast it). No limit off the main thread or without
    ``setitimer``."""
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not timeout or not usable:
        with no_process_exit():
            return run_episode(task, on_frame)
    fired: list[bool] = []

    def ring(signum: int, frame: Any) -> None:
        fired.append(True)
        signal.setitimer(signal.ITIMER_REAL, 0.1)
        if len(fired) > 1:  # the first was swallowed: one only `except BaseException` stops
            raise _Overdue
        raise timeout_error(timeout)

    previous = signal.signal(signal.SIGALRM, ring)
    outcome = None
    try:
        try:
            signal.setitimer(signal.ITIMER_REAL, timeout)
            with no_process_exit():
                outcome = run_episode(task, on_frame)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
    except (EpisodeTimeout, _Overdue):  # swallowed by the policy, or rang as it ended
        pass
    finally:
        signal.signal(signal.SIGALRM, previous)
    if not fired and outcome is not None:
        return outcome
    failed = failed_outcome(task, timeout_error(timeout))
    if outcome is None:
        return failed
    return EpisodeOutcome(failed.record, outcome.trajectory, outcome.start_overlays)
