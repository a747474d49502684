"""MkDocs hooks: the CLI reference rendered from the argparse parsers, and the API
pages' module lists from the packages on disk, so that neither can drift.

A page line ``<!-- cli: package.module:function -->`` becomes the usage and an option
table of the parser that ``function()`` returns (each sub-command in turn);
``<!-- columns -->`` becomes the table of the harness's metric spec
(``riskenv.episodes.columns.COLUMNS``); ``<!-- api: package -->`` becomes one
mkdocstrings ``::: module`` block per public module of the package, so that a new
module is documented without editing a page.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CLI = re.compile(r"^<!-- cli: ([\w.]+):(\w+) -->$", re.M)
API = re.compile(r"^<!-- api: ([\w.]+) -->$", re.M)
COLUMNS = "<!-- columns -->"
WIDTH = "96"


def cell(text: str) -> str:
    """Help text made safe for a Markdown table cell."""
    text = " ".join(text.split())
    for char in "\\|*[<":
        text = text.replace(char, "\\" + char)
    return text


def formatter(parser: argparse.ArgumentParser) -> argparse.HelpFormatter:
    """The parser's help formatter at a fixed width, whatever the terminal."""
    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH
    try:
        return parser._get_formatter()
    finally:
        if saved is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = saved


def parser_markdown(parser: argparse.ArgumentParser, level: int = 3) -> str:
    """The usage block and the option table of ``parser``, then of each sub-command."""
    form = formatter(parser)
    usage = form._format_usage(
        parser.usage, parser._actions, parser._mutually_exclusive_groups, None
    )
    lines = [f"```text\n{usage.strip()}\n```", "", "| option | meaning |", "| --- | --- |"]
    subparsers = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            subparsers.append(action)
            continue
        if action.help == argparse.SUPPRESS:
            continue
        flags = form._format_action_invocation(action)
        meaning = form._expand_help(action) if action.help else ""
        if action.choices and not meaning:
            meaning = "one of " + ", ".join(map(str, action.choices))
        lines.append(f"| `{flags}` | {cell(meaning)} |")
    if parser.epilog:
        lines += ["", cell(parser.epilog)]
    for action in subparsers:
        for sub in action.choices.values():
            lines += ["", f"{'#' * level} `{sub.prog}`", "", parser_markdown(sub, level + 1)]
    return "\n".join(lines)


def cli_markdown(module: str, function: str) -> str:
    """The reference of the parser that ``module.function()`` builds."""
    parser = getattr(importlib.import_module(module), function)()
    if not isinstance(parser, argparse.ArgumentParser):
        raise TypeError(f"{module}:{function} returned {type(parser).__name__}, not a parser")
    return parser_markdown(parser)


def modules(package: str) -> list[str]:
    """The public modules of ``package``, from its directory: the package itself first."""
    folder = ROOT.joinpath(*package.split("."))
    found = [package]
    for path in sorted(folder.glob("*.py")):
        if not path.stem.startswith("_"):
            found.append(f"{package}.{path.stem}")
    for path in sorted(p for p in folder.iterdir() if (p / "__init__.py").exists()):
        if not path.name.startswith("_"):
            found.extend(modules(f"{package}.{path.name}"))
    return found


def api_markdown(package: str) -> str:
    """One ``:::`` block per module of ``package``, the package first (with the names
    its ``__all__`` re-exports, if it has one)."""
    return "\n\n".join(f"::: {name}" for name in modules(package))


def columns_markdown() -> str:
    """The metric spec as a table: key, printed header, kind and what it is."""
    from riskenv.episodes.columns import COLUMNS as SPEC

    lines = ["| key | header | kind | what |", "| --- | --- | --- | --- |"]
    for c in SPEC:
        lines.append(f"| `{c.key}` | {cell(c.header)} | {c.kind} | {cell(c.doc)} |")
    return "\n".join(lines)


def on_page_markdown(markdown: str, **kwargs) -> str:
    """Expand the page's ``cli:``, ``columns`` and ``api:`` markers."""
    markdown = CLI.sub(lambda m: cli_markdown(m.group(1), m.group(2)), markdown)
    if COLUMNS in markdown:
        markdown = markdown.replace(COLUMNS, columns_markdown())
    return API.sub(lambda m: api_markdown(m.group(1)), markdown)
