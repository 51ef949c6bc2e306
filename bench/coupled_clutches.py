"""Benchmark: the coupled-clutches model (three friction clutches with stick-slip), 1.5 s.

Prints, for the C backend in-process and the Python backend, the wall time (best of
several runs, after a warm-up that compiles and loads), the number of events, steps and
right-hand-side evaluations, and checks that both give the same event sequence.
Target: ≤ 3 ms in-process for C.

Run:  python bench/coupled_clutches.py [--repeat 20] [--rtol 1e-6]
"""

from __future__ import annotations

import argparse
import os
import platform

from timing import best_of

import ptmc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--rtol", type=float, default=1e-6)
    args = parser.parse_args()
    model = ptmc.load("stdlib:modelica_coupled_clutches")
    options = {"dt_out": 0.01, "rtol": args.rtol, "atol": args.rtol * 1e-3}
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}; coupled clutches, 1.5 s, rtol {args.rtol:g}")
    results = {}
    for backend, repeat in (("c", args.repeat), ("python", max(1, args.repeat // 10))):
        model.simulate(1.5, backend=backend, **options)  # compile / import, warm caches
        seconds, r = best_of(lambda b=backend: model.simulate(1.5, backend=b, **options),
                             repeat)
        results[backend] = r
        print(f"  {backend:>6}: {seconds * 1e3:9.3f} ms   events {len(r.events):3d}   "
              f"steps {r.metadata['steps']:5d}   rhs evaluations {r.metadata['evaluations']}")
    same = [(e[1], e[2], e[3]) for e in results["c"].events] == \
           [(e[1], e[2], e[3]) for e in results["python"].events]
    worst = max(abs(a[0] - b[0]) for a, b in zip(results["c"].events,
                                                 results["python"].events, strict=True))
    print(f"  same event sequence in both backends: {same}; largest event-time difference "
          f"{worst:.1e} s")


if __name__ == "__main__":
    main()
