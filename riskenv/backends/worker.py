"""The process a local pool worker runs: ``python -m riskenv.backends.worker FD PARENT_PID``.

It is started afresh by :mod:`riskenv.backends.pool`, never forked or spawned from the
harness's own ``__main__``, so a harness started from any script (without an
``if __name__ == "__main__":`` guard), ``python -c``, stdin or a notebook runs the
same. It reads :class:`~riskenv.episodes.records.EpisodeTask` objects from the connection on
file descriptor FD, runs each with :func:`~riskenv.episodes.loop.run_episode` (BLAS on one
thread) and sends back the outcome, until the connection closes. It ignores SIGINT:
the harness decides when a worker ends (it kills it), and on Linux the worker gets
SIGTERM when the harness dies, even by SIGKILL.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence
from multiprocessing.connection import Connection


def die_with_parent(parent: int) -> None:
    """Ask Linux to send SIGTERM when the harness ``parent`` dies, so that a harness
    killed with SIGKILL leaves no workers running episodes for nobody; elsewhere a
    no-op. Exits at once if the harness is already gone."""
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:  # the harness died before the request took effect
        os._exit(1)


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def serve(conn: Connection) -> None:
    """Run the tasks that arrive on ``conn`` until it closes; one outcome per task."""
    from riskenv.episodes.loop import one_blas_thread, run_episode
    from riskenv.episodes.records import failed_outcome

    with one_blas_thread():
        while True:
            try:
                task = conn.recv()
            except (EOFError, OSError):
                return
            conn.send(None)  # started: the harness's clock for this episode starts now
            outcome = run_episode(task)
            try:
                conn.send(outcome)
            except (EOFError, OSError):
                return
            except Exception as err:  # the outcome does not pickle: say so instead
                conn.send(failed_outcome(task, err))


def main(argv: Sequence[str]) -> int:
    """Serve the connection on fd ``argv[0]`` for the harness of PID ``argv[1]``; 2 and a
    usage line for other arguments (the pool starts it, a person need not)."""
    try:
        fd, parent = (int(a) for a in argv)
    except ValueError:
        print(f"usage: python -m riskenv.backends.worker FD PARENT_PID, got {list(argv)!r}",
              file=sys.stderr)  # fmt: skip
        return 2
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent(parent)
    serve(Connection(fd))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
