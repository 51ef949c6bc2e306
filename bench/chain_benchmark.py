"""Benchmark: a linear chain of N inertias, ptmc's backends against a hand-written scipy model.

Chain: J = 0.01 kg·m² per node, neighbours joined by k = 1e4 N·m/rad and c = 1 N·m·s/rad,
the last node grounded by k, the first driven by 10·sin(2π·5·t) N·m; 1 s at rtol 1e-8.

    (a) ptmc C backend, in-process (ctypes)
    (b) ptmc Python backend: one run, and a batch of variants (k scaled per member)
    (c) scipy.integrate.solve_ivp(method="DOP853") on a hand-written numpy right-hand side

All three are checked to agree; the table gives wall times, ratios to (c) (per instance for
the batch) and ns per DOF per right-hand-side evaluation. Then the compile time from the
model file to loaded C code, for N = 20, 200, 400, with cost(400)/cost(200).

Run:  python bench/chain_benchmark.py [--sizes 4 20 200] [--batch 1000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from timing import best_of

import ptmc

J, K, C, AMP, FREQ, T_END, RTOL, ATOL = 0.01, 1e4, 1.0, 10.0, 5.0, 1.0, 1e-8, 1e-10


def chain_model(n: int) -> str:
    lines = [f"model chain{n} \"benchmark chain of {n} inertias\"",
             "param J = 0.01 kg*m^2", "param k = 1e4 N*m/rad", "param c = 1 N*m*s/rad"]
    lines += [f"inertia n{i} J = J" for i in range(n)]
    lines += [f"shaft s{i} n{i} -- n{i + 1} k = k, c = c" for i in range(n - 1)]
    lines.append(f"spring s_ground n{n - 1} -- ground k = k")
    lines.append("torque drive at n0 = 10 N*m * sin(2*pi*5 Hz * t)")
    return "\n".join(lines) + "\n"


class ScipyChain:
    """The same chain written by hand: M q̈ = −K q − C q̇ + F(t)."""

    def __init__(self, n: int, k: float = K):
        self.n = n
        Kmat = np.zeros((n, n))
        Cmat = np.zeros((n, n))
        for i in range(n - 1):
            for mat, v in ((Kmat, k), (Cmat, C)):
                mat[i, i] += v
                mat[i + 1, i + 1] += v
                mat[i, i + 1] -= v
                mat[i + 1, i] -= v
        Kmat[n - 1, n - 1] += k
        self.A = np.block([[np.zeros((n, n)), np.eye(n)], [-Kmat / J, -Cmat / J]])
        self.evaluations = 0

    def rhs(self, t, y):
        self.evaluations += 1
        dy = self.A @ y
        dy[self.n] += AMP * np.sin(2 * np.pi * FREQ * t) / J
        return dy

    def solve(self, grid, rtol=RTOL, atol=ATOL):
        return solve_ivp(self.rhs, (0, T_END), np.zeros(2 * self.n), method="DOP853",
                         t_eval=grid, rtol=rtol, atol=atol)



def run_size(n: int, batch: int, repeat: int, folder: Path) -> dict:
    path = folder / f"chain{n}.ptm"
    path.write_text(chain_model(n))
    model = ptmc.load(str(path))
    dt_out = 1e-3
    grid = np.linspace(0, T_END, int(round(T_END / dt_out)) + 1)
    model.simulate(0.01, backend="c")  # compile and load once, outside the timing
    model.simulate(0.01, backend="python")
    row: dict = {"n": n}

    scipy_model = ScipyChain(n)
    row["scipy_s"], sol = best_of(lambda: scipy_model.solve(grid), repeat)
    row["scipy_evals"] = sol.nfev
    reference = sol.y[n:2 * n].T  # speeds (rows, n)

    row["c_s"], rc = best_of(lambda: model.simulate(T_END, backend="c", dt_out=dt_out,
                                                  rtol=RTOL, atol=ATOL), repeat)
    row["c_evals"] = rc.metadata["evaluations"]
    row["py_s"], rp = best_of(lambda: model.simulate(T_END, backend="python", dt_out=dt_out,
                                                   rtol=RTOL, atol=ATOL), max(1, repeat // 2))
    row["py_evals"] = rp.metadata["evaluations"]
    ks = K * (1 + 0.1 * np.arange(batch) / batch)
    row["batch"] = batch
    row["batch_s"], rb = best_of(lambda: model.simulate(
        T_END, backend="python", dt_out=dt_out, rtol=RTOL, atol=ATOL, params={"k": ks}), 1)
    row["batch_evals"] = int(np.sum(rb.metadata["evaluations"]))

    scale = np.max(np.abs(reference))
    speeds = lambda r, k=None: np.stack(  # noqa: E731
        [r[f"n{i}.w"] if k is None else r[f"n{i}.w"][k] for i in range(n)], axis=1)
    # accuracy against a tight solution, and scipy at the tolerance that matches ptmc's
    exact = ScipyChain(n).solve(grid, 1e-13, 1e-15).y[n:2 * n].T
    row["err_scipy"] = np.max(np.abs(reference - exact)) / scale
    row["err_c"] = np.max(np.abs(speeds(rc) - exact)) / scale
    for tol in (1e-9, 1e-10, 1e-11, 1e-12):
        matched = ScipyChain(n)
        seconds, sol = best_of(lambda m=matched, tol=tol: m.solve(grid, tol, tol * 1e-2), repeat)
        if np.max(np.abs(sol.y[n:2 * n].T - exact)) / scale <= row["err_c"]:
            break
    row["matched_rtol"], row["matched_s"] = tol, seconds
    row["agree_c"] = np.max(np.abs(speeds(rc) - reference)) / scale
    row["agree_py"] = np.max(np.abs(speeds(rp) - reference)) / scale
    last = ScipyChain(n, ks[-1]).solve(grid).y[n:2 * n].T
    row["agree_batch"] = max(np.max(np.abs(speeds(rb, 0) - reference)) / scale,
                             np.max(np.abs(speeds(rb, batch - 1) - last)) / scale)
    return row


def compile_cost(n: int, folder: Path) -> float:
    """Seconds from the model file to loaded C, with an empty cache, in a fresh process."""
    path = folder / f"chain{n}.ptm"
    path.write_text(chain_model(n))
    cache = tempfile.mkdtemp(prefix="ptmc-bench-cache-")
    code = (f"import time, ptmc; s = time.perf_counter(); m = ptmc.load({str(path)!r}); "
            "m.compiled.c_library; print(time.perf_counter() - s)")
    env = dict(os.environ, PTMC_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True)
    return float(out.stdout.strip())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 20, 200])
    parser.add_argument("--batch", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--compile-sizes", type=int, nargs="+", default=[20, 200, 400])
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="ptmc-bench-"))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"chain: J={J}, k={K:g}, c={C:g}, 1 s, rtol={RTOL:g}, atol={ATOL:g}\n")
    head = (f"{'N':>4} {'scipy [s]':>10} {'C [s]':>9} {'C×':>7} {'py [s]':>8} {'py×':>6} "
            f"{'batch [s]':>10} {'batch×/inst':>11} {'ns/DOF/rhs C':>12} {'py':>9} "
            f"{'batch':>7} {'scipy':>7}  agreement (C, py, batch)")
    print(head)
    rows = []
    for n in args.sizes:
        r = run_size(n, args.batch, args.repeat, folder)
        rows.append(r)
        per_instance = r["batch_s"] / r["batch"]
        def ns(seconds: float, evaluations: int, n: int = n) -> float:
            return 1e9 * seconds / (evaluations * n)

        print(f"{n:>4} {r['scipy_s']:>10.4f} {r['c_s']:>9.5f} {r['scipy_s'] / r['c_s']:>7.0f} "
              f"{r['py_s']:>8.3f} {r['scipy_s'] / r['py_s']:>6.2f} {r['batch_s']:>10.2f} "
              f"{r['scipy_s'] / per_instance:>11.1f} {ns(r['c_s'], r['c_evals']):>12.1f} "
              f"{ns(r['py_s'], r['py_evals']):>9.0f} "
              f"{ns(r['batch_s'], r['batch_evals']):>7.0f} "
              f"{ns(r['scipy_s'], r['scipy_evals']):>7.0f}  "
              f"{r['agree_c']:.1e}, {r['agree_py']:.1e}, {r['agree_batch']:.1e}")
    print("\naccuracy against a tight solution (rtol 1e-13) at the same requested rtol 1e-8, and "
          "scipy at the tolerance where it is as accurate as ptmc:")
    for r in rows:
        print(f"  N = {r['n']:>4}: error scipy {r['err_scipy']:.1e}, ptmc {r['err_c']:.1e}; "
              f"scipy needs rtol {r['matched_rtol']:.0e}: {r['matched_s']:.4f} s, "
              f"C× = {r['matched_s'] / r['c_s']:.0f}, "
              f"batch×/inst = {r['matched_s'] / (r['batch_s'] / r['batch']):.1f}")
    print("\ncompile time, model file → loaded C (fresh process, empty cache):")
    costs = {n: compile_cost(n, folder) for n in args.compile_sizes}
    for n, s in costs.items():
        print(f"  N = {n:>4}: {s:6.2f} s")
    if 200 in costs and 400 in costs:
        print(f"  cost(400)/cost(200) = {costs[400] / costs[200]:.2f}")


if __name__ == "__main__":
    main()
