"""Benchmark: the Python backend against the C backend on models with events.

Three runs, each in both backends in-process (best of several runs after a warm-up that
generates, compiles and loads the code): the coupled clutches (three friction clutches
with stick-slip, 1.5 s, output every 10 ms), Modelica's Friction example (a clutch and a
brake with stick-slip, bench/models/modelica_friction.ptm, 3 s, output every 1 ms, the
library's interval) and a 30 s run of the manual gearbox with cone synchronisers (a 1-2
shift, output every 0.1 ms: 300 001 rows). Prints the best wall and CPU (process) times —
on a shared machine the CPU time is the steadier — their ratio, the steps,
right-hand-side evaluations and events of each backend, whether both give the same event
sequence and the largest event-time difference. Targets: the Python backend ≤ 20 ms on the
coupled clutches and ≤ 60 ms on Friction. ``--profile`` adds the Python backend's top
cProfile entries (internal time) for each run.

Run:  python bench/python_backend.py [--repeat 5] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import time
from pathlib import Path

import ptmc

HERE = Path(__file__).resolve().parent
CASES = (  # (label, model, t_end [s], dt_out [s], repeat divisor)
    ("coupled clutches", "stdlib:modelica_coupled_clutches", 1.5, 0.01, 1),
    ("Friction", str(HERE / "models" / "modelica_friction.ptm"), 3.0, 1e-3, 1),
    ("gearbox shift", "stdlib:manual_gearbox_synchro", 30.0, 1e-4, 5),
)


def best_of(fn, repeat: int):
    """(best wall time [s], best CPU time of this process [s], the last call's value)."""
    wall = cpu = float("inf")
    value = None
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        value = fn()
        cpu = min(cpu, time.process_time() - start_cpu)
        wall = min(wall, time.perf_counter() - start)
    return wall, cpu, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rtol", type=float, default=1e-6)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"{platform.platform()}, Python {platform.python_version()}; rtol {args.rtol:g}")
    for label, source, t_end, dt_out, divisor in CASES:
        model = ptmc.load(source)
        options = {"dt_out": dt_out, "rtol": args.rtol, "atol": args.rtol * 1e-3}
        results, seconds, cpu = {}, {}, {}
        for backend, repeat in (("c", 4 * args.repeat), ("python", args.repeat)):
            model.simulate(t_end, backend=backend, **options)  # generate, compile, load
            seconds[backend], cpu[backend], results[backend] = best_of(
                lambda b=backend, m=model, t=t_end, o=options: m.simulate(t, backend=b, **o),
                max(1, repeat // divisor))
        print(f"{label} ({t_end:g} s, output every {dt_out:g} s, "
              f"{len(results['python'].time)} rows):")
        for backend in ("python", "c"):
            r = results[backend]
            print(f"  {backend:>6}: {seconds[backend] * 1e3:10.2f} ms wall "
                  f"{cpu[backend] * 1e3:10.2f} ms CPU   steps "
                  f"{r.metadata['steps']:5d}   rhs evaluations {r.metadata['evaluations']:6d}"
                  f"   events {len(r.events):3d}")
        c_events, py_events = results["c"].events, results["python"].events
        same = [e[1:] for e in c_events] == [e[1:] for e in py_events]
        pairs = zip(c_events, py_events, strict=False)
        worst = max((abs(a[0] - b[0]) for a, b in pairs), default=0.0)
        print(f"  Python / C: {seconds['python'] / seconds['c']:.0f}x wall, "
              f"{cpu['python'] / cpu['c']:.0f}x CPU; same event sequence: "
              f"{same}; largest event-time difference {worst:.1e} s")
        if args.profile:
            profile = cProfile.Profile()
            profile.runcall(model.simulate, t_end, backend="python", **options)
            text = io.StringIO()
            pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(8)
            print("\n".join("    " + line for line in text.getvalue().splitlines()
                            if line.strip())[:4000])


if __name__ == "__main__":
    main()
