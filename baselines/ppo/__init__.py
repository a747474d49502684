"""The learned baseline: PPO (stable-baselines3) with one network shared by all robots.

Needs the ``learn`` extra (``pip install torch==2.13.0`` first, then
``pip install -e ".[learn]"``). ``python -m baselines.ppo train --help`` trains;
:class:`~baselines.ppo.policy.PPOPolicy` (policy name ``ppo``) acts through the harness.
"""

INSTALL_HINT = 'pip install torch==2.13.0 && pip install -e ".[learn]"'
try:
    import stable_baselines3  # noqa: F401
    import torch  # noqa: F401
except ImportError as err:
    raise ImportError(
        f"the PPO baseline needs torch and stable-baselines3 (the 'learn' extra), "
        f"missing here ({err}): {INSTALL_HINT}"
    ) from err
