"""Rerun the commands whose tables the pages show, and compare.

    python tools/docs/tables.py                    # every block marked "table"
    python tools/docs/tables.py baselines.md:34    # one block, by page and fence line
    python tools/docs/tables.py --list

Each command runs as written (some take many minutes; they use --workers 2 at most);
its printed table must equal the page's in every column but the wall-clock timings.
Exit 1 names each table that differs, and prints the rows that do.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tools.docs.blocks import ROOT, Block, all_blocks, cells, printed_table, without_timings


def compare(block: Block) -> list[str]:
    """The differences between the page's table and what the block's command prints."""
    (command,) = block.commands()
    if command.startswith("python "):  # this interpreter, the one riskenv is installed in
        command = f"{shlex.quote(sys.executable)} {command[len('python ') :]}"
    done = subprocess.run(
        command, shell=True, cwd=ROOT, capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        return [f"exit {done.returncode}: {done.stderr.strip()[-2000:]}"]
    shown = without_timings(cells(block.table or ""))
    printed = without_timings(cells(printed_table(done.stdout)))
    if shown == printed:
        return []
    rows = [f"page:    {a}\nprinted: {b}" for a, b in zip(shown, printed, strict=False) if a != b]
    if len(shown) != len(printed):
        rows.append(f"{len(shown)} rows on the page, {len(printed)} printed")
    return rows


def main(argv: list[str] | None = None) -> int:
    """Compare the chosen tables; the exit code."""
    parser = argparse.ArgumentParser(prog="python tools/docs/tables.py", description=__doc__)
    parser.add_argument("blocks", nargs="*", metavar="PAGE:LINE", help="default: every one")
    parser.add_argument("--list", action="store_true", help="list the table blocks and exit")
    args = parser.parse_args(argv)
    tables = [b for b in all_blocks() if b.table is not None]
    if args.list:
        for block in tables:
            print(block.where, *block.commands())
        return 0
    chosen = [b for b in tables if not args.blocks or b.where in args.blocks]
    unknown = set(args.blocks) - {b.where for b in tables}
    if unknown:
        parser.error(f"no table block at {', '.join(sorted(unknown))}; see --list")
    failed = 0
    for block in chosen:
        differences = compare(block)
        print(f"{block.where}: {'differs' if differences else 'same'}", flush=True)
        for difference in differences:
            print(difference)
        failed += bool(differences)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
