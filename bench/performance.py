"""Every performance figure of the C backend in one run, each against its target.

    python bench/performance.py [--sizes 20 200] [--skip-slow] [--repeat 5]

1. W1, the linear chain of bench/chain_benchmark.py (J = 0.01 kg·m², k = 1e4 N·m/rad,
   c = 1 N·m·s/rad, the last node grounded by k, the first driven by 10·sin(2π·5·t) N·m),
   1 s with rows every 1 ms, at N = 20 and 200: a work-precision table. Each method runs
   at rtol 1e-3 … 1e-12 (atol = rtol·1e-3): ptmc's C backend with dopri5, dop853 and
   exponential (exact steps of a linear model; "exp. cold": the same with its step matrices
   and plan made again in every run, as for new parameters), and
   scipy's RK45, DOP853 and LSODA (with the exact Jacobian; only up to N = 50) on a
   hand-written sparse right-hand side. Each side returns what scipy returns, the
   whole state at every row (ptmc: ``columns="*.phi,*.w"``). The error of a
   run is the largest deviation of any node speed at any row from the exact solution (the
   matrix exponential of the first-order system with the sine as two more states), over
   the largest exact speed. Each curve's time is interpolated (log–log, on its Pareto
   front) at the errors 1e-3 … 1e-9; the ratios are the best scipy method's time over the
   best of each group of ptmc curves (explicit: dopri5 and dop853). Target: ≥ 100×.
2. OpenTorsion's transient example (bench/opentorsion_transient.ptm, 6 s, rows every
   1 ms) against OpenTorsion's discrete-time ``Assembly.dsim`` (exact for its piecewise
   constant loads), ptmc keeping what dsim returns (angles, speeds, shaft torques), with
   the largest differences of speeds and shaft torques; and the cost of an output row
   (the run with 6,001 rows minus the run with 7, in-process) with every column, with
   dsim's and with the speeds alone.
   Targets: ≥ 100× dsim; ≤ ~20 ns per row and column. Skipped when ``opentorsion`` is not
   installed (``pip install opentorsion``; not a dependency of ptmc).
3. The coupled-clutches model, 1.5 s, C in-process (target ≤ 0.3 ms), and the PTU's 15 s
   thesis run (``stdlib:seed001_ptu``, default settings, C in-process; target ≤ 0.15 s).
4. Unless ``--skip-slow``: bench/c_build.py, bench/modal_scale.py (N = 300 against the
   dense path, and N = 2,000: target ≤ 10 s) and bench/parameters_scale.py (2,000 and 4,000
   parameters), as they print.

Times are the best of ``--repeat`` in-process calls (scipy and dsim: of fewer, they take
longer), after a warm-up that compiles and loads, in wall time or (``--clock cpu``) the
CPU time of the process. The machine, compiler and load average are printed first.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy
import scipy.sparse
import timing
from chain_benchmark import AMP, FREQ, T_END, C, J, K, chain_model
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from timing import best_of

import ptmc
from ptmc.runtime import exponential

HERE = Path(__file__).resolve().parent
TOLERANCES = [10.0 ** -k for k in range(3, 13)]
ERRORS = [10.0 ** -k for k in range(3, 10)]
SCIPY_METHODS = ("RK45", "DOP853", "LSODA")
PTMC_METHODS = ("dopri5", "dop853", "exponential")
# ratio columns: the best of these ptmc curves against the best scipy curve
GROUPS = {"explicit": ("ptmc dopri5", "ptmc dop853"), "exponential": ("ptmc exponential",),
          "exp. cold": ("ptmc exp. cold",)}
SLOW_RUN = 4.0  # s: a scipy curve stops at the tolerance whose run takes longer than this
LSODA_UP_TO = 50  # nodes: beyond, LSODA's stiff mode (a dense 2N x 2N Jacobian factored
                  # again and again) takes over 10 s a run; it is left out
DT_OUT = 1e-3
# What each side returns: scipy's solve_ivp the whole state at every row, so ptmc keeps the
# angles and speeds (its shaft torques and energies are not computed: --columns); dsim its
# angles, speeds and shaft torques.
W1_COLUMNS = "*.phi,*.w"
OT_COLUMNS = "*.phi,*.w,s*.tau"


# --- the machine --------------------------------------------------------------------------

def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine() -> str:
    from ptmc.runtime.cbackend import compiler_command, compiler_flags, compiler_version
    version = compiler_version(tuple(compiler_command())).splitlines()[0]
    return (f"{platform.platform()}; {cpu_model()}; {os.cpu_count()} cores; Python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}; "
            f"{version}; C flags {' '.join(compiler_flags())}")


# --- W1: the chain ----------------------------------------------------------------------

def chain_matrices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, b): dx/dt = A x + b sin(Ωt) for x = [q, ω] (2n) of the chain."""
    k = np.zeros((n, n))
    c = np.zeros((n, n))
    for i in range(n - 1):
        for mat, v in ((k, K), (c, C)):
            mat[i, i] += v
            mat[i + 1, i + 1] += v
            mat[i, i + 1] -= v
            mat[i + 1, i] -= v
    k[n - 1, n - 1] += K
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-k / J, -c / J]])
    b = np.zeros(2 * n)
    b[n] = AMP / J
    return a, b


