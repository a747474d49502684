"""The import graph of riskenv, controllers and baselines, read with ``ast``, and the one
order of their layers (:data:`LAYERS`) that every import must follow.

A module may import one of its own layer or of a layer to its left; riskenv's faces
(its package ``__init__`` and the modules that re-export for users) sit above every
layer of riskenv, so nothing inside riskenv imports them. Imports for types only
(under ``if TYPE_CHECKING:``) and imports inside functions count like any other.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

PACKAGES = ("riskenv", "controllers", "baselines")
"""The top-level packages whose imports are checked."""

FACES = (
    "riskenv",
    "riskenv.riskenv_v0",
    "riskenv.riskenv_v1",
    "riskenv.marl",
    "riskenv.report",
    "riskenv.policy",
)
"""riskenv's faces: the paths users import, which re-export from the layers."""

LAYERS: tuple[tuple[str, ...], ...] = (
    ("riskenv.checks",),
    ("riskenv.scenarios",),
    ("riskenv.sim",),
    ("riskenv.envs",),
    ("riskenv.episodes",),
    ("riskenv.backends",),
    ("riskenv.sweep",),
    ("riskenv.results",),
    ("riskenv.evaluate",),
    ("riskenv.calibrate",),
    FACES,
    ("controllers",),
    ("baselines",),
)
"""The layers, lowest first; each entry holds module or package prefixes."""


def module_name(root: Path, path: Path) -> str:
    """``riskenv/sim/world.py`` → ``riskenv.sim.world``; a package's ``__init__`` is the package."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(root: Path, packages: Iterable[str] = PACKAGES) -> dict[str, Path]:
    """Every module of ``packages`` under ``root``, by dotted name."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            found[module_name(root, path)] = path
    return found


def _imported(node: ast.AST, here: str, is_package: bool) -> list[str]:
    """The dotted names an import node reaches (``from a import b`` gives ``a.b`` and ``a``)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if not isinstance(node, ast.ImportFrom):
        return []
    base = node.module or ""
    if node.level:
        package = here.split(".") if is_package else here.split(".")[:-1]
        package = package[: len(package) - (node.level - 1)]
        base = ".".join([*package, *([base] if base else [])])
    return [base, *(f"{base}.{alias.name}" for alias in node.names)]


def graph(root: Path, packages: Iterable[str] = PACKAGES) -> dict[str, set[str]]:
    """module → the modules of ``packages`` it imports (each import resolved to the
    deepest module that exists: ``from riskenv.sim import world`` is ``riskenv.sim.world``,
    ``from riskenv.sim.world import World`` is ``riskenv.sim.world``)."""
    known = modules(root, packages)
    edges: dict[str, set[str]] = {name: set() for name in known}
    for name, path in known.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        is_package = path.name == "__init__.py"
        for node in ast.walk(tree):
            names = _imported(node, name, is_package)
            if isinstance(node, ast.ImportFrom):
                base, *members = names
                targets = [m for m in members if m in known] or ([base] if base in known else [])
            else:
                targets = [n for n in names if n in known]
            edges[name].update(t for t in targets if t != name)
    return edges


def layer(name: str) -> int:
    """The index in :data:`LAYERS` of module ``name`` (longest prefix wins)."""
    best, depth = -1, -1
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            exact = prefix in FACES
            matches = name == prefix or (not exact and name.startswith(prefix + "."))
            if matches and len(prefix) > depth:
                best, depth = index, len(prefix)
    if best < 0:
        raise ValueError(f"module {name!r} is in no layer of LAYERS; add its package there")
    return best


def upward(edges: dict[str, set[str]]) -> list[str]:
    """Every import that runs against the layer order, as ``a -> b (layer x above y)``."""
    found = []
    for source in sorted(edges):
        for target in sorted(edges[source]):
            if layer(target) > layer(source):
                found.append(
                    f"{source} -> {target} ({LAYERS[layer(target)][0]} is above "
                    f"{LAYERS[layer(source)][0]})"
                )
    return found


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: each strongly connected set of two or more modules, sorted
    (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    group = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        group.append(member)
                        if member == node:
                            break
                    if len(group) > 1:
                        found.append(sorted(group))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(edges.get(child, ())))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return sorted(found)
