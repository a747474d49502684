"""Policies that misbehave, for the fault tests (``fault_policies:Hangs``), importable
by name in worker processes as a sweep or ``--policy`` names them."""

import datetime
import os
import signal
import time
from typing import ClassVar

import numpy as np


class Steady:
    """Drives at the goal at full speed; notes its PID in ``log`` at every reset. Hangs
    on seed ``hang_seed``, and on the seed in the environment variable FAULT_HANG_SEED
    (which, unlike an option, leaves the row's name as it is)."""

    def __init__(self, alpha: float = 0.5, log: str = "", hang_seed: int = -1) -> None:
        self.alpha, self.log, self.hang_seed = alpha, log, hang_seed

    def reset(self, env, seed=None):
        self.layout, self.sc, self.seed = env.observation_layout, env.scenario, seed
        if self.log:
            with open(self.log, "a") as f:
                f.write(f"{os.getpid()} {seed}\n")

    def act(self, observations):
        if self.seed == self.hang_seed or str(self.seed) == os.environ.get("FAULT_HANG_SEED"):
            self.hang()
        actions = {}
        for agent, vector in observations.items():
            seen = self.layout.decode(vector)
            step = (seen.goal - seen.position) / self.sc.dt
            actions[agent] = np.clip(step, -self.sc.v_max, self.sc.v_max)
        return actions

    def hang(self):
        time.sleep(3600)


class Hangs(Steady):
    """Steady, whose ``act`` never returns on seed ``hang_seed`` (on every seed with
    ``everywhere``)."""

    def __init__(
        self, alpha: float = 0.5, log: str = "", hang_seed: int = 0, everywhere: bool = False
    ) -> None:
        super().__init__(alpha, log, hang_seed)
        self.everywhere = everywhere

    def reset(self, env, seed=None):
        super().reset(env, seed)
        if self.everywhere:
            self.hang_seed = seed


class Spins(Hangs):
    """Hangs in a Python loop that swallows every exception, rather than in a sleep."""

    def hang(self):
        while True:
            try:
                sum(range(1000))
            except Exception:
                continue


class BadAction(Steady):
    """Returns the action ``kind`` (bool, complex, str, datetime, nan, shape) for robot_0."""

    KINDS: ClassVar[dict] = {
        "bool": np.array([True, False]),
        "bool-list": [True, False],
        "complex": np.array([1 + 1j, 0]),
        "str": ["0.5", "0.5"],
        "datetime": [datetime.datetime(2020, 1, 1), 0.0],
        "datetime64": np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"),
        "object": np.array([0.1, 0.2], dtype=object),
        "none": None,
    }

    def __init__(self, alpha: float = 0.5, kind: str = "bool") -> None:
        super().__init__(alpha)
        self.kind = kind

    def act(self, observations):
        actions = super().act(observations)
        actions["robot_0"] = self.KINDS[self.kind]
        return actions


def not_a_policy():
    """A factory that builds no policy."""
    return "hello"


class LongError(Steady):
    """Raises an exception whose message is ``length`` characters (past the CSV field limit)."""

    def __init__(self, alpha: float = 0.5, length: int = 200_000) -> None:
        super().__init__(alpha)
        self.length = length

    def act(self, observations):
        raise RuntimeError("x" * self.length)


class BadStatistics(Steady):
    """Reports the statistics ``kind``: a fractional, negative or NaN count, or bad solve times."""

    KINDS: ClassVar[dict] = {
        "fractional": {"solver_failures": 1.5},
        "negative": {"solver_failures": -2},
        "missing": {"solver_failures": float("nan")},
        "negative-time": {"solve_times_s": [0.001, -0.5]},
        "nan-time": {"solve_times_s": [float("nan")]},
        "infinite": {"safety_interventions": float("inf")},
    }

    def __init__(self, alpha: float = 0.5, kind: str = "fractional") -> None:
        super().__init__(alpha)
        self.kind = kind

    def statistics(self):
        return dict(self.KINDS[self.kind])


class Fatal(BaseException):
    """A BaseException of a policy's own, not an Exception."""


class RaisesBase(Steady):
    """Raises :class:`Fatal` from ``act``."""

    def act(self, observations):
        raise Fatal("the policy gave up")


class Exits(Steady):
    """Calls ``os._exit(code)`` from ``act``: the process ends at once."""

    def __init__(self, alpha: float = 0.5, code: int = 0) -> None:
        super().__init__(alpha)
        self.code = code

    def act(self, observations):
        os._exit(self.code)


class SlowStart(Steady):
    """A constructor that blocks for ``seconds``."""

    def __init__(self, alpha: float = 0.5, seconds: float = 3600.0) -> None:
        super().__init__(alpha)
        time.sleep(seconds)


class Predicts(Steady):
    """Steady, with obstacle predictions: the true positions held still, or ``kind``
    ("nan", "inf", "negative" variances) for every k."""

    def __init__(self, alpha: float = 0.5, kind: str = "still", hang_seed: int = -1) -> None:
        super().__init__(alpha, hang_seed=hang_seed)
        self.kind = kind

    def reset(self, env, seed=None):
        super().reset(env, seed)
        self.env = env

    def obstacle_predictions(self):
        positions = np.asarray(self.env.simulation.world.obstacle_positions(), dtype=float)
        means = np.repeat(positions[None], 3, axis=0)
        covs = np.tile(np.eye(2) * 0.01, (3, len(positions), 1, 1))
        if self.kind == "nan":
            means[:] = np.nan
        elif self.kind == "inf":
            means[:] = np.inf
        elif self.kind == "negative":
            covs *= -1.0
        return {agent: (means, covs) for agent in self.env.agents}


class Stuck(Steady):
    """Stands for a policy stuck in a C call: ``act`` blocks SIGINT and SIGTERM in its
    thread (as a long C call keeps Python's handlers from running) and sleeps; notes
    its PID in ``log`` first."""

    def act(self, observations):
        if self.log:
            with open(self.log, "a") as f:
                f.write(f"stuck {os.getpid()}\n")
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        time.sleep(3600)
