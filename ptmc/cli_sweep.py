"""``ptmc sweep``: a parameter sweep on Dask distributed (see :mod:`ptmc.sweep`).

``--grid NAME=START:STOP:COUNT [UNIT]`` (COUNT values from START to STOP, both included,
evenly spaced) or ``--grid NAME=V1,V2,… [UNIT]``, repeatable: the full-factorial product
of the grids. A value without a unit is in SI units.
"""

from __future__ import annotations

import argparse
import re
import sys

from .core.errors import ModelError, UsageError
from .core.lazy import lazy

np = lazy("numpy")  # imported on first use: `ptmc --help` needs none

_GRID = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_.]*)\s*=\s*([^\s]+)\s*(.*?)\s*\Z")
MAX_MEMBERS = 1_000_000


def add_sweep(sub, common: argparse.ArgumentParser) -> None:
    sweep = sub.add_parser(
        "sweep", parents=[common], help="simulate a grid of parameter sets on Dask",
        description="Simulate every parameter set of a full-factorial grid from t = 0 to "
        "--t-end on Dask distributed (a LocalCluster over all cores, or --scheduler) and "
        "write one labelled dataset (member x time, the parameters as coordinates) to -o.")
    sweep.add_argument("--grid", action="append", required=True, metavar="NAME=SPEC",
                       help="values of one parameter: START:STOP:COUNT or V1,V2,..., "
                       "optionally followed by a unit ('k2=1e3:1e4:10', "
                       "'k2=100:500:5 N*m/deg'); repeatable (full-factorial product)")
    sweep.add_argument("--t-end", type=float, required=True, metavar="T", help="end time [s]")
    sweep.add_argument("--dt-out", type=float, metavar="H",
                       help="output interval [s] (default: t-end/500)")
    sweep.add_argument("--backend", choices=("c", "python"), default="c",
                       help="generated C (default) or the numpy module, on every worker")
    sweep.add_argument("--method", choices=("dopri5", "dop853", "rk4", "exponential"),
                       default="dopri5",
                       help="adaptive Dormand-Prince 5(4) (default), adaptive 8(5,3), "
                       "fixed-step RK4, or exact steps of a linear time-invariant model")
    sweep.add_argument("--rtol", type=float, default=1e-6,
                       help="relative tolerance (dopri5, dop853)")
    sweep.add_argument("--atol", type=float, default=1e-9,
                       help="absolute tolerance (dopri5, dop853)")
    sweep.add_argument("--dt", type=float, help="fixed step [s] (rk4)")
    sweep.add_argument("--state", help="gear state at t = 0 (default: the first declared)")
    sweep.add_argument("--scheduler", metavar="ADDRESS",
                       help="the address of a running Dask scheduler (default: a new "
                       "LocalCluster)")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="worker processes of the LocalCluster (default: all cores)")
    sweep.add_argument("-o", "--output", required=True, metavar="FILE",
                       help="the dataset: .nc (netCDF, needs xarray) or .npz")
    sweep.add_argument("--columns", metavar="LIST", help="compute and keep only these columns: "
                       "comma-separated names or patterns, e.g. '*.w,clutch.tau,energy.*' "
                       "(default: every signal and energy)")
    sweep.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(run=run_sweep)


def parse_grid(text: str, model) -> tuple[str, np.ndarray]:
    """``NAME=START:STOP:COUNT [UNIT]`` or ``NAME=V1,V2,… [UNIT]`` → (name, SI values)."""
    match = _GRID.match(text)
    if not match:
        raise UsageError(f"--grid {text}: expected NAME=START:STOP:COUNT or NAME=V1,V2,... "
                         "(optionally followed by a unit)")
    name, spec, unit = match.groups()
    if name not in model.parameters:
        names = ", ".join(model.parameters)
        raise UsageError(f"--grid {text}: the model has no parameter '{name}'"
                         + (f" (parameters: {names})" if names else ""))
    try:
        if ":" in spec:
            start, stop, count = spec.split(":")
            n = int(count)
            if not 1 <= n <= MAX_MEMBERS:
                raise ValueError
            values = np.linspace(float(start), float(stop), n)
        else:
            values = np.array([float(v) for v in spec.split(",") if v != ""])
    except ValueError:
        raise UsageError(f"--grid {text}: '{spec}' is not START:STOP:COUNT (COUNT a whole "
                         "number from 1) or a list of numbers V1,V2,...") from None
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise UsageError(f"--grid {text}: the values must be finite numbers")
    return name, values * _factor(text, name, unit, model)


def _factor(text: str, name: str, unit: str, model) -> float:
    """The SI value of 1 UNIT, checked against the parameter's dimension."""
    if not unit:
        return 1.0
    from .core.ir import evaluate
    from .dsl.expressions import ExpressionBuilder, describe_dim
    from .dsl.parser import parse_expression
    try:
        q = ExpressionBuilder({}).build(parse_expression(f"1 {unit}"))
    except ModelError as err:
        raise UsageError(f"--grid {text}: {err.first.message}") from None
    dim = next(p.dim for p in model.system.parameters if p.name == name)
    if not (q.dim.compatible(dim) or (q.dim.dimensionless and dim.dimensionless)):
        raise UsageError(f"--grid {text}: '{name}' is {describe_dim(dim)}, but '{unit}' is "
                         f"{describe_dim(q.dim)}")
    return float(evaluate(q.expr, {}))


def run_sweep(model, args: argparse.Namespace) -> int:
    from .runtime.files import check_writable
    from .simulation import check_options
    names = {"t_end": "--t-end", "dt_out": "--dt-out", "rtol": "--rtol", "atol": "--atol",
             "dt": "--dt", "method": "--method"}
    check_options(args.t_end, args.dt_out, args.method, args.rtol, args.atol, args.dt, names)
    if not args.output.endswith((".nc", ".npz")):
        raise UsageError(f"-o {args.output}: a sweep is written to .nc or .npz")
    if args.workers is not None and args.workers < 1:
        raise UsageError("--workers must be at least 1")
    grids = dict(parse_grid(text, model) for text in args.grid)
    if len(grids) != len(args.grid):
        raise UsageError("--grid: each parameter once")
    count = int(np.prod([len(v) for v in grids.values()]))
    if count > MAX_MEMBERS:
        raise UsageError(f"--grid: {count} parameter sets (at most {MAX_MEMBERS})")
    check_writable(args.output)
    result = model.sweep(grids, args.t_end, backend=args.backend, dt_out=args.dt_out,
                         method=args.method, rtol=args.rtol, atol=args.atol, dt=args.dt,
                         state=args.state, scheduler=args.scheduler, workers=args.workers,
                         progress=not args.quiet, columns=args.columns)
    result.save(args.output)
    for failure in result.failures:
        print(f"ptmc: error: {failure.describe(result.units)}", file=sys.stderr)
    meta = result.metadata
    print(f"{result.members} parameter sets ({result.members - len(result.failures)} ok, "
          f"{len(result.failures)} failed) on {meta['workers']} workers in "
          f"{meta['seconds']:g} s: {args.output}", file=sys.stderr)
    return 1 if result.failures else 0
