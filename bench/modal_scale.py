"""Free vibration of long chains: time of ``Model.modes()`` against the chain length.

    python bench/modal_scale.py [--sizes 100 300 1000] [--baseline-up-to 300]

The chain is bench/chain_benchmark.py's (J = 0.01 kg·m², k = 1e4 N·m/rad, c = 1 N·m·s/rad
between neighbours, the last node grounded by a spring only), so its damping is not
proportional and every mode couples with every other: the damped eigenvalues come from the
first-order form of size 2N. For sizes up to ``--baseline-up-to`` the same modes are also
computed with a Newton refinement of every eigenvalue (what ptmc did before refinement was
limited to eigenvalues whose first-order error estimate is not already below
``REFINE_BELOW``), and the ratio is printed. Set OPENBLAS_NUM_THREADS=1 on a loaded
machine: multi-threaded LAPACK on oversubscribed cores is ten times slower.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from chain_benchmark import chain_model

import ptmc
from ptmc.runtime import modal


def modes_time(model) -> tuple[float, list]:
    start = time.perf_counter()
    modes = model.modes()
    return time.perf_counter() - start, modes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 300, 1000])
    parser.add_argument("--baseline-up-to", type=int, default=300)
    args = parser.parse_args()
    print(f"{'N':>6} {'modes [s]':>10} {'every mode refined [s]':>24} {'ratio':>7} "
          f"{'max |Δζ|/ζ':>11}")
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            path = Path(folder) / f"chain{n}.ptm"
            path.write_text(chain_model(n))
            model = ptmc.load(str(path))
            now, modes = modes_time(model)
            if n <= args.baseline_up_to:
                saved, modal.REFINE_BELOW = modal.REFINE_BELOW, 0.0
                try:
                    before, reference = modes_time(model)
                finally:
                    modal.REFINE_BELOW = saved
                worst = max(abs(a.damping_ratio - b.damping_ratio) / abs(b.damping_ratio)
                            for a, b in zip(modes, reference, strict=True)
                            if b.damping_ratio)
                print(f"{n:>6} {now:>10.2f} {before:>24.2f} {before / now:>7.1f} "
                      f"{worst:>11.1e}")
            else:
                print(f"{n:>6} {now:>10.2f} {'-':>24} {'-':>7} {'-':>11}")


if __name__ == "__main__":
    main()
