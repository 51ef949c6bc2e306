"""Size of each bundled model's generated C and its cold build time (file → loaded C).

    python bench/c_build.py

For every model in stdlib_models/: the bytes of the model's own ``.c`` (what ``emit
--target c`` writes for it, without the shared engine files), the time of the symbolic
stages and emission (``equations``), and the time to compile and load the C library in an
empty cache folder in which the engine object is already built (``compile``; the first line,
``engine``, is that one-off build of the model-independent engine). Run it on two
checkouts to compare them; each figure is the best of three fresh builds.
"""

from __future__ import annotations

import os
import tempfile
import time
from importlib import resources
from pathlib import Path

import ptmc

MODELS = sorted(p.name for p in resources.files("ptmc.stdlib_models").iterdir()
                if p.name.endswith(".ptm"))


def best_of(runs: int, action) -> float:
    best = float("inf")
    for _ in range(runs):
        start = time.perf_counter()
        action()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    from ptmc.simulation import build_c_library

    with tempfile.TemporaryDirectory() as root:
        os.environ["PTMC_CACHE_DIR"] = root
        first = ptmc.load(f"stdlib:{MODELS[0]}")
        start = time.perf_counter()
        build_c_library(first.equations)  # the engine object, where there is one
        print(f"{'engine + first model':<34} {time.perf_counter() - start:8.3f} s")
        print(f"{'model':<34} {'model .c [B]':>12} {'equations [s]':>14} {'compile [s]':>12}")
        for name in MODELS:
            model = ptmc.load(f"stdlib:{name}")
            symbolic = best_of(1, lambda m=model: (m.equations, m.emit("c")))
            size = len(next(text for file, text in model.emit("c").items()
                            if file.endswith(".c") and not file.startswith("ptmc_engine"))
                       .encode())

            def cold(m=model) -> None:
                for entry in Path(root).iterdir():  # drop the model libraries, keep the engine
                    if entry.suffix in (".so", ".dylib", ".dll") and "engine" not in entry.name:
                        entry.unlink()
                build_c_library(m.equations)
            print(f"{name:<34} {size:>12} {symbolic:>14.3f} {best_of(3, cold):>12.3f}")


if __name__ == "__main__":
    main()
