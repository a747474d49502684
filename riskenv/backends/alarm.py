"""One episode in this process under a ``SIGALRM`` timeout (the local backend, one
worker): it stops Python code and sleeps, but not a C call that never returns."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any

from riskenv.backends.pool import EpisodeTimeout, timeout_error
from riskenv.episodes.loop import StopEpisode, run_episode
from riskenv.episodes.records import EpisodeOutcome, EpisodeTask, failed_outcome


class _Overdue(StopEpisode):
    """The repeated alarm of an episode that swallowed its :class:`EpisodeTimeout`."""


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
