"""Size of each bundled model's generated C and its cold build time (file → loaded C).

    python bench/c_build.py

For every model in stdlib_models/: the bytes of the model's own ``.c`` (what ``emit
--target c`` writes for it, without the shared engine files); ``cold``, the time from the
model file to its loaded C library as a first run takes it — ``ptmc.load`` (parse,
elaborate, equations), the generated Python module (the C backend uses it too), the C
emission, the compile and the load — in a cache folder holding only the engine object
(the first line, ``engine``, is that one-off build of the model-independent engine); and
that time split into ``load`` (ptmc.load and the equations), ``emit Python``, ``emit C``
and ``compile`` (the compiler and loading the library, from the emitted files). Run it on
two checkouts to compare them; each figure is the best of three fresh builds.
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
    from ptmc.compiler.emit_c import emit_c
    from ptmc.compiler.emit_python import emit_python
    from ptmc.simulation import build_c_library
    with tempfile.TemporaryDirectory() as root:
        os.environ["PTMC_CACHE_DIR"] = root
        first = ptmc.load(f"stdlib:{MODELS[0]}")
        start = time.perf_counter()
        build_c_library(first.equations)  # the engine object, where there is one
        print(f"{'engine + first model':<34} {time.perf_counter() - start:8.3f} s")
        print(f"{'model':<30} {'model .c [B]':>12} {'cold [s]':>9} {'load [s]':>9} "
              f"{'emit Python':>11} {'emit C':>7} {'compile':>8}")

        def clean() -> None:  # keep the engine object only
            for entry in Path(root).rglob("*"):
                if entry.is_file() and "engine" not in entry.name:
                    entry.unlink()

        for name in MODELS:
            def cold(name=name) -> None:
                clean()
                model = ptmc.load(f"stdlib:{name}")
                model.compiled.module  # noqa: B018
                model.compiled.c_library  # noqa: B018

            total = best_of(3, cold)
            clean()
            loaded = best_of(1, lambda name=name: ptmc.load(f"stdlib:{name}").equations)
            model = ptmc.load(f"stdlib:{name}")
            eqs = model.equations
            python = best_of(1, lambda e=eqs: emit_python(e))
            c = best_of(1, lambda e=eqs: emit_c(e))
            files = emit_c(eqs)
            size = len(next(text for file, text in files.items()
                            if file.endswith(".c") and not file.startswith("ptmc_engine"))
                       .encode())

            def compile_only(e=eqs, f=files) -> None:
                for entry in Path(root).iterdir():  # drop the model libraries
                    if entry.suffix in (".so", ".dylib", ".dll") and "engine" not in entry.name:
                        entry.unlink()
                build_c_library(e, f)

            built = best_of(3, compile_only)
            print(f"{name:<30} {size:>12} {total:>9.3f} {loaded:>9.3f} {python:>11.3f} "
                  f"{c:>7.3f} {built:>8.3f}")


if __name__ == "__main__":
    main()
