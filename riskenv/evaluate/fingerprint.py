"""What built a policy row, recorded in ``policies.json`` and compared by ``--resume``:
the SHA-256 of the source file that defines the policy (or, with no source file, the
version of its package), of the packages that policy ships in and of riskenv's own
(the environment, the controllers it imports), and of every file or directory that
an option names (a PPO checkpoint). A resume whose fingerprint differs would append
episodes of other code to the row; it is refused unless forced (``--force-resume``)."""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

from riskenv.envs import registry

LARGEST_HASHED = 1 << 30
"""Files an option names are hashed up to this many bytes in all; past it, by size."""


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
    :data:`LARGEST_HASHED` bytes in all, the rest by size."""
    digest, budget = hashlib.sha256(), LARGEST_HASHED
    for name, file in files:
        digest.update(name.encode())
        size = file.stat().st_size
        if size <= budget:
            digest.update(file.read_bytes())
            budget -= size
        else:
            digest.update(f"size {size}".encode())
    return "sha256:" + digest.hexdigest()[:16]


def packages_fingerprint(packages: Iterable[str]) -> str | None:
    """``sha256:<16 hex>`` of every file (but caches) of the named top-level packages,
    found without importing them; ``None`` if none of them is a package on disk."""
    files = []
    for package in sorted(set(packages)):
        try:
            spec = importlib.util.find_spec(package)
        except (ImportError, ValueError):
            continue
        for root in (spec.submodule_search_locations or []) if spec else []:
            base = Path(root)
            files += [
                (f"{package}/{p.relative_to(base)}", p)
                for p in sorted(base.rglob("*"))
                if p.is_file() and "__pycache__" not in p.relative_to(base).parts
            ]
    return _digest(files) if files else None


def riskenv_packages() -> tuple[str, ...]:
    """The top-level packages riskenv's distribution installs (riskenv, controllers,
    baselines), from its ``top_level.txt``; just riskenv if that is not recorded."""
    try:
        listed = (metadata.distribution("riskenv").read_text("top_level.txt") or "").split()
    except metadata.PackageNotFoundError:
        listed = []
    return tuple(sorted({"riskenv", *listed}))


def source_fingerprint(spec: str) -> dict[str, str]:
    """``{"riskenv": …}``, the packages riskenv installs (the environment, the
    controllers, the baselines), and ``{"package": …}`` the top-level package that
    defines the policy ``spec`` when it is another: so that a change in a module the
    policy imports is seen, not only one in its own file."""
    top = (getattr(registry.load(spec), "__module__", "") or "").partition(".")[0]
    ours = riskenv_packages()
    found = {"riskenv": packages_fingerprint(ours)}
    if top and top not in ours:
        found["package"] = packages_fingerprint([top])
    return {key: value for key, value in found.items() if value is not None}


def fingerprint(spec: str, options: dict[str, Any]) -> dict[str, str]:
    """``{"code": …, "riskenv": …, ["package": …,] "<option>": …}``: the policy's own
    file, the packages it may import (:func:`source_fingerprint`), and each option
    naming an existing file or directory."""
    found = {"code": code_fingerprint(spec), **source_fingerprint(spec)}
    for key, value in sorted(options.items()):
        if isinstance(value, str | os.PathLike) and str(value) and os.path.exists(value):
            found[key] = path_fingerprint(Path(value))
    return found
