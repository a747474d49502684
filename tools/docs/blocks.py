"""The code blocks of README.md and docs/*.md, how each is checked, and the tables that
their commands print.

A block is checked as its marker, an HTML comment on the line before its fence, says
(``<!-- check: shortened table -->``); a block without one is run as written. How:

- ``run``: run as written (python blocks are executed, bash lines run in a shell);
- ``shortened``: each harness or calibration command run with one short episode
  (``--episodes 1 --max-steps 3 --workers 1 --quiet``, ``--out`` a temporary
  directory): the flags and the code path are checked, not the figures; the block's
  other commands are checked as with ``parse``;
- ``parse``: each command run with ``--help`` appended, which checks the script and
  parses the flags before it: for benchmarks and training runs that take minutes to
  hours, whose tables are timings or summaries of long runs;
- ``setup``: the README's set-up commands (pip installs); ``.ci/run`` runs them;
- ``output``: the block is output, not code; ``screen`` and ``gpu``: the block needs a
  screen or a GPU, which the tests do not have. Each is said so beside the block.

``table`` after the kind says that the first table after the block is what its command
prints: ``tools/docs/tables.py`` reruns it and compares every column but the wall-clock
timings, and the tests do so for the blocks that are run as written.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
KINDS = ("run", "shortened", "parse", "setup", "output", "screen", "gpu")
FENCE = re.compile(
    r"(?:^<!-- check: (?P<marker>[^>]*?) -->\n)?^```(?P<lang>\w*)\n(?P<code>.*?)^```\n", re.M | re.S
)
TIMING = re.compile(r"\((ms|µs)\)|µs per|steps/s|episodes/s|wall \(s\)|start-up")
PLACEHOLDERS = {"SCENARIO": "paper-3r2o"}
SHORTENED = {
    "riskenv.evaluate": ["--episodes", "1", "--max-steps", "3", "--workers", "1", "--quiet"],
    "riskenv.calibrate": ["--episodes", "1", "--workers", "1", "--quiet"],
}


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page: where it is, its code and how it is checked."""

    page: str
    line: int
    language: str
    code: str
    kind: str
    table: str | None  # the table its command prints, when the marker says ``table``

    @property
    def where(self) -> str:
        return f"{self.page}:{self.line}"

    def commands(self) -> list[str]:
        """The block's shell commands: its non-empty lines, comments removed."""
        lines = (line.split("  #")[0].strip() for line in self.code.splitlines())
        return [line for line in lines if line and not line.startswith("#")]


def pages() -> list[Path]:
    """README.md and every page of the site."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def first_table(text: str) -> str | None:
    """The first Markdown table in ``text`` (before the next code block), or None."""
    match = re.search(r"^\|.*\|\n\|[ :|-]+\|\n(?:^\|.*\|\n?)*", text.split("```")[0], re.M)
    return match.group(0) if match else None


def blocks(path: Path) -> list[Block]:
    """The code blocks of one page, in order."""
    text = path.read_text(encoding="utf-8")
    found = []
    for match in FENCE.finditer(text):
        words = (match.group("marker") or "run").split()
        kind, wants_table = words[0], words[1:] == ["table"]
        if kind not in KINDS or words[1:] not in ([], ["table"]):
            raise ValueError(f"{path.name}: unknown check marker {match.group('marker')!r}")
        line = text.count("\n", 0, match.start("lang")) + 1
        table = first_table(text[match.end() :]) if wants_table else None
        if wants_table and table is None:
            raise ValueError(f"{path.name}:{line}: a 'table' marker with no table after it")
        found.append(Block(path.name, line, match.group("lang"), match.group("code"), kind, table))
    return found


def all_blocks() -> list[Block]:
    """Every code block of README.md and docs/*.md."""
    return [block for path in pages() for block in blocks(path)]


def shortened(command: str, out: Path) -> list[str]:
    """``command`` as argv, cut to a smoke run: few short episodes, ``--out`` into ``out``."""
    argv = [PLACEHOLDERS.get(word, word) for word in shlex.split(command)]
    if argv[:2] != ["python", "-m"] or argv[2] not in SHORTENED:
        raise ValueError(f"cannot shorten {command!r}: not a harness or calibration command")
    if "--out" in argv:
        argv[argv.index("--out") + 1] = str(out)
    return [*argv, *SHORTENED[argv[2]]]


def smoke(command: str, out: Path) -> list[str]:
    """The argv that checks a command of a ``shortened`` block: the command shortened if
    it is a harness or calibration command, else with ``--help``."""
    try:
        return shortened(command, out)
    except ValueError:
        return with_help(command)


def with_help(command: str) -> list[str]:
    """``command`` as argv with ``--help`` appended (the flags before it are parsed)."""
    return [*shlex.split(command), "--help"]


def cells(table: str) -> list[list[str]]:
    """The rows of a Markdown table (the header first), each a list of stripped cells."""
    rows = [line.strip().strip("|").split("|") for line in table.strip().splitlines()]
    return [[c.strip() for c in row] for i, row in enumerate(rows) if i != 1]


def without_timings(rows: list[list[str]]) -> list[list[str]]:
    """The rows with the wall-clock columns (solve times, µs, steps/s, wall) left out."""
    keep = [i for i, header in enumerate(rows[0]) if not TIMING.search(header)]
    return [[row[i] for i in keep] for row in rows]


def printed_table(stdout: str) -> str:
    """The Markdown table that a command printed."""
    table = first_table(stdout)
    if table is None:
        raise ValueError(f"the command printed no table:\n{stdout}")
    return table
