"""Mutation fuzzing of the front end: many mutated models through ``ptmc.load``.

    python bench/fuzz_models.py [--cases 10000] [--seed 1] [--timeout 5] [--workers N]

The generator and the time-limited worker pool are those of the test suite
(tests/fuzzing.py). Prints the number of cases, successes, located errors, usage errors,
tracebacks (any other exception), unlocated errors and hangs (cases over the timeout), the
slowest cases, and each failure with its model text; exits 1 if there is any traceback,
unlocated error or hang.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import fuzzing  # noqa: E402 - found through the path above

SLOWEST = 10  # slowest cases listed
PLURAL = {fuzzing.OK: "successes"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=10_000, help="number of cases")
    parser.add_argument("--seed", type=int, default=1, help="seed of the generator")
    parser.add_argument("--timeout", type=float, default=5.0, help="limit per case [s]")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2,
                        help="worker processes")
    parser.add_argument("--show", type=int, default=20, help="failures printed in full")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    cases = fuzzing.generate(args.seed, args.cases)

    def progress(done: int, total: int) -> None:
        if done % 500 == 0 or done == total:
            print(f"  {done}/{total} cases, {time.perf_counter() - start:.0f} s",
                  file=sys.stderr, flush=True)

    outcomes = fuzzing.run_cases(cases, workers=args.workers, timeout=args.timeout,
                                 progress=progress)
    elapsed = time.perf_counter() - start
    counts = Counter(o.kind for o in outcomes)
    failures = [o for o in outcomes if o.kind not in fuzzing.GOOD]
    for failure in failures[:args.show]:
        print(fuzzing.describe(failure), end="\n\n")
    print(f"seed {args.seed}, {len(outcomes)} cases in {elapsed:.0f} s "
          f"({args.workers} workers, {args.timeout:g} s limit per case)")
    for kind in fuzzing.KINDS:
        print(f"  {PLURAL.get(kind, kind + 's'):<18} {counts.get(kind, 0):>7}")
    print(f"slowest {SLOWEST}:")
    for o in sorted(outcomes, key=lambda o: -o.seconds)[:SLOWEST]:
        print(f"  {o.seconds:7.3f} s  {o.kind:<16} {o.label}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
