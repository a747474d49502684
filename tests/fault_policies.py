"""Policies that misbehave, for the fault tests (``fault_policies:Hangs``), importable
by name in worker processes as a sweep or ``--policy`` names them."""

import datetime
import os
import time
from typing import ClassVar

import numpy as np


class Steady:
    """Drives at the goal at full speed; notes its PID in ``log`` at every reset."""

    def __init__(self, alpha: float = 0.5, log: str = "", hang_seed: int = -1) -> None:
        self.alpha, self.log, self.hang_seed = alpha, log, hang_seed

    def reset(self, env, seed=None):
        self.layout, self.sc, self.seed = env.observation_layout, env.scenario, seed
        if self.log:
            with open(self.log, "a") as f:
                f.write(f"{os.getpid()} {seed}\n")

    def act(self, observations):
        if self.seed == self.hang_seed:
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
