"""The environment under its versioned PettingZoo name, ``metadata["name"]``::

    from riskenv import riskenv_v0
    env = riskenv_v0.parallel_env("paper-3r2o")   # or riskenv_v0.env(...), the AEC form

As in PettingZoo, the version goes up (``riskenv_v1``) when a change could alter
learning results (observations, rewards, dynamics); code that names ``riskenv_v0``
keeps getting this one: its observation has no measured flags, so it refuses a
scenario whose sensor can miss (use :mod:`riskenv.riskenv_v1`).
``riskenv.parallel_env`` is always the newest.
"""

from typing import Any

from riskenv.envs import navigation
from riskenv.envs.navigation import RiskNavEnv

__all__ = ["env", "parallel_env"]


def parallel_env(*args: Any, **kwargs: Any) -> RiskNavEnv:
    """:func:`riskenv.parallel_env` for a sensor that measures every obstacle every step."""
    made = navigation.parallel_env(*args, **kwargs)
    if made.scenario.sensor.can_miss:
        raise ValueError(
            f"riskenv_v0 measures every obstacle at every step; scenario "
            f"{made.scenario.name!r} has a sensor that can miss "
            f"(sensor={made.scenario.sensor.label()}): use riskenv.riskenv_v1"
        )
    return made


def env(*args: Any, **kwargs: Any):
    """The same environment in PettingZoo's AEC form."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(*args, **kwargs))
