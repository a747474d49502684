"""Finding policies by name: entry points of the group ``riskenv.policies``, or a path.

``load("mpc")`` looks the name up among the installed entry points, so any package can
add its own controller in its ``pyproject.toml``::

    [project.entry-points."riskenv.policies"]
    mine = "my_package.module:MyPolicy"

``load("package.module:ClassName")`` imports any class directly, and
``load("path/to/file.py:ClassName")`` loads it from a file (relative to the current
directory), so a script's policy works from any directory. riskenv never imports a
controller module by hand.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable, Mapping
from importlib.metadata import entry_points
from pathlib import Path
from types import ModuleType
from typing import Any

GROUP = "riskenv.policies"


def known() -> dict[str, str]:
    """Installed policy names and the ``module:attr`` each points to, sorted by name
    (read once per ``sys.path``: scanning the installed packages takes tens of ms,
    and the harness looks names up for every episode)."""
    return dict(_installed(tuple(sys.path)))


@functools.lru_cache(maxsize=8)
def _installed(path: tuple[str, ...]) -> dict[str, str]:
    found = sorted(entry_points(group=GROUP), key=lambda e: e.name)
    return {ep.name: ep.value for ep in found}


def load(spec: str) -> Callable[..., Any]:
    """The policy class (or factory) named by ``spec``: a registered name or ``module:Class``."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(
            f"a policy is a registered name or 'package.module:ClassName', got {spec!r}"
        )
    if ":" in spec:
        return _import(spec, spec)
    names = known()
    if spec not in names:
        raise ValueError(
            f"unknown policy {spec!r}; known policies: {', '.join(names) or 'none installed'} "
            "(or give 'package.module:ClassName')"
        )
    return _import(names[spec], spec)


def make(spec: str, **options: Any) -> Any:
    """An instance of the policy ``spec`` built with ``options``; unknown options raise,
    and so does a factory that builds something without ``reset`` and ``act``."""
    factory = load(spec)
    accepted = _options(factory)
    unknown = sorted(set(options) - set(accepted)) if accepted is not None else []
    if unknown:
        raise ValueError(
            f"policy {spec!r} does not take option(s) {', '.join(map(repr, unknown))}; "
            f"it takes: {', '.join(accepted) or 'no options'}"
        )
    policy = factory(**options)
    missing = [m for m in ("reset", "act") if not callable(getattr(policy, m, None))]
    if missing:
        raise ValueError(
            f"policy {spec!r} builds a {type(policy).__name__}, not a policy: it has no "
            f"{' or '.join(missing)} method (a policy has reset(env, seed) and "
            "act(observations) -> actions; see riskenv/policy.py)"
        )
    return policy


def accepts(spec: str, option: str, options: Mapping[str, Any] | None = None) -> bool:
    """Whether the policy ``spec`` takes the keyword ``option`` (e.g. ``alpha``) when
    built with ``options``. A factory that forwards ``**options`` to another policy can
    answer for it with a classmethod ``accepts_option(option, options)`` returning a
    bool (``None``: no opinion), as ``ShieldedPolicy`` does for its ``policy``."""
    factory = load(spec)
    hook = getattr(factory, "accepts_option", None)
    if options is not None and callable(hook):
        verdict = hook(option, dict(options))
        if verdict is not None:
            return bool(verdict)
    accepted = _options(factory)
    return accepted is None or option in accepted


def _options(factory: Callable[..., Any]) -> tuple[str, ...] | None:
    """The keyword options ``factory`` takes; ``None`` if it takes any.

    A class that forwards ``**options`` names them in an ``OPTIONS`` attribute.
    """
    declared = getattr(factory, "OPTIONS", None)
    if declared is not None:
        return tuple(declared)
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return None
    return tuple(n for n, p in params.items() if p.kind is not inspect.Parameter.VAR_POSITIONAL)


def _import(target: str, spec: str) -> Callable[..., Any]:
    module_name, _, attr = target.rpartition(":")
    if not module_name or not attr:
        raise ValueError(
            f"policy path {spec!r} must look like 'package.module:ClassName' "
            "or 'path/to/file.py:ClassName'"
        )
    try:
        if module_name.endswith(".py"):
            module = _from_file(Path(module_name), spec)
        else:
            module = importlib.import_module(module_name)
    except ImportError as err:
        message = f"cannot import module {module_name!r} for policy {spec!r}: {err}"
        raise ValueError(message) from err
    try:
        obj = module
        for part in attr.split("."):
            obj = getattr(obj, part)
    except AttributeError:
        raise ValueError(f"module {module_name!r} has no {attr!r} (policy {spec!r})") from None
    if not callable(obj):
        raise ValueError(f"policy {spec!r} is not a class or factory, got {obj!r}")
    return obj


def _from_file(path: Path, spec: str) -> ModuleType:
    """The module of the Python file ``path``, loaded once per absolute path (as
    ``riskenv_policy_file_<hash>`` in ``sys.modules``, so its classes pickle)."""
    path = path.expanduser().resolve()
    if not path.is_file():
        raise ValueError(f"policy file {str(path)!r} does not exist (policy {spec!r})")
    name = f"riskenv_policy_file_{hashlib.sha1(str(path).encode()).hexdigest()[:12]}"
    if name in sys.modules:
        return sys.modules[name]
    found = importlib.util.spec_from_file_location(name, path)
    if found is None or found.loader is None:
        raise ImportError(f"{path} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(found)
    sys.modules[name] = module
    try:
        found.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module
