"""Free vibration of long chains: time of ``Model.modes()`` against the chain length.

    python bench/modal_scale.py [--sizes 300 1000 2000] [--dense-up-to 1000]

The chain is bench/chain_benchmark.py's (J = 0.01 kg·m², k = 1e4 N·m/rad, c = 1 N·m·s/rad
between neighbours, the last node grounded by a spring only), so its damping is not
proportional and every mode couples with every other. A chain takes the banded path of
``runtime/modal_banded.py`` (banded symmetric eigensolver, one banded solve per inverse
iteration step per damped mode); for sizes up to ``--dense-up-to`` the same modes are also
computed by the dense path (the first-order form of size 2N, what every chain took before)
and the ratio and the largest differences of frequencies and damping ratios are printed.
Also printed: the time to load (parse, elaborate, reduce) the model. Target: modes of
N = 2,000 in at most 10 s. Set OPENBLAS_NUM_THREADS=1 on a loaded machine: multi-threaded
LAPACK on oversubscribed cores is ten times slower.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from chain_benchmark import chain_model

import ptmc
from ptmc.runtime import modal_banded


def modes_time(model) -> tuple[float, list]:
    start = time.perf_counter()
    modes = model.modes()
    return time.perf_counter() - start, modes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[300, 1000, 2000])
    parser.add_argument("--dense-up-to", type=int, default=1000)
    args = parser.parse_args()
    print(f"{'N':>6} {'load [s]':>9} {'modes [s]':>10} {'dense path [s]':>15} {'ratio':>7} "
          f"{'max |Δf|/f':>11} {'max |Δζ|/ζ':>11}")
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            path = Path(folder) / f"chain{n}.ptm"
            path.write_text(chain_model(n))
            start = time.perf_counter()
            model = ptmc.load(str(path))
            load = time.perf_counter() - start
            now, modes = modes_time(model)
            if n > args.dense_up_to:
                print(f"{n:>6} {load:>9.2f} {now:>10.2f} {'-':>15} {'-':>7} {'-':>11} "
                      f"{'-':>11}")
                continue
            saved, modal_banded.BANDED_FROM = modal_banded.BANDED_FROM, 10**9
            try:
                before, reference = modes_time(model)
            finally:
                modal_banded.BANDED_FROM = saved
            pairs = list(zip(modes, reference, strict=True))
            df = max(abs(a.frequency_hz - b.frequency_hz) / b.frequency_hz for a, b in pairs)
            dz = max(abs(a.damping_ratio - b.damping_ratio) / abs(b.damping_ratio)
                     for a, b in pairs if b.damping_ratio)
            print(f"{n:>6} {load:>9.2f} {now:>10.2f} {before:>15.2f} {before / now:>7.1f} "
                  f"{df:>11.1e} {dz:>11.1e}")


if __name__ == "__main__":
    main()