def exact_speeds(n: int, grid: np.ndarray) -> np.ndarray:
    """The node speeds on ``grid`` (equally spaced from 0), exactly: x' = A x + b s with
    s' = Ω c, c' = −Ω s (s = sin Ωt, c = cos Ωt), advanced by expm of the augmented matrix
    over one output interval (rounding only, ~1e-14)."""
    a, b = chain_matrices(n)
    omega = 2 * np.pi * FREQ
    m = 2 * n + 2
    aug = np.zeros((m, m))
    aug[: 2 * n, : 2 * n] = a
    aug[: 2 * n, 2 * n] = b
    aug[2 * n, 2 * n + 1] = omega
    aug[2 * n + 1, 2 * n] = -omega
    step = expm(aug * (grid[1] - grid[0]))
    x = np.zeros(m)
    x[2 * n + 1] = 1.0
    out = np.empty((len(grid), n))
    for k in range(len(grid)):
        out[k] = x[n: 2 * n]
        x = step @ x
    return out


class ScipyChain:
    """The chain for solve_ivp: a sparse A (CSR) and the drive, as fast as numpy allows;
    LSODA gets the exact Jacobian (A), so that its stiff mode needs no finite differences."""

    def __init__(self, n: int):
        a, self.b = chain_matrices(n)
        self.jacobian = a
        self.a = scipy.sparse.csr_matrix(a)
        self.n = n
        self.omega = 2 * np.pi * FREQ

    def rhs(self, t, y):
        return self.a @ y + self.b * np.sin(self.omega * t)

    def speeds(self, rtol: float, method: str, grid: np.ndarray) -> np.ndarray:
        extra = {"jac": lambda t, y: self.jacobian} if method == "LSODA" else {}
        sol = solve_ivp(self.rhs, (0, T_END), np.zeros(2 * self.n), method=method,
                        t_eval=grid, rtol=rtol, atol=rtol * 1e-3, **extra)
        return sol.y[self.n: 2 * self.n].T


