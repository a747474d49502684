"""A watchdog for the Ray a harness starts (:func:`start`, :func:`marking`), run as
``python -m riskenv.backends.reaper PARENT``.

A harness killed with SIGKILL runs no cleanup. Ray ties its GCS, raylet and monitors
to the harness (``PR_SET_PDEATHSIG``), and its task workers end when their raylet
does, but its dashboard and runtime-env agents wait for the dead GCS and live on for
about a minute. So the Ray backend starts this watchdog before ``ray.init``, which it
runs with :data:`OWNER` = the harness's PID in the environment that Ray's processes
inherit. Every :data:`POLL_S` seconds the watchdog notes the harness's descendants
that are Ray's: those that carry the mark, and everything below them (the agents,
which overwrite their environment, and the processes a policy starts), each with its
start time, so that a reused PID is never mistaken for one. When the harness is gone
it kills them, and any process still carrying the mark, until none is left (at most
:data:`GRACE_S` seconds), then exits. It touches nothing else: not the harness's other
children, not other runs' or users' Ray. Its limits: an agent that Ray starts less than
:data:`POLL_S` before the SIGKILL, and so was never noted, lives on for Ray's minute;
a subprocess that another thread of the harness's process starts during ``ray.init``
carries the mark too (:func:`marking`). A harness that ends normally shuts Ray down and
kills the watchdog. Linux only (it reads ``/proc``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager

OWNER = "RISKENV_RAY_OWNER"
"""The environment variable that marks the processes a harness's ``ray.init`` starts."""
POLL_S = 0.5
"""How often the watchdog looks at the harness and its processes (s)."""
GRACE_S = 10.0
"""How long, after the harness died, the watchdog goes on killing what it finds (s)."""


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


def _stat(pid: int) -> list[str] | None:
    """The fields of ``/proc/PID/stat`` after the command name (state first)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def start_time(pid: int) -> int | None:
    """When ``pid`` started (clock ticks since boot), ``None`` if it is gone or a zombie."""
    fields = _stat(pid)
    return int(fields[19]) if fields is not None and fields[0] != "Z" else None


def marked(pid: int, owner: int) -> bool:
    """Whether ``pid``'s environment holds :data:`OWNER` = ``owner``."""
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return f"{OWNER}={owner}".encode() in f.read().split(b"\0")
    except OSError:
        return False


def all_pids() -> list[int]:
    """Every process in ``/proc``."""
    return [int(name) for name in os.listdir("/proc") if name.isdigit()]


Known = dict[int, int]
"""PID -> start time of the processes the watchdog found to be the run's."""


def note(parent: int, known: Known) -> None:
    """Add to ``known`` the descendants of ``parent`` that carry the mark or sit below
    one that is known."""
    below = {parent: False}  # pid -> whether it is the run's
    for pid in descendants(parent):  # parents first
        fields = _stat(pid)
        if fields is None or fields[0] == "Z":
            continue
        started, up = int(fields[19]), int(fields[1])
        ours = known.get(pid) == started or below.get(up, False) or marked(pid, parent)
        below[pid] = ours
        if ours:
            known[pid] = started


def doomed(parent: int, since: int, known: Known) -> list[int]:
    """The run's processes still alive: the ``known`` ones (same start time), those that
    carry the mark and started after the harness (``since``), and all below them."""
    roots = [p for p, s in known.items() if start_time(p) == s]
    me = os.getpid()
    for pid in all_pids():
        started = start_time(pid)
        if pid != me and started is not None and started >= since and marked(pid, parent):
            roots.append(pid)
    return list(dict.fromkeys(p for root in roots for p in (root, *descendants(root))))


def kill(pids: Iterable[int]) -> None:
    """SIGKILL each of ``pids`` that still exists."""
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            continue


# ------------------------------------------------------------------- in the harness


def start() -> subprocess.Popen[bytes] | None:
    """This watchdog, watching this process (to start before ``ray.init``, to kill once
    Ray is shut down); Linux only, else ``None``."""
    if not sys.platform.startswith("linux"):
        return None
    env = {k: v for k, v in os.environ.items() if k != OWNER}
    return subprocess.Popen(
        [sys.executable, "-m", "riskenv.backends.reaper", str(os.getpid())],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True, env=env,
    )  # fmt: skip


_MARKING = threading.Lock()


@contextmanager
def marking() -> Iterator[None]:
    """:data:`OWNER` = this PID in the environment for the block (``ray.init``), which
    the processes started in it inherit; the variable as it was afterwards. One block
    at a time per process (a lock): a subprocess that *another* thread of the caller
    starts during the block inherits the mark too, which the harness never does."""
    with _MARKING:
        before = os.environ.get(OWNER)
        os.environ[OWNER] = str(os.getpid())
        try:
            yield
        finally:
            if before is None:
                os.environ.pop(OWNER, None)
            else:
                os.environ[OWNER] = before


# ------------------------------------------------------------------- the watchdog


def main(argv: Sequence[str]) -> int:
    """Watch the harness ``argv[0]``; when it is gone, kill the run's processes."""
    if len(argv) != 1 or not argv[0].isdigit():
        print(
            f"usage: python -m riskenv.backends.reaper PARENT_PID, got {list(argv)!r}",
            file=sys.stderr,
        )
        return 2
    parent = int(argv[0])
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is for the harness
    since = start_time(parent)
    known: Known = {}
    while since is not None and start_time(parent) == since:
        note(parent, known)
        time.sleep(POLL_S)
    since = since if since is not None else 0
    deadline = time.monotonic() + GRACE_S
    while time.monotonic() < deadline and (left := doomed(parent, since, known)):
        kill(left)
        time.sleep(0.05)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
