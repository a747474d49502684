"""Shared helpers of the fault tests (test_faults, test_faults_ray): the harness in a
subprocess, its rows, waiting for it, and a sweep with a hanging policy."""

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = Path(__file__).resolve().parent
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT)])}
HARNESS = [sys.executable, "-m", "riskenv.evaluate"]
SHORT = ["--max-steps", "8", "--quiet"]


def harness(*argv, **kwargs):
    """``python -m riskenv.evaluate argv`` started in the background."""
    return subprocess.Popen([*HARNESS, *argv], cwd=ROOT, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, **{"env": ENV, **kwargs})  # fmt: skip


def finish(process, timeout=120):
    """(exit code, stdout, stderr) of a background harness."""
    out, err = process.communicate(timeout=timeout)
    return process.returncode, out, err


def rows(out):
    with open(Path(out) / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


def wait_for(predicate, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def started(log, count):
    """Whether ``count`` episodes have noted their PID in ``log`` (fault_policies)."""
    return log.exists() and len(log.read_text().split("\n")) > count


def alive(pid):
    """Whether process ``pid`` runs (a zombie no reaper has collected counts as ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def hang_sweep(tmp_path, log):
    path = tmp_path / "hang.toml"
    path.write_text(f"""seeds = [0, 1, 2]
[[policy]]
name = "random"
[[policy]]
name = "fault_policies:Hangs"
options = {{log = "{log}", everywhere = true}}
label = "hangs"
[[scenario]]
name = "paper-3r2o"
overrides = {{max_steps = 8}}
""")
    return path