def pareto(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """(error, time) points no other point beats in both, by increasing error."""
    front: list[tuple[float, float]] = []
    for err, seconds in sorted(points):
        if not front or seconds < front[-1][1]:
            front.append((err, seconds))
    return front


def time_at(points: list[tuple[float, float]], error: float) -> tuple[float | None, str]:
    """A curve's time at ``error`` (log–log interpolation on its Pareto front), and a mark:
    '' interpolated, '<' the curve's cheapest run is already more accurate (its time, an
    upper bound), None beyond the curve's most accurate run."""
    front = pareto([p for p in points if np.isfinite(p[0]) and p[0] > 0])
    if not front or error < front[0][0]:
        return None, ""
    if error >= front[-1][0]:
        return front[-1][1], "<"
    errs = np.log([p[0] for p in front])
    times = np.log([p[1] for p in front])
    return float(np.exp(np.interp(np.log(error), errs, times))), ""


def work_precision(n: int, repeat: int, folder: Path) -> dict:
    """W1 at size n: every method's (error, time) points and the ratio table."""
    grid = np.linspace(0.0, T_END, int(round(T_END / DT_OUT)) + 1)
    exact = exact_speeds(n, grid)
    scale = float(np.max(np.abs(exact)))
    path = folder / f"chain{n}.ptm"
    path.write_text(chain_model(n))
    model = ptmc.load(str(path))
    model.simulate(0.01, backend="c")  # compile and load outside the timing
    curves: dict[str, list[tuple[float, float]]] = {}
    runs = [(f"ptmc {m}", m, False) for m in PTMC_METHODS] + [
        ("ptmc exp. cold", "exponential", True)]
    for name, method, cold in runs:
        curves[name] = points = []
        for rtol in TOLERANCES:
            def once(rtol=rtol, m=method, cold=cold):
                if cold:  # step matrices (the exponentials) and plans made in every run
                    exponential.clear_caches()
                return model.simulate(T_END, backend="c", dt_out=DT_OUT, rtol=rtol,
                                      atol=rtol * 1e-3, method=m, columns=W1_COLUMNS)
            seconds, r = best_of(once, repeat)
            speeds = np.stack([r[f"n{i}.w"] for i in range(n)], axis=1)
            points.append((float(np.max(np.abs(speeds - exact))) / scale, seconds))
    chain = ScipyChain(n)
    for method in SCIPY_METHODS:
        if method == "LSODA" and n > LSODA_UP_TO:
            continue
        curves[method] = points = []
        for rtol in TOLERANCES:
            seconds, speeds = best_of(lambda rtol=rtol, m=method: chain.speeds(rtol, m, grid),
                                      1 if n > 50 else 2)
            points.append((float(np.max(np.abs(speeds - exact))) / scale, seconds))
            if seconds > SLOW_RUN:
                break
    return {"n": n, "curves": curves}


def print_work_precision(result: dict) -> dict[str, list[float]]:
    """The runs and the time-at-equal-error table; the ratios per group of ptmc curves."""
    n, curves = result["n"], result["curves"]
    print(f"\nW1 chain, N = {n}: the runs (max speed error / max speed, time)"
          + (f"; LSODA left out above N = {LSODA_UP_TO}" if n > LSODA_UP_TO else ""))
    for name, points in curves.items():
        text = "  ".join(f"{e:.0e}:{s * 1e3:.3g}ms" for e, s in points)
        print(f"  {name:<15} {text}")
    names = list(curves)
    print(f"\nW1 chain, N = {n}: time at equal error [ms] ('<': its cheapest run is more "
          "accurate; '-': not reached); ratios: best scipy ÷ best of the group")
    print(f"  {'error':>7} " + " ".join(f"{name[5:] if name.startswith('ptmc') else name:>11}"
                                     for name in names)
          + f" {'best scipy':>10} " + " ".join(f"{g:>11}" for g in GROUPS))
    ratios: dict[str, list[float]] = {g: [] for g in GROUPS}
    for error in ERRORS:
        cells, times, scipy_best = [], {}, None
        for name in names:
            seconds, mark = time_at(curves[name], error)
            cells.append(f"{mark}{seconds * 1e3:.3g}" if seconds is not None else "-")
            if seconds is None:
                continue
            if name.startswith("ptmc"):
                times[name] = seconds
            elif not mark:  # a scipy time that is an upper bound would flatter ptmc
                scipy_best = seconds if scipy_best is None else min(scipy_best, seconds)
        row = []
        for group, members in GROUPS.items():
            best = min((times[m] for m in members if m in times), default=None)
            ratio = scipy_best / best if best and scipy_best else None
            if ratio is not None:
                ratios[group].append(ratio)
            row.append(f"{ratio:>10.0f}×" if ratio else f"{'-':>11}")
        print(f"  {error:>7.0e} " + " ".join(f"{c:>11}" for c in cells)
              + f" {scipy_best * 1e3 if scipy_best else float('nan'):>10.3g} " + " ".join(row))
    return ratios


# --- OpenTorsion's transient case ---------------------------------------------------------

def opentorsion_case(repeat: int) -> dict | None:
    try:
        import opentorsion as ot
    except ImportError:
        print("\nOpenTorsion: not installed (pip install opentorsion), skipped")
        return None
    shafts = [ot.Shaft(0, 1, L=None, odl=None, k=5000, c=10),
              ot.Shaft(1, 2, L=None, odl=None, k=500, c=0.8),
              ot.Shaft(3, 4, L=None, odl=None, k=1000, c=5)]
    disks = [ot.Disk(0, I=0.5), ot.Disk(1, I=0.1), ot.Disk(2, I=0.5, c=0.2),
             ot.Disk(3, I=0.1, c=0.2), ot.Disk(4, I=1, c=5)]
    parent = ot.Gear(2, 0, 10)
    assembly = ot.Assembly(shafts, disks, gear_elements=[parent, ot.Gear(3, 0, 80,
                                                                          parent=parent)])
    t = np.linspace(0.0, 6.0, 6001)

    def dsim():
        excitation = ot.TransientExcitation(4, t)
        excitation.add_transient(0, np.full_like(t, 10.0))
        excitation.add_transient(3, -30.0 * (t >= 3.0))
        return assembly.dsim(excitation)

    dsim_s, (torques, speeds, _) = best_of(dsim, 5)
    model = ptmc.load(str(HERE / "opentorsion_transient.ptm"))
    settings = {"default (dopri5, rtol 1e-6)": dict(rtol=1e-6, atol=1e-9),
                "dopri5, rtol 1e-10": dict(rtol=1e-10, atol=1e-13),
                "dop853, rtol 1e-12": dict(rtol=1e-12, atol=1e-15, method="dop853"),
                "exponential, rtol 1e-10": dict(rtol=1e-10, method="exponential")}
    runs = {}
    for label, options in settings.items():
        options = {**options, "columns": OT_COLUMNS}
        model.simulate(6.0, dt_out=DT_OUT, **options)
        seconds, r = best_of(lambda o=options: model.simulate(6.0, dt_out=DT_OUT, **o),
                             4 * repeat)
        few, _ = best_of(lambda o=options: model.simulate(6.0, dt_out=1.0, **o), 4 * repeat)
        w = max(np.max(np.abs(r[f"d{i}.w"] - speeds[k])) for k, i in enumerate((0, 1, 2, 4)))
        tau = max(np.max(np.abs(r[f"s{i + 1}.tau"] - torques[i])) for i in range(3))
        runs[label] = dict(seconds=seconds, few=few, speed=w / np.max(np.abs(speeds)),
                           torque=tau / np.max(np.abs(torques)), rows=len(r["time"]),
                           steps=r.metadata["steps"])
    columns = len(r.columns) + 1
    print(f"\nOpenTorsion's transient example, 6 s, rows every 1 ms (6,001 rows of {columns} "
          f"columns: time, angles, speeds, shaft torques, as dsim gives them); "
          f"dsim {dsim_s * 1e3:.1f} ms")
    print(f"  {'ptmc C, in-process':<28} {'time':>9} {'÷ dsim':>7} {'steps':>6} "
          f"{'speeds vs dsim':>15} {'torques vs dsim':>16} {'ns/row/col':>11}")
    for label, run in runs.items():
        per = (run["seconds"] - run["few"]) / (run["rows"] - 7) / columns * 1e9
        run["ratio"], run["per_column"] = dsim_s / run["seconds"], per
        print(f"  {label:<28} {run['seconds'] * 1e3:>7.2f}ms {run['ratio']:>6.0f}× "
              f"{run['steps']:>6} {run['speed']:>15.1e} {run['torque']:>16.1e} {per:>11.1f}")
    print("  (differences: the largest over all rows, relative to the largest |value|)")
    default = settings["default (dopri5, rtol 1e-6)"]
    cost = {}
    for kept in (None, OT_COLUMNS, "*.w"):
        o = {**default, "columns": kept}
        many, r = best_of(lambda o=o: model.simulate(6.0, dt_out=DT_OUT, **o), 4 * repeat)
        few, _ = best_of(lambda o=o: model.simulate(6.0, dt_out=1.0, **o), 4 * repeat)
        cost[kept] = ((many - few) / (len(r.time) - 7), len(r.columns) + len(r.energies) + 1)
    print("  an output row (default settings; 6,001 rows minus 7): "
          + "; ".join(f"{kept or 'all'} ({count} columns) {per * 1e9:.0f} ns"
                      for kept, (per, count) in cost.items()))
    runs["row_cost"] = cost
    return runs


# --- hybrid models ---------------------------------------------------------------------

def hybrid_runs(repeat: int) -> dict:
    clutches = ptmc.load("stdlib:modelica_coupled_clutches")
    options = {"dt_out": 0.01, "rtol": 1e-6, "atol": 1e-9}
    clutches.simulate(1.5, **options)
    cc, r = best_of(lambda: clutches.simulate(1.5, **options), 4 * repeat)
    ptu = ptmc.load("stdlib:seed001_ptu")
    ptu.simulate(15.0)
    thesis, p = best_of(lambda: ptu.simulate(15.0), repeat)
    print(f"\ncoupled clutches, 1.5 s, rtol 1e-6, C in-process: {cc * 1e3:.3f} ms "
          f"({len(r.events)} events, {r.metadata['steps']} steps)")
    print(f"PTU thesis run (stdlib:seed001_ptu, 15 s, defaults), C in-process: {thesis:.4f} s "
          f"({len(p.events)} events, {p.metadata['steps']} steps)")
    return {"clutches": cc, "ptu": thesis}


def other_benches() -> None:
    for script, args in (("c_build.py", []),
                         ("modal_scale.py", ["--sizes", "300", "2000", "--dense-up-to", "300"]),
                         ("parameters_scale.py", ["--sizes", "2000", "4000"])):
        print(f"\n$ python bench/{script} {' '.join(args)}", flush=True)
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        subprocess.run([sys.executable, str(HERE / script), *args], check=False, env=env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 200])
    parser.add_argument("--repeat", type=int, default=10)
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall time, or the CPU time of the process (all its threads: "
                        "steadier on a shared machine)")
    parser.add_argument("--skip-slow", action="store_true",
                        help="leave out c_build, modal_scale and parameters_scale")
    args = parser.parse_args()
    start = time.perf_counter()
    if args.clock == "cpu":
        timing.CLOCK = time.process_time
    print("machine:", machine())
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"clock: {args.clock} time; load average {load}")
    summary = []
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            groups = print_work_precision(work_precision(n, args.repeat, Path(folder)))
            for group, ratios in groups.items():
                if ratios:
                    summary.append((f"W1 N = {n}, {group}: best scipy ÷ C, 1e-3…1e-9",
                                    f"{min(ratios):.0f}× … {max(ratios):.0f}×", "≥ 100×",
                                    min(ratios) >= 100))
    runs = opentorsion_case(args.repeat)
    if runs:
        default = runs["default (dopri5, rtol 1e-6)"]
        tight = runs["dopri5, rtol 1e-10"]
        exact = runs["exponential, rtol 1e-10"]
        summary.append(("OpenTorsion 6 s: dsim ÷ C (default / rtol 1e-10 / exponential)",
                        f"{default['ratio']:.0f}× / {tight['ratio']:.0f}× / "
                        f"{exact['ratio']:.0f}×", "≥ 100×",
                        max(default["ratio"], exact["ratio"]) >= 100))
        row, count = runs["row_cost"][None]
        per = row / count * 1e9
        summary.append(("output row cost per column (OpenTorsion, default, all columns)",
                        f"{per:.1f} ns", "≤ ~20 ns", per <= 20))
    hybrid = hybrid_runs(args.repeat)
    summary.append(("coupled clutches, C in-process", f"{hybrid['clutches'] * 1e3:.3f} ms",
                    "≤ 0.3 ms", hybrid["clutches"] <= 3e-4))
    summary.append(("PTU 15 s thesis run, C in-process", f"{hybrid['ptu']:.3f} s", "≤ 0.15 s",
                    hybrid["ptu"] <= 0.15))
    print("\nsummary")
    for name, value, target, met in summary:
        print(f"  {name:<56} {value:>16}   target {target:<9} {'met' if met else 'NOT met'}")
    print(f"(benchmarks above: {time.perf_counter() - start:.0f} s)")
    if not args.skip_slow:
        sys.stdout.flush()
        other_benches()


if __name__ == "__main__":
    main()
