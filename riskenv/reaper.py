"""A watchdog for the Ray a harness starts: ``python -m riskenv.reaper PARENT PID ...``.

Ray's own processes (GCS, raylet, their workers) outlive a harness killed with
SIGKILL, which can run no cleanup. The Ray backend starts this watchdog after
``ray.init``, with the PIDs of the processes that ``ray.init`` started. It polls the
harness every :data:`POLL_S` seconds; when the harness is gone it kills those processes
and everything below them, then exits. A harness that ends normally shuts Ray down and
kills the watchdog first. Linux only (it reads ``/proc``).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Sequence

POLL_S = 0.5


def children(pid: int) -> list[int]:
    """The PIDs of the children of ``pid`` (``/proc/PID/task/*/children``)."""
    found: list[int] = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return found
    for tid in tasks:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                found.extend(int(p) for p in f.read().split())
        except OSError:
            continue
    return found


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``, parents before their children."""
    out, queue = [], children(pid)
    while queue:
        child = queue.pop(0)
        if child not in out:
            out.append(child)
            queue.extend(children(child))
    return out


def alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def main(argv: Sequence[str]) -> int:
    """Wait for the harness ``argv[0]`` to die, then kill the trees of ``argv[1:]``."""
    parent, pids = int(argv[0]), [int(p) for p in argv[1:]]
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while alive(parent):
        time.sleep(POLL_S)
    doomed = [p for pid in pids for p in (pid, *descendants(pid))]
    for pid in dict.fromkeys(doomed):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            continue
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
