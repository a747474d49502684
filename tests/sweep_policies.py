"""Policies and helpers of the sweep tests, importable by name (``sweep_policies:Steady``)
as a sweep file names them."""

import csv
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import ClassVar

import numpy as np

from riskenv.evaluate import main

ROOT = Path(__file__).resolve().parent.parent
TESTS = Path(__file__).resolve().parent
SOLVE_TIMES = ("mean_solve_ms", "p95_solve_ms")
GRID = """
alphas = [0.9, 0.99]
seeds = {start = 3, count = 3}

[[policy]]
name = "random"

[[policy]]
name = "sweep_policies:Steady"
options = {gain = 0.5}

[[scenario]]
name = "paper-3r2o"
overrides = {max_steps = 15}

[[scenario]]
name = "crossing"
overrides = {max_steps = 10}
"""
# 2 scenarios × (random once + Steady at two α) × 3 seeds
GRID_EPISODES = 18
P3, CR = "paper-3r2o[max_steps=15]", "crossing[max_steps=10]"  # GRID's scenarios, by name


class Steady:
    """Drives at the goal at ``gain`` × full speed; reports one fake solve of α ms per act."""

    def __init__(self, alpha: float = 0.5, gain: float = 1.0) -> None:
        self.alpha, self.gain = alpha, gain

    def reset(self, env, seed=None):
        self.layout, self.sc, self.calls = env.observation_layout, env.scenario, 0

    def act(self, observations):
        self.calls += 1
        actions = {}
        for agent, vector in observations.items():
            seen = self.layout.decode(vector)
            step = self.gain * (seen.goal - seen.position) / self.sc.dt
            actions[agent] = np.clip(step, -self.sc.v_max, self.sc.v_max).astype(np.float32)
        return actions

    def statistics(self):
        return {"solve_times_s": [self.alpha * 1e-3] * self.calls}


class Counted(Steady):
    """Steady, noting every episode it starts; Ctrl-C (KeyboardInterrupt) on seed
    ``INTERRUPT_AT``, as a user's would land mid-sweep."""

    RUNS: ClassVar[list] = []
    INTERRUPT_AT = None

    def reset(self, env, seed=None):
        if seed == Counted.INTERRUPT_AT:
            raise KeyboardInterrupt
        Counted.RUNS.append(seed)
        super().reset(env, seed)


class RaisesOnSeed(Steady):
    """Steady; raises on its second act in the episode of seed 4."""

    def reset(self, env, seed=None):
        super().reset(env, seed)
        self.seed = seed

    def act(self, observations):
        if self.seed == 4 and self.calls == 1:
            raise RuntimeError("boom on seed 4")
        return super().act(observations)


class DiesOnSeed(Steady):
    """Steady; on the ``seeds`` given notes the attempt in the file ``log`` and kills
    its process."""

    def __init__(self, alpha: float = 0.5, log: str = "", seeds: tuple = (4,)) -> None:
        super().__init__(alpha)
        self.log, self.seeds = log, seeds

    def reset(self, env, seed=None):
        if seed in self.seeds:
            with open(self.log, "a") as f:
                f.write(f"{os.getpid()}\n")
            os._exit(1)
        super().reset(env, seed)


class Sleepy(Steady):
    """Steady, but each episode starts with a nap (a slow controller)."""

    def reset(self, env, seed=None):
        time.sleep(0.3)
        super().reset(env, seed)


def sweep_file(tmp_path, text, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def policy_grid(policy, seeds="{start = 3, count = 3}", options="{}", steps=8):
    return f"""seeds = {seeds}
[[policy]]
name = "{policy}"
options = {options}
[[scenario]]
name = "paper-3r2o"
overrides = {{max_steps = {steps}}}
"""


def run_sweep(tmp_path, text, *flags):
    """``main`` on the sweep ``text`` into tmp_path/out; (exit code, out)."""
    out = tmp_path / "out"
    return main(["--sweep", sweep_file(tmp_path, text), "--out", str(out), "--quiet", *flags]), out


def read_rows(out):
    with open(Path(out) / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


def metrics(out):
    """The rows of episodes.csv without the solve times."""
    return [{k: v for k, v in row.items() if k not in SOLVE_TIMES} for row in read_rows(out)]


def run_cli(*argv):
    return subprocess.run(
        [sys.executable, "-m", *argv], cwd=ROOT, capture_output=True, text=True, timeout=120,
        check=False,
    )  # fmt: skip


class ExitsOnSeed:
    """A policy that calls sys.exit on seed 4."""

    def reset(self, env, seed=None):
        if seed == 4:
            sys.exit(3)

    def act(self, observations):
        return {a: np.zeros(2, dtype=np.float32) for a in observations}


class NotesPidAndNaps(Steady):
    """Steady; each episode writes its process id to the file ``log``, then naps
    ``nap`` seconds (a worker busy when its harness is killed)."""

    def __init__(self, alpha: float = 0.5, log: str = "", nap: float = 60.0) -> None:
        super().__init__(alpha)
        self.log, self.nap = log, nap

    def reset(self, env, seed=None):
        with open(self.log, "a") as f:
            f.write(f"{os.getpid()}\n")
        time.sleep(self.nap)
        super().reset(env, seed)


class Built(Steady):
    """Steady, noting every time it is built (``BUILT``), to count constructions per row."""

    BUILT: ClassVar[list] = []

    def __init__(self, alpha: float = 0.5, gain: float = 1.0) -> None:
        Built.BUILT.append((alpha, gain))
        super().__init__(alpha, gain)
