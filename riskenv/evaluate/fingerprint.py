"""What built a policy row, recorded in ``policies.json`` and compared by ``--resume``:
the SHA-256 of the source file that defines the policy (or, with no source file, the
version of its package), and of every file or directory that an option names (a PPO
checkpoint). A resume whose fingerprint differs would append episodes of other code
to the row; it is refused unless forced (``--force-resume``)."""

from __future__ import annotations

import hashlib
import inspect
import os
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
    digest, budget = hashlib.sha256(), LARGEST_HASHED
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for file in files:
        digest.update(str(file.relative_to(path) if file != path else file.name).encode())
        size = file.stat().st_size
        if size <= budget:
            digest.update(file.read_bytes())
            budget -= size
        else:
            digest.update(f"size {size}".encode())
    return "sha256:" + digest.hexdigest()[:16]


def fingerprint(spec: str, options: dict[str, Any]) -> dict[str, str]:
    """``{"code": …, "<option>": …}``: the policy's code, and each option naming an
    existing file or directory."""
    found = {"code": code_fingerprint(spec)}
    for key, value in sorted(options.items()):
        if isinstance(value, str | os.PathLike) and str(value) and os.path.exists(value):
            found[key] = path_fingerprint(Path(value))
    return found
