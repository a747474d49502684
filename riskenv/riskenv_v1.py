"""The environment with every sensor model, under the PettingZoo name ``riskenv_v1``::

    from riskenv import riskenv_v1
    env = riskenv_v1.parallel_env("paper-5r4o-lidar")

A scenario whose sensor can miss (a range limit, occlusion, missed detections or
latency: :mod:`riskenv.scenarios.sensor`) appends one measured flag per obstacle to
the observation (:mod:`riskenv.envs.observation`) and names itself ``riskenv_v1``; on
any other scenario this is ``riskenv_v0``'s environment, unchanged.
"""

from riskenv.envs.navigation import env, parallel_env

__all__ = ["env", "parallel_env"]
