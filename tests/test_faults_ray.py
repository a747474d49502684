"""Faults on Ray, for real, in subprocesses: an unreachable address, a RAY_ADDRESS that
is not used, and a harness killed or terminated on Ray, none of whose processes may
outlive it (the watchdog, riskenv.backends.reaper); the rest is in test_faults."""

import os
import signal
import subprocess
import sys
import time

import pytest
from faults_common import (
    ENV,
    HARNESS,
    ROOT,
    SHORT,
    alive,
    finish,
    hang_sweep,
    harness,
    rows,
    started,
    wait_for,
)

# ------------------------------------------------------------------------------ Ray


def test_an_unreachable_ray_address_exits_2_in_seconds(tmp_path):
    pytest.importorskip("ray")
    started_at = time.monotonic()
    code, _, err = finish(harness("--backend", "ray", "--address", "127.0.0.1:9", "--policy",
                                  "random", *SHORT))  # fmt: skip
    assert code == 2 and "cannot reach the Ray cluster at '127.0.0.1:9'" in err
    assert time.monotonic() - started_at < 30


def test_without_address_ray_runs_on_a_new_local_ray_whatever_ray_address_names(tmp_path):
    pytest.importorskip("ray", reason="the Ray backend needs ray: pip install 'riskenv[ray]'")
    env = {**ENV, "RAY_ADDRESS": "127.0.0.1:9"}  # a cluster that is not there
    code, _, err = finish(harness("--backend", "ray", "--workers", "1", "--policy", "random",
                                    "--out", str(tmp_path / "out"), *SHORT, env=env))  # fmt: skip
    assert code == 0 and "Traceback" not in err, err
    assert "RAY_ADDRESS=127.0.0.1:9 is not used: without --address the run starts" in err
    assert [r["policy"] for r in rows(tmp_path / "out")] == ["random"]


def processes():
    """{pid: (parent, start time)} of every live process (not zombies), from /proc."""
    found = {}
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[0] != "Z":
            found[int(name)] = (int(fields[1]), int(fields[19]))
    return found


def environ(pid):
    """The NUL-separated entries of ``pid``'s environment (empty if unreadable)."""
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return f.read().split(b"\0")
    except OSError:
        return []


def below(root):
    """{pid: start time} of the live processes below ``root``."""
    table, found, frontier = processes(), {}, [root]
    while frontier:
        parent = frontier.pop()
        for pid, (up, start) in table.items():
            if up == parent and pid not in found:
                found[pid] = start
                frontier.append(pid)
    return found


def survivors(seen):
    """The processes of ``seen`` ({pid: start time}) that still run (same start time)."""
    table = processes()
    return sorted(p for p, start in seen.items() if p in table and table[p][1] == start)


def command(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGKILL, -9), (signal.SIGTERM, 143)])
def test_a_killed_or_terminated_harness_on_ray_leaves_none_of_its_processes(tmp_path, sig, code):
    pytest.importorskip("ray", reason="the Ray backend needs ray: pip install 'riskenv[ray]'")
    out, log = tmp_path / "out", tmp_path / "pids"
    process = harness("--backend", "ray", "--workers", "1", "--sweep",
                      str(hang_sweep(tmp_path, log)), "--out", str(out), "--episode-timeout",
                      "0", "--quiet")  # fmt: skip
    seen = {}  # every process the run started, however short-lived, with its start time

    def look():
        seen.update(below(process.pid))
        return started(log, 1)

    try:
        assert wait_for(look, 120), "the hanging episode never started on Ray"
        for _ in range(10):  # the tree is complete: note it once more, a second on
            look()
            time.sleep(0.1)
        commands = [command(p) for p in survivors(seen)]
        assert any("raylet" in c for c in commands) and any("gcs_server" in c for c in commands)
        assert any(c.startswith("ray::") for c in commands)  # a worker and the agents
        workers = {int(line.split()[0]) for line in log.read_text().splitlines()}
        assert workers <= set(seen)  # the hanging episode runs in a process of the run
        sent = time.monotonic()
        process.send_signal(sig)
        returned, _, err = finish(process, timeout=30)
    finally:
        process.kill()
        process.wait()
    assert returned == code and "Traceback" not in err
    if sig == signal.SIGTERM:
        assert time.monotonic() - sent < 10 and "terminated; " in err
    assert wait_for(lambda: not survivors(seen), 15), (
        f"outlived the harness: {[command(p) for p in survivors(seen)]}"
    )
    mark = f"RISKENV_RAY_OWNER={process.pid}".encode()
    for pid in processes():  # nor any process Ray started later, marked by the harness
        try:
            with open(f"/proc/{pid}/environ", "rb") as f:
                assert mark not in f.read().split(b"\0"), command(pid)
        except OSError:
            continue


SLEEPER = "import time; time.sleep(600)"
# A harness stand-in with: a marked child that dies with it (PR_SET_PDEATHSIG) and has
# an unmarked child, which is then reparented and known to the watchdog only from its
# watching; an unmarked child; and a child marked by another harness (PID 1).
FAMILY = f"""import os, subprocess, sys, time
clean = {{k: v for k, v in os.environ.items() if k != "RISKENV_RAY_OWNER"}}
mark = {{**clean, "RISKENV_RAY_OWNER": str(os.getpid())}}
child = [sys.executable, "-c", {SLEEPER!r}]
middle = ("import ctypes, os, subprocess, sys; ctypes.CDLL(None).prctl(1, 9); "
          "env = {{k: v for k, v in os.environ.items() if k != 'RISKENV_RAY_OWNER'}}; "
          "subprocess.Popen(sys.argv[1:], env=env).wait()")
marked = subprocess.Popen([sys.executable, "-c", middle, *child], env=mark)
foreign = subprocess.Popen(child, env=clean)
other = subprocess.Popen(child, env={{**clean, "RISKENV_RAY_OWNER": "1"}})
print(marked.pid, foreign.pid, other.pid, flush=True)
time.sleep(600)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")
def test_the_watchdog_kills_only_what_carries_the_mark_and_what_runs_below_it():
    parent = subprocess.Popen([sys.executable, "-c", FAMILY], stdout=subprocess.PIPE, text=True)
    marked, foreign, other = map(int, parent.stdout.readline().split())
    reaper, grandchild = None, None
    try:
        assert wait_for(lambda: len(below(marked)) == 1)
        (grandchild,) = below(marked)  # unmarked, below a marked one
        assert f"RISKENV_RAY_OWNER={parent.pid}".encode() not in environ(grandchild)
        mine = {p: processes()[p][1] for p in (marked, grandchild)}
        reaper = subprocess.Popen([*HARNESS[:1], "-m", "riskenv.backends.reaper", str(parent.pid)],
                                  cwd=ROOT, env=ENV, start_new_session=True)  # fmt: skip
        time.sleep(1.5)  # it watches the family, as it watches a harness
        parent.kill()
        parent.wait()
        assert reaper.wait(timeout=30) == 0
        assert not survivors(mine)
        assert alive(foreign) and alive(other)  # not the run's: left alone
    finally:
        for pid in (p for p in (foreign, other, grandchild, *below(parent.pid)) if p):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                continue
        parent.kill()
        parent.wait()
        if reaper is not None:
            reaper.kill()
            reaper.wait()
