"""Compile time against the number of parameters: a chain of N ``param`` lines, each
defined from the one before (``param p{i} = p{i-1} + 1 N*m/rad``), on one spring.

    python bench/parameters_scale.py [--sizes 2000 4000 8000]

Prints the time of the symbolic pipeline (parse, elaborate, assemble, reduce) per size and
the ratio of consecutive times against the ratio of sizes: linear cost gives equal ratios.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ptmc.driver import compile_model


def chain(n: int) -> str:
    lines = ["model manyparams", "param p0 = 1 N*m/rad"]
    lines += [f"param p{i} = p{i - 1} + 1 N*m/rad" for i in range(1, n)]
    lines += ["inertia a J = 1 kg*m^2", f"spring s a -- ground k = p{n - 1}"]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[2000, 4000, 8000])
    args = parser.parse_args()
    print(f"{'parameters':>10} {'compile [s]':>12} {'time ratio':>11} {'size ratio':>11}")
    previous = None
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            path = Path(folder) / f"p{n}.ptm"
            path.write_text(chain(n))
            start = time.perf_counter()
            compile_model(str(path))
            took = time.perf_counter() - start
            ratios = (f"{took / previous[1]:>11.2f} {n / previous[0]:>11.2f}" if previous
                      else f"{'-':>11} {'-':>11}")
            print(f"{n:>10} {took:>12.2f} {ratios}")
            previous = (n, took)


if __name__ == "__main__":
    main()
