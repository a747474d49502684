"""A griffe extension: the docstrings' Sphinx roles (:class:`~riskenv.Scenario`) as links.

mkdocstrings renders docstrings as Markdown, where a role would show as literal text.
Each role becomes an autorefs cross-reference, ``[title][path]``, with the target
resolved in the scope of the object the docstring belongs to (as Sphinx does). A
target outside riskenv, controllers and baselines (numpy, argparse, …) and a private
name are shown as code. A target of ours that cannot be resolved is a warning, which
``mkdocs build --strict`` turns into a failure: a broken reference is found, not hidden.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(class|func|meth|mod|data|attr|exc|obj|const):`([^`]+)`")
LITERAL = re.compile(r"(\S)::$", re.M)  # reST's "text::" before a literal block: "text:"
OURS = ("riskenv", "controllers", "baselines")
logger = griffe.logger


def split_role(text: str) -> tuple[str, str]:
    """The title and the target of a role's text: ``~a.b`` → (``b``, ``a.b``)."""
    explicit = re.fullmatch(r"(.+?)\s*<([^>]+)>", text)
    if explicit:
        return explicit.group(1), explicit.group(2)
    target = text.lstrip("~").rstrip("()")
    title = target.rsplit(".", 1)[-1] if text.startswith("~") else target
    return title, target


def resolve(obj: griffe.Object, target: str) -> str | None:
    """The full path of ``target`` seen from ``obj``, or None when it is not ours."""
    head, _, rest = target.partition(".")
    if head in OURS:
        return target
    scope: griffe.Object | None = obj
    while scope is not None:
        member = scope.members.get(head)
        if member is not None:
            base = member.target_path if member.is_alias else member.path
            return f"{base}.{rest}" if rest else base
        scope = scope.parent
    return None


def private(path: str) -> bool:
    """Whether a path names something private (``_name``; dunders are public)."""
    return any(p.startswith("_") and not p.endswith("__") for p in path.split("."))


def linked(obj: griffe.Object, text: str, *, index: dict[str, list[str]]) -> str:
    """``text`` with every role replaced by a cross-reference or, for foreign names, code
    (and reST's ``text::`` before an indented literal block, which Markdown shows as code
    already, as ``text:``).

    A target not in scope is looked up by its name among the package's objects (a
    docstring may name a class of a sibling module it does not import); one match is
    taken, none or several is a warning if the name is one of ours."""

    def replace(match: re.Match[str]) -> str:
        title, target = split_role(match.group(2))
        path = resolve(obj, target)
        if path is None:
            found = [p for p in index.get(target.rsplit(".", 1)[-1], []) if p.endswith(target)]
            if len(found) == 1:
                path = found[0]
            elif target.split(".")[0] in index:
                logger.warning(f"{obj.path}: cannot resolve :{match.group(1)}:`{target}`")
        if path is None or path.split(".")[0] not in OURS or private(path):
            return f"`{title}`"
        return f"[`{title}`][{path}]"

    return LITERAL.sub(r"\1:", ROLE.sub(replace, text))


def walk(obj: griffe.Object):
    """``obj`` and every member it defines (aliases, which are documented where they
    are defined, left out)."""
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from walk(member)


class SphinxRoles(griffe.Extension):
    """Rewrites the roles of every docstring of a loaded package of ours."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        if pkg.name not in OURS:
            return
        index: dict[str, list[str]] = {}
        for obj in walk(pkg):
            index.setdefault(obj.name, []).append(obj.path)
        for obj in walk(pkg):
            if obj.docstring is not None:
                obj.docstring.value = linked(obj, obj.docstring.value, index=index)
