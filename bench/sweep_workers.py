"""A sweep on a Dask LocalCluster of 1 worker and of 2 workers: wall time of the members.

    python bench/sweep_workers.py [MEMBERS] [T_END]

Sweeps ``stdlib:modelica_coupled_clutches`` (C backend, events) over MEMBERS values of
``fn_max`` (default 32) for T_END seconds (default 1.5), on a fresh LocalCluster of
single-threaded worker processes, once with 1 and once with 2 workers. The cluster is
started (and the workers warmed with a one-member sweep: each loads the model's code and
its cached C library once) before the timing, so the figure is the members' time: what
more workers divide. Each figure is the best of three sweeps.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from distributed import Client, LocalCluster

import ptmc


def main() -> None:
    members = int(sys.argv[1]) if len(sys.argv) > 1 else 32
    t_end = float(sys.argv[2]) if len(sys.argv) > 2 else 1.5
    model = ptmc.load("stdlib:modelica_coupled_clutches")
    grid = {"fn_max": np.linspace(10, 30, members)}
    start = time.perf_counter()
    model.simulate(t_end)  # build the C library once, into the cache the workers share
    print(f"model built in {time.perf_counter() - start:.2f} s; {members} members, "
          f"t_end {t_end:g} s")
    base = None
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            model.sweep({"fn_max": [20.0] * workers}, t_end, client=client)  # warm workers
            best = float("inf")
            for _ in range(3):
                start = time.perf_counter()
                result = model.sweep(grid, t_end, client=client)
                best = min(best, time.perf_counter() - start)
                assert not result.failures
        base = base or best
        print(f"{workers} worker{'s' if workers > 1 else ' '}: {best:7.3f} s "
              f"({best / members * 1e3:.1f} ms per member, speed-up {base / best:.2f})")


if __name__ == "__main__":
    main()
