"""Bounded time (issue 20, class 6): a constructor that blocks, a one-worker policy
stuck where Python cannot interrupt it, a Ray address that is not Ray, an episode
timeout no timer can hold."""

import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from faults_common import ENV, finish, harness, rows, wait_for

from riskenv.backends.alarm import time_limit
from riskenv.backends.run import BackendUnavailable, check_reachable
from riskenv.evaluate import main, run
from riskenv.evaluate.arguments import check_timeout

SHORT = ["--max-steps", "3", "--quiet"]


@pytest.mark.parametrize("value", [1e20, 1e308, 10_000_001])
def test_a_timeout_past_the_timers_range_is_refused(value):
    with pytest.raises(ValueError, match=r"episode_timeout must be at most 1e\+07 s"):
        check_timeout(value)
    assert check_timeout(float("inf")) is None and check_timeout(1e7) == 1e7


def test_the_cli_refuses_a_huge_timeout_naming_it(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--policy", "random", "--episode-timeout", "1e20", *SHORT])
    assert stop.value.code == 2
    assert "episode-timeout must be at most 1e+07 s (0: no limit), got '1e20'" in (
        capsys.readouterr().err
    )


def test_time_limit_stops_a_block_naming_it():
    began = time.monotonic()
    with pytest.raises(ValueError, match=r"^building x took longer than the episode timeout of "
                       r"0.2 s \(--episode-timeout\)$"), time_limit(0.2, "building x"):  # fmt: skip
        time.sleep(30)
    assert time.monotonic() - began < 5


def test_a_policy_whose_constructor_blocks_fails_before_any_episode():
    began = time.monotonic()
    with pytest.raises(
        ValueError,
        match="building policy 'fault_policies:SlowStart' took "
        "longer than the episode timeout of 1 s",
    ):
        run(policies=["fault_policies:SlowStart"], episode_timeout=1)  # fmt: skip
    assert time.monotonic() - began < 10


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stuck_one_worker_run_still_ends_on_a_signal(tmp_path, sig, code):
    log, out = tmp_path / "log", tmp_path / "o"
    p = harness("--policy", "random", "fault_policies:Stuck", "--option", f"log={log}",
                "--out", str(out), "--episode-timeout", "0", *SHORT)  # fmt: skip
    assert wait_for(lambda: log.exists() and "stuck" in log.read_text(), 120)
    time.sleep(0.5)
    p.send_signal(sig)
    returned, _, err = finish(p, 60)
    assert returned == code
    assert "the episode running in this process did not stop within 5 s" in err
    assert "Traceback" not in err
    assert [r["policy"] for r in rows(out)] == ["random"]  # the finished episode is kept


SWALLOWS = """
import os, signal, sys, time
from riskenv.backends.watchdog import signals_end_stuck_episodes

# as an interactive shell gives it: a job started in the background of a script
# inherits SIGINT ignored, and then no KeyboardInterrupt is raised at all
signal.signal(signal.SIGINT, signal.default_int_handler)

class SignalsInItsFinalizer:  # the signal lands where Python cannot raise it
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(10_000))

try:
    with signals_end_stuck_episodes(grace=60):
        SignalsInItsFinalizer()
        end = time.monotonic() + 20
        while time.monotonic() < end:
            time.sleep(0.01)
        print("lost")
except KeyboardInterrupt:
    print("interrupted")
"""


def test_an_interrupt_swallowed_by_a_finalizer_is_raised_again_in_the_harness():
    done = subprocess.run([sys.executable, "-c", SWALLOWS], capture_output=True, text=True,
                          timeout=60, env=ENV)  # fmt: skip
    assert done.stdout.strip() == "interrupted"
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr


def test_an_address_that_accepts_but_does_not_speak_grpc_is_refused_in_seconds():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    held = []  # the accepted connection stays open (and silent) until the end
    threading.Thread(target=lambda: held.append(server.accept()), daemon=True).start()
    address = f"127.0.0.1:{server.getsockname()[1]}"
    began = time.monotonic()
    try:
        with pytest.raises(
            BackendUnavailable,
            match=f"'{address}' accepts a connection but does "
            r"not answer as a Ray cluster does \(gRPC over HTTP/2\) within 1 s",
        ):
            check_reachable(address, timeout=1.0)  # fmt: skip
    finally:
        server.close()
    assert time.monotonic() - began < 5


def test_a_server_that_resets_the_connection_is_not_taken_for_ray():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    threading.Thread(target=lambda: server.accept()[0].close(), daemon=True).start()
    try:
        with pytest.raises(BackendUnavailable, match="does not answer as a Ray cluster does"):
            check_reachable(f"127.0.0.1:{server.getsockname()[1]}", timeout=2.0)
    finally:
        server.close()


def test_an_http_server_is_not_taken_for_ray():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def answer():
        conn, _ = server.accept()
        conn.recv(100)
        conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
        conn.close()

    threading.Thread(target=answer, daemon=True).start()
    try:
        with pytest.raises(BackendUnavailable, match="does not answer as a Ray cluster does"):
            check_reachable(f"127.0.0.1:{server.getsockname()[1]}", timeout=2.0)
    finally:
        server.close()
