"""The last line of defence of the one-worker backend, which runs episodes in the
harness's own process: a policy stuck in a C call (or one that swallows
``KeyboardInterrupt``) never lets Python's signal handler run, so Ctrl-C and SIGTERM
would be ignored. :func:`signals_end_stuck_episodes` watches for them from a thread
(``signal.set_wakeup_fd``, written by the C-level handler even while the main thread
is stuck) and, if the main thread has not left the block :data:`GRACE_S` seconds
after one, says so on stderr and ends the process with 128 + the signal's number
(130 for SIGINT, 143 for SIGTERM); the episodes that finished are on disk already.

A signal can also land while the main thread runs a finalizer or a C library's
callback (pymunk frees its bodies from one), where Python cannot raise: the
``KeyboardInterrupt`` is printed as "Exception ignored" and lost. Within the block,
:data:`sys.unraisablehook` takes such an interrupt silently and the watcher sends the
signal again to the main thread, until it is raised in ordinary code."""

from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Iterator

_exit = os._exit  # the real one, even while riskenv.backends.alarm refuses it to policies
GRACE_S = 5.0
"""How long after SIGINT or SIGTERM the harness may take to stop by itself (s)."""
WATCHED = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_end_stuck_episodes(grace: float = GRACE_S) -> Iterator[None]:
    """Within the block, a SIGINT or SIGTERM that the main thread does not act on within
    ``grace`` seconds ends the process (see the module docstring). Off the main thread,
    or when another wakeup fd is set (an event loop's), the block runs unwatched."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    read, write = os.pipe()
    os.set_blocking(write, False)
    try:
        previous = signal.set_wakeup_fd(write, warn_on_full_buffer=False)
    except (ValueError, OSError):
        os.close(read)
        os.close(write)
        yield
        return
    if previous != -1:  # someone else's: give it back and do without
        signal.set_wakeup_fd(previous)
        os.close(read)
        os.close(write)
        yield
        return
    left, swallowed = threading.Event(), threading.Event()
    previous_hook = sys.unraisablehook

    def hook(unraisable: object) -> None:
        if issubclass(getattr(unraisable, "exc_type", type(None)), KeyboardInterrupt):
            swallowed.set()  # the watcher sends the signal again
            return
        previous_hook(unraisable)

    sys.unraisablehook = hook
    watcher = threading.Thread(target=_watch, args=(read, left, swallowed, grace),
                               daemon=True, name="riskenv-signal-watchdog")  # fmt: skip
    watcher.start()
    try:
        yield
    finally:
        left.set()
        sys.unraisablehook = previous_hook
        signal.set_wakeup_fd(-1)
        os.close(write)  # wakes the watcher: it reads end-of-file and returns
        watcher.join()
        os.close(read)


def _watch(read: int, left: threading.Event, swallowed: threading.Event, grace: float) -> None:
    """Read signal numbers from ``read``; after a watched one, wait ``grace`` s for
    ``left`` (sending the signal again each time a finalizer swallowed it), else end
    the process."""
    while not left.is_set():
        ready, _, _ = select.select([read], [], [], 0.5)
        if not ready:
            continue
        data = os.read(read, 64)
        if not data:
            return
        watched = [s for s in data if s in WATCHED]
        if watched and not _wait_for_exit(left, swallowed, watched[0], grace):
            name = signal.Signals(watched[0]).name
            sys.stderr.write(
                f"{name}: the episode running in this process did not stop within "
                f"{grace:g} s (a policy stuck in a call Python cannot interrupt); exiting "
                "now, the finished episodes are kept (--resume); use --workers 2 or more "
                "to have such episodes stopped by the timeout instead\n"
            )
            sys.stderr.flush()
            _exit(128 + watched[0])


def _wait_for_exit(left: threading.Event, swallowed: threading.Event, signum: int,
                   grace: float) -> bool:  # fmt: skip
    """Whether ``left`` is set within ``grace`` s; meanwhile, each interrupt that
    ``swallowed`` reports lost is sent again to the main thread."""
    deadline = time.monotonic() + grace
    while not left.wait(min(0.05, max(deadline - time.monotonic(), 0.0))):
        if time.monotonic() >= deadline:
            return False
        if swallowed.is_set():
            swallowed.clear()
            signal.pthread_kill(threading.main_thread().ident, signum)
    return True
