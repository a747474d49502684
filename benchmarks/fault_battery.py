"""A battery of bad inputs and faults against the harness, the env and the APIs.

    python benchmarks/fault_battery.py [--only CLASS ...] [--list]

Each case is a bad input (or a valid edge case) of one class: CLI flags, sweep files,
``run()`` arguments, Scenario fields, actions, ORCA maths, corrupt files in a results
directory, and process faults (a held lock, a hang, signals, also on Ray, where no
process of the run may outlive it, an unreachable Ray); and, from issue 20: records
that must read back (``records``), the Python API's directory handling (``api``), the
lock and links (``lock``), calibration that keeps its run (``calibrate-run``) and
scores only what it can measure (``calibration``), bounded time (``limits``),
resumes across versions (``versions``) and the rest (``rest``). A case passes when the outcome
is the expected one:

* ``error``: a clear error: the CLI exits 2 (or 1 for a fault during the run) with a
  message on stderr, or the API raises ``ValueError``/``TypeError`` (``PlacementError``
  and ``SweepError`` are ``ValueError``\\ s) whose message names what it should
  (``mentions``), and no traceback, no other exception type, no hang;
* ``ok``: a correct run (exit 0, or 1 where an episode is meant to fail, with the
  files it should write).

Prints one line per failing case, a table per class and the pass rate; writes
``benchmarks/results/fault_battery.json``. CLI cases run ``riskenv.evaluate.cli.main``
in this process (an exception escaping it is a traceback); process faults run real
subprocesses. The cases live in ``benchmarks/faults/``, one module per class.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "tests"), str(ROOT)]

from faults import CLASSES  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "fault_battery.json"


def main(argv: list[str] | None = None) -> int:
    """Run the battery; 0 if every case passes."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", nargs="+", choices=list(CLASSES), help="run these classes only")
    p.add_argument("--list", action="store_true", help="list the cases and stop")
    args = p.parse_args(argv)
    os.chdir(ROOT)
    cases = [c for k, make in CLASSES.items() if not args.only or k in args.only for c in make()]
    if args.list:
        for c in cases:
            print(f"{c.kind}\t{c.expect}\t{c.name}")
        return 0
    tally: dict[str, list[int]] = {}
    failures, results = [], []
    for case in cases:
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            outcome = case.action(Path(tmp))
            seconds = time.perf_counter() - started
        tally.setdefault(case.kind, [0, 0])[0] += outcome.passed
        tally[case.kind][1] += 1
        results.append(
            {
                "class": case.kind,
                "case": case.name,
                "expect": case.expect,
                "passed": outcome.passed,
                "detail": outcome.detail,
                "s": round(seconds, 2),
            }
        )
        if not outcome.passed:
            failures.append(case)
            print(f"FAIL [{case.kind}] {case.name}: {outcome.detail}", flush=True)
    print("\n| class | cases | passed |\n| --- | --- | --- |")
    for kind, (ok, total) in tally.items():
        print(f"| {kind} | {total} | {ok} |")
    passed = sum(r["passed"] for r in results)
    rate = passed / len(results)
    print(f"\n{passed} of {len(results)} passed: {100 * rate:.1f}% (target: all)")
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(
        json.dumps({"passed": passed, "cases": len(results), "results": results}, indent=1)
    )
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
