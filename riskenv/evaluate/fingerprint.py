"""What built a policy row, recorded in ``policies.json`` and compared by ``--resume``:
the SHA-256 of the source file that defines the policy (or, with no source file, the
version of its package), of riskenv's own packages (the environment, the controllers,
the baselines and their shipped checkpoints), of the sources of the package that
defines the policy when it is another, and of every file or directory that an option
names (a PPO checkpoint). A resume whose fingerprint differs would append episodes of
other code to the row; it is refused unless forced (``--force-resume``)."""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import inspect
import os
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

from riskenv.envs import registry

LARGEST_HASHED = 1 << 30
"""The files of one fingerprint are hashed up to this many bytes in all; past it, by size."""

RISKENV_PACKAGES = ("baselines", "controllers", "riskenv")
"""riskenv's top-level packages when its distribution does not list them (a source tree)."""

SOURCES = tuple(importlib.machinery.all_suffixes())
"""What counts as code in another package: Python sources and extension modules."""


def code_fingerprint(spec: str) -> str:
    """``sha256:<16 hex>`` of the source file defining the policy ``spec``, else
    ``<package>==<version>``, else ``unknown``."""
    factory = registry.load(spec)
    try:
        source = inspect.getsourcefile(factory)
    except (TypeError, OSError):  # a builtin, or a class of python -c (no source file)
        source = None
    if source and os.path.isfile(source):
        return "sha256:" + hashlib.sha256(Path(source).read_bytes()).hexdigest()[:16]
    package = (getattr(factory, "__module__", "") or "").partition(".")[0]
    try:
        return f"{package}=={metadata.version(package)}"
    except (metadata.PackageNotFoundError, ValueError):
        return "unknown"


def path_fingerprint(path: Path) -> str:
    """``sha256:<16 hex>`` of a file, or of a directory's files (names and contents, in
    sorted order); files past :data:`LARGEST_HASHED` bytes in all count by size."""
    if path.is_file():
        return _digest([(path.name, path)])
    return _digest((str(p.relative_to(path)), p) for p in sorted(path.rglob("*")) if p.is_file())


def _digest(files: Iterable[tuple[str, Path]]) -> str:
    """``sha256:<16 hex>`` of (name, file) pairs in order, the files' contents up to
    :data:`LARGEST_HASHED` bytes in all, the rest by size; a file gone meanwhile counts
    as gone."""
    digest, budget = hashlib.sha256(), LARGEST_HASHED
    for name, file in files:
        try:
            size = file.stat().st_size
            content = file.read_bytes() if size <= budget else f"size {size}".encode()
        except OSError:
            continue
        digest.update(name.encode())
        digest.update(content)
        budget -= len(content)
    return "sha256:" + digest.hexdigest()[:16]


def packages_fingerprint(
    packages: Iterable[str], suffixes: tuple[str, ...] | None = None, skip: Path | None = None
) -> str | None:
    """``sha256:<16 hex>`` of the files of the named top-level packages (only those
    ending in ``suffixes`` if given), found without importing them, leaving out caches
    (``__pycache__``), hidden files and the directory ``skip`` (the run's own output);
    ``None`` if none of them is a regular package on disk (a namespace package, such as a
    folder of scripts without ``__init__.py``, is not)."""
    files = []
    skip = skip.resolve() if skip is not None else None
    for package in sorted(set(packages)):
        try:
            spec = importlib.util.find_spec(package)
        except (ImportError, ValueError):
            continue
        if spec is None or spec.origin is None:  # not found, or a namespace package
            continue
        for root in spec.submodule_search_locations or []:
            base = Path(root)
            for p in sorted(base.rglob("*")):
                parts = p.relative_to(base).parts
                if "__pycache__" in parts or any(part.startswith(".") for part in parts):
                    continue
                if skip is not None and p.resolve().is_relative_to(skip):
                    continue
                if p.is_file() and (suffixes is None or p.name.endswith(suffixes)):
                    files.append((f"{package}/{p.relative_to(base)}", p))
    return _digest(files) if files else None


def riskenv_packages() -> tuple[str, ...]:
    """The top-level packages riskenv's distribution installs (riskenv, controllers,
    baselines), from its ``top_level.txt``; :data:`RISKENV_PACKAGES` if that is not
    recorded."""
    try:
        listed = (metadata.distribution("riskenv").read_text("top_level.txt") or "").split()
    except metadata.PackageNotFoundError:
        listed = []
    return tuple(sorted({"riskenv", *listed})) if listed else RISKENV_PACKAGES


def package_fingerprint(spec: str, out: Path | None = None) -> dict[str, str]:
    """``{"package": …}``, the sources of the top-level package that defines the policy
    ``spec`` when it is not one of riskenv's (``{}`` when it is, or is not a regular
    package): so that a change in a module the policy imports is seen, not only one in
    its own file. ``out``, the run's directory, is left out wherever it lies."""
    top = (getattr(registry.load(spec), "__module__", "") or "").partition(".")[0]
    if not top or top in riskenv_packages():
        return {}
    found = packages_fingerprint([top], SOURCES, skip=out)
    return {} if found is None else {"package": found}


def fingerprint(spec: str, options: dict[str, Any], out: Path | None = None) -> dict[str, str]:
    """``{"code": …, "riskenv": …, ["package": …,] "<option>": …}``: the policy's own
    file, every file of the packages riskenv installs (the environment, the controllers,
    the baselines and their shipped checkpoints; ``out``, the run's directory, left
    out), the policy's own package (:func:`package_fingerprint`), and each option naming
    an existing file or directory; a policy that an option ``policy`` names (a wrapped
    one, ``controllers.shield:ShieldedPolicy``) as ``policy.code`` and
    ``policy.package``."""
    found = {"code": code_fingerprint(spec)}
    ours = packages_fingerprint(riskenv_packages(), skip=out)
    if ours is not None:
        found["riskenv"] = ours
    found.update(package_fingerprint(spec, out))
    inner = options.get("policy")
    if isinstance(inner, str) and inner:
        try:
            wrapped = {"code": code_fingerprint(inner), **package_fingerprint(inner, out)}
        except (ValueError, ImportError):  # not a policy: an option like any other
            wrapped = {}
        found.update({f"policy.{k}": v for k, v in wrapped.items()})
    for key, value in sorted(options.items()):
        if isinstance(value, str | os.PathLike) and str(value) and os.path.exists(value):
            found[key] = path_fingerprint(Path(value))
    return found
