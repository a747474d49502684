"""One writer per results directory: an advisory lock on ``DIR/.lock``
(:func:`locked`), and the check that a directory can be written at all
(:func:`check_directory`)."""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock
    fcntl = None  # type: ignore[assignment]

from riskenv.results.dataset import NOFOLLOW, DatasetError


class DirectoryLocked(DatasetError):
    """Another run holds the results directory."""


LOCK_FILE = ".lock"
"""In a results directory: the file a run holds an exclusive ``flock`` on."""
_HELD: dict[str, list[int]] = {}  # realpath -> [fd, depth, thread], this process's locks
_GUARD = threading.Lock()


OWN_ENTRIES = (
    LOCK_FILE, "episodes.csv", "results.json", "summary.csv", "scenarios.json",
    "policies.json", "trajectories", "errors", "samples", "calibration.json",
    "calibration.csv", "calibration.png",
)  # fmt: skip
"""The entries of a results directory that the harness writes (or writes into)."""


def check_entries(directory: str | os.PathLike[str]) -> None:
    """:class:`~riskenv.results.dataset.DatasetError` if an entry of :data:`OWN_ENTRIES`
    in ``directory`` is a symbolic link: writing through it would overwrite whatever it
    points at (a directory received from elsewhere could aim it at any file)."""
    for name in OWN_ENTRIES:
        path = Path(directory) / name
        if path.is_symlink():
            raise DatasetError(
                f"{path} is a symbolic link (to {os.readlink(path)!r}); the harness does not "
                "write through links in a results directory: remove it, or use another --out"
            )


def check_fresh(
    directory: str | os.PathLike[str], resume: bool = False, overwrite: bool = False
) -> None:
    """``ValueError`` unless ``directory`` may take a run: ``resume`` and ``overwrite``
    together, an episodes.csv that is not a file, or one holding episodes when neither
    ``resume`` (continue it) nor ``overwrite`` (start afresh) is given; then
    :func:`check_entries`."""
    if resume and overwrite:
        raise ValueError(
            "resume and overwrite contradict each other: continue the run in the "
            "directory, or start it afresh, not both"
        )
    log = Path(directory) / "episodes.csv"
    check_entries(directory)
    if log.exists() and not log.is_file():
        raise ValueError(f"{log} exists and is not a file")
    if not (resume or overwrite) and log.is_file() and log.stat().st_size:
        raise ValueError(
            f"{log} already holds episodes: pass --resume (resume=True) to continue that "
            "run or --overwrite (overwrite=True) to start afresh"
        )


def check_directory(directory: str | os.PathLike[str], flag: str = "--out") -> Path:
    """``directory``, created if need be and proven writable by writing and removing a
    small file in it (``os.access`` says yes to root on a read-only filesystem);
    ``ValueError`` naming ``flag``, the path and the system's reason otherwise."""
    path = Path(directory)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write-probe-")
        try:
            os.write(fd, b"riskenv")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as err:
        raise ValueError(
            f"{flag} {str(directory)!r} cannot be used as a directory: {err.strerror or err}"
        ) from None
    return path


@contextlib.contextmanager
def locked(directory: str | os.PathLike[str]) -> Iterator[None]:
    """Hold ``directory``'s lock (an advisory ``fcntl.flock`` on ``DIR/.lock``, which
    notes the holder's PID) for the block: one run writes a results directory at a
    time. Another holder, in any process or in another thread of this one, raises
    :class:`DirectoryLocked` at once, naming it. Re-entrant in the thread that holds it;
    released when the block ends or the process dies. A ``.lock`` that is a symbolic
    link is refused, never followed. Without ``fcntl`` (not POSIX) the lock holds
    between the threads of this process only."""
    path = Path(directory)
    key = os.path.realpath(path)
    me = threading.get_ident()
    with _GUARD:
        held = _HELD.get(key)
        if held is not None and held[2] != me:
            raise DirectoryLocked(
                f"{path} is in use by another thread of this process; wait for it to "
                "finish, or use another --out"
            )
        if held is None:
            fd = _take_lock(path) if fcntl is not None else -1
            held = _HELD[key] = [fd, 0, me]
        held[1] += 1
    try:
        yield
    finally:
        with _GUARD:
            held[1] -= 1
            if held[1] == 0:
                del _HELD[key]
                if held[0] >= 0:
                    os.close(held[0])  # releases the flock


def _take_lock(path: Path) -> int:
    path.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path / LOCK_FILE, os.O_RDWR | os.O_CREAT | NOFOLLOW, 0o666)
    except OSError as err:
        if (path / LOCK_FILE).is_symlink():
            raise DatasetError(
                f"{path / LOCK_FILE} is a symbolic link; the harness does not write through "
                "links in a results directory: remove it, or use another --out"
            ) from None
        raise DatasetError(f"{path / LOCK_FILE} cannot be opened: {err.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
        os.close(fd)
        raise DirectoryLocked(
            f"{path} is in use by another run (PID {holder}); wait for it to finish, "
            "or use another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd
