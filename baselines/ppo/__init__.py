"""The learned baseline: PPO (stable-baselines3) with one network shared by all robots.

Needs the ``learn`` extra (``pip install torch==2.13.0`` first, then
``pip install -e ".[learn]"``). ``python -m baselines.ppo train --help`` trains;
:class:`~baselines.ppo.policy.PPOPolicy` (policy name ``ppo``) acts through the harness.
"""

from importlib.util import find_spec

INSTALL_HINT = 'pip install torch==2.13.0 && pip install -e ".[learn]"'
_missing = [name for name in ("torch", "stable_baselines3") if find_spec(name) is None]
if _missing:
    raise ImportError(
        f"the PPO baseline needs {' and '.join(_missing)} (the 'learn' extra): {INSTALL_HINT}"
    )
