"""The environment under its versioned PettingZoo name, ``metadata["name"]``::

    from riskenv import riskenv_v0
    env = riskenv_v0.parallel_env("paper-3r2o")   # or riskenv_v0.env(...), the AEC form

As in PettingZoo, the version goes up (``riskenv_v1``) when a change could alter
learning results (observations, rewards, dynamics); code that names ``riskenv_v0``
keeps getting this one. ``riskenv.parallel_env`` is always the newest.
"""

from riskenv.envs.navigation import env, parallel_env

__all__ = ["env", "parallel_env"]
