"""The ``ptmc`` command line.

Exit status: 0 success, 1 model error (located diagnostics on stderr), 2 usage error.
A Python traceback is never shown unless ``PTMC_DEBUG=1`` is set.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__
from .cli_analysis import add_commands, plot
from .core.diagnostics import Diagnostic, Span
from .core.errors import (
    Interrupted,
    ModelError,
    OutputError,
    PtmcError,
    SimulationError,
    UsageError,
    cli_spelling,
)
from .runtime.files import atomic_path, check_writable, reason, write_atomic
from .runtime.modal_report import FREQUENCY_UNITS

if TYPE_CHECKING:  # imported where used: `ptmc --help` needs none of them
    from .api import Model
    from .runtime.results import Results


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``ptmc ARGS``; the exit status (0 ok, 1 model or run failed,
    2 usage). Messages name options as flags (``--dt-out``, ``-p k2=…``)."""
    with cli_spelling():
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    model = None
    try:
        if not getattr(args, "needs_model", True):
            return args.run(None, args)
        overrides = _overrides(args.param)
        from .api import load
        model = load(args.file, overrides)
        if _report(model.warnings, args):
            return 1
        status = args.run(model, args)
        return 1 if _report(getattr(args, "run_warnings", ()), args) else status
    except ModelError as err:
        print(err.render(), file=sys.stderr)
        return 1
    except UsageError as err:
        print(f"ptmc: error: {err}", file=sys.stderr)
        return 2
    except Interrupted as err:
        print(f"ptmc: interrupted: {err}", file=sys.stderr)
        if getattr(err, "note", None):
            print(f"ptmc: note: {err.note}", file=sys.stderr)
        return 130
    except SimulationError as err:
        print(Diagnostic(_failure_span(model, err), f"simulation failed: {err}").render(),
              file=sys.stderr)
        if getattr(err, "note", None):
            print(f"ptmc: note: {err.note}", file=sys.stderr)
        return 1
    except PtmcError as err:  # an output that could not be written, and the like
        print(f"ptmc: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as err:  # never a traceback for users; PTMC_DEBUG=1 shows it
        if os.environ.get("PTMC_DEBUG"):
            raise
        print(f"ptmc: internal error: {type(err).__name__}: {err} "
              "(set PTMC_DEBUG=1 for the traceback)", file=sys.stderr)
        return 3


class _Formatter(argparse.HelpFormatter):
    """Help that shows every option's default: the value (``(default: 1e-06)``), ``off``
    for a flag, or what a help text says happens without the option."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.required:
            return f"{text} (required)"
        if "default" in text or action.default is argparse.SUPPRESS or not \
                action.option_strings:
            return text
        if action.default is False:
            return f"{text} (default: off)"
        if action.default in (None, []):
            return f"{text} (default: none)"
        return f"{text} (default: %(default)s)"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ptmc", formatter_class=_Formatter, description="Powertrain torsional model "
        "compiler: check .ptm models, print their symbolic matrices per gear state, "
        "analyse their modes and frequency responses, simulate them (single runs and "
        "sweeps) and emit standalone Python, C or an FMU.")
    parser.add_argument("--version", action="version", version=f"ptmc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("file", metavar="FILE", help="model file, or stdlib:NAME for a "
                        "bundled model")
    common.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override a parameter; VALUE may carry a unit "
                        "('k2=1500 N*m/deg'); without a unit it is taken in SI units")
    common.add_argument("--warnings-as-errors", action="store_true",
                        help="fail (exit 1) when the model or the run has warnings")

    check = sub.add_parser("check", parents=[common], help="check a model",
                           formatter_class=_Formatter,
                           description="Check a model; print a one-line summary.")
    check.set_defaults(run=_check)

    matrices = sub.add_parser("matrices", parents=[common], help="print reduced M, C, K",
                              formatter_class=_Formatter,
                              description="Print the reduced inertia, damping and stiffness "
                              "matrices of one gear state.")
    matrices.add_argument("--state", help="gear state (default: the first declared)")
    matrices.add_argument("--numeric", action="store_true",
                          help="evaluate entries at the parameter values")
    matrices.add_argument("--format", choices=("text", "latex", "json"), default="text",
                          help="how the matrices are printed")
    matrices.add_argument("--at", type=float, metavar="T",
                          help="freeze time-varying gear ratios at time T [s]")
    matrices.set_defaults(run=_matrices)

    modes = sub.add_parser("modes", parents=[common], help="natural frequencies and shapes",
                           formatter_class=_Formatter,
                           description="Undamped and damped modes of one gear state.")
    modes.add_argument("--state", help="gear state (default: the first declared)")
    modes.add_argument("--json", action="store_true", help="print JSON")
    modes.add_argument("--at", type=float, metavar="T",
                       help="freeze time-varying gear ratios at time T [s]")
    modes.add_argument("--max-modes", type=int, metavar="N",
                       help="show only the first N modes (lowest frequencies)")
    modes.add_argument("--units", choices=tuple(FREQUENCY_UNITS), default="hz",
                       help="frequency unit of the text table: hz (default), rpm or cpm "
                       "(cycles per minute)")
    modes.add_argument("--plot", metavar="PNG", help="draw the mode shapes to a PNG file")
    modes.add_argument("--t", type=float, metavar="T", dest="at_time",
                       help="linearise at the state a simulation reaches at time T [s]")
    modes.add_argument("--equilibrium", action="store_true",
                       help="linearise at the static equilibrium under the loads at t = 0")
    modes.set_defaults(run=_modes)

    sim = sub.add_parser("simulate", parents=[common], help="simulate a transient",
                         formatter_class=_Formatter,
                         description="Simulate from t = 0 to --t-end and write the results "
                         "(CSV: time, NODE.phi, NODE.w per node, ELEMENT.tau, probes; SI).")
    sim.add_argument("--t-end", type=float, required=True, metavar="T", help="end time [s]")
    sim.add_argument("--dt-out", type=float, metavar="H",
                     help="output interval [s] (default: t-end/500)")
    sim.add_argument("--backend", choices=("c", "python"), default="c",
                     help="c: the generated C, in-process; python: the generated numpy "
                     "module")
    sim.add_argument("--method", choices=("dopri5", "dop853", "rk4", "exponential"),
                     default="dopri5",
                     help="dopri5: adaptive Dormand-Prince 5(4); dop853: adaptive "
                     "Dormand-Prince 8(5,3), for tight tolerances; rk4: fixed-step RK4 "
                     "(give --dt); exponential: exact steps of a linear time-invariant "
                     "model (stiff chains cost nothing)")
    sim.add_argument("--rtol", type=float, default=1e-6,
                     help="relative tolerance (dopri5, dop853)")
    sim.add_argument("--atol", type=float, default=1e-9,
                     help="absolute tolerance (dopri5, dop853)")
    sim.add_argument("--dt", type=float, help="fixed step [s] of rk4 (default: none; rk4 "
                     "needs it)")
    sim.add_argument("--state", help="gear state at t = 0 (default: the first declared)")
    sim.add_argument("-o", "--output", metavar="FILE",
                     help="write results to FILE (.csv or .npz; '-': CSV on stdout; "
                          f"{os.devnull}: none); default: CSV on stdout")
    sim.add_argument("--energies", action="store_true",
                     help="add energy.kinetic, .potential, .dissipated, .input to the CSV")
    sim.add_argument("--columns", metavar="LIST", help="compute and write only these "
                     "columns (besides time): comma-separated names or patterns, e.g. "
                     "'*.w,clutch.tau' (default: all; --energies adds the energies); "
                     "element torques, probes and energies are computed only when asked for")
    sim.add_argument("--plot", metavar="PNG", help="plot the run to a PNG file (default: "
                     "no plot); it shows by default "
                     "the speeds of nodes with inertia, the torques of elements that carry "
                     "load and the probes, with the event times marked")
    sim.add_argument("--signals", metavar="LIST", help="what --plot draws: comma-separated "
                     "signal names or patterns, e.g. 'engine.w,wheel*.w,*.tau' (default: "
                     "see --plot)")
    sim.add_argument("--speed-unit", choices=("rad/s", "rpm"), default="rad/s",
                     help="unit of the plotted speeds")
    sim.add_argument("--angle-unit", choices=("rad", "deg"), default="rad",
                     help="unit of the plotted angles")
    sim.add_argument("--events", metavar="CSV",
                     help="write the event log (time,element,from,to) to a CSV file "
                     "(default: none written)")
    sim.add_argument("-q", "--quiet", action="store_true",
                     help="no progress bar (it shows only on a terminal, for runs longer "
                     "than about a second)")
    sim.set_defaults(run=_simulate)

    emit = sub.add_parser("emit", parents=[common], help="write generated code",
                          formatter_class=_Formatter,
                          description="Write the standalone generated code of the model.")
    emit.add_argument("--target", choices=("python", "c", "fmu"), required=True,
                      help="python: a numpy module; c: the model's C source and header with "
                      "ptmc's engine (a main() included); fmu: an FMI 2.0 FMU for model exchange "
                      "and co-simulation written to the file -o, built with $CC (needs "
                      "fmpy's FMI headers)")
    emit.add_argument("-o", "--output", metavar="DIR|FMU", required=True,
                      help="output folder (python, c) or .fmu file (fmu)")
    emit.set_defaults(run=_emit)
    add_commands(sub, common)
    from .cli_sweep import add_sweep
    add_sweep(sub, common)
    for command in sub.choices.values():  # the analysis commands' help shows defaults too
        command.formatter_class = _Formatter
    return parser


def _report(warnings, args: argparse.Namespace) -> bool:
    """Print warnings on stderr; True when --warnings-as-errors makes them fail the run."""
    for warning in warnings:
        print(warning.render(), file=sys.stderr)
    if warnings and args.warnings_as_errors:
        print(f"ptmc: error: {_count(len(warnings), 'warning')}, treated as errors "
              "(--warnings-as-errors)", file=sys.stderr)
        return True
    return False


def _failure_span(model: Model | None, err: SimulationError) -> Span | None:
    """Where a runtime error points: the scheduled action that caused it, else the element
    it names (None: unlocated)."""
    if model is None:
        return None
    schedules = model.system.schedules
    if err.schedule is not None and 0 <= err.schedule < len(schedules):
        return schedules[err.schedule].span
    if err.element is None:
        return None
    return next((e.span for e in model.system.elements if e.name == err.element), None)


def _overrides(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise UsageError(f"-p expects NAME=VALUE, got '{item}'")
        if name in out:
            raise UsageError(f"-p {name} is given twice ({name}={out[name]} and "
                             f"{name}={value}): give each parameter once")
        out[name] = value
    return out


def _check(model: Model, args: argparse.Namespace) -> int:
    states = ", ".join(f"{s} ({len(model.coordinates(s))} DOF)" for s in model.states)
    counts = ", ".join(_count(len(items), word) for items, word in (
        (model.nodes, "node"), (model.elements, "element"), (model.parameters, "parameter")))
    print(f"{model.name}: ok — {counts}; states: {states}")
    return 0


def _count(number: int, word: str) -> str:
    return f"{number} {word}" + ("" if number == 1 else "s")


def _matrices(model: Model, args: argparse.Namespace) -> int:
    from .compiler import printing
    reduced = model.free_vibration(args.state, args.at)
    if args.format == "json":
        doc = printing.json_document(model.system, reduced, args.numeric)
        print(json.dumps(doc, indent=2))
    elif args.format == "latex":
        print(printing.latex_listing(model.system, reduced, args.numeric), end="")
    else:
        print(printing.text_listing(model.system, reduced, args.numeric), end="")
    return 0


def _modes(model: Model, args: argparse.Namespace) -> int:
    from .analysis import check_count, node_shapes
    from .runtime.modal import describe_instability
    from .runtime.modal_report import frequency_unit, mode_table
    label, factor = frequency_unit(args.units)
    check_count(args.max_modes, "--max-modes")
    if args.plot:
        check_writable(args.plot)
    point = {"t": args.at_time, "equilibrium": args.equilibrium}
    all_modes = model.modes(args.state, args.at, **point)
    state = args.state if args.state is not None else model.states[0]
    coordinates = model.coordinates(state)
    modes = all_modes[:args.max_modes] if args.max_modes is not None else all_modes
    if args.json:
        doc = model.modes_json(args.state, args.at, **point)
        doc["modes"] = [m.as_dict() for m in modes]
        print(json.dumps(doc, indent=2))
    else:
        shown = "" if len(modes) == len(all_modes) else f", first {len(modes)} modes shown"
        print(f"model {model.name}, state {state} ({len(coordinates)} DOF{shown})")
        for element, regime in model.regimes().items():
            print(f"{element}: {regime} at the initial angles (its stiffness there)")
        for line in mode_table(modes, coordinates, args.units):
            print(line)
    if args.plot:
        nodes, shapes = node_shapes(model, args.state, modes)
        titles = [_mode_title(m, label, factor) for m in modes]
        plot(args.plot, "plot_mode_shapes", nodes, shapes, titles,
              title=f"{model.name}, state {state}: mode shapes",
              eliminated=[q not in coordinates for q in nodes])
    problem = describe_instability(all_modes)
    if problem is not None:
        sys.stdout.flush()
        print(Diagnostic(None, f"state '{state}' is unstable: {problem}").render(),
              file=sys.stderr)
        return 1
    return 0


def _mode_title(mode, label: str, factor: float) -> str:
    if mode.unstable:
        return f"mode {mode.index}: unstable ({mode.instability})"
    if mode.rigid:
        return f"mode {mode.index}: rigid body (0 {label})"
    zeta = "" if mode.damping_ratio is None else f", ζ = {mode.damping_ratio:.4g}"
    return f"mode {mode.index}: f = {mode.frequency_hz * factor:.6g} {label}{zeta}"


CLI_NAMES = {"t_end": "--t-end", "dt_out": "--dt-out", "rtol": "--rtol", "atol": "--atol",
             "dt": "--dt", "method": "--method"}


def _simulate(model: Model, args: argparse.Namespace) -> int:
    from .simulation import check_options
    check_options(args.t_end, args.dt_out, args.method, args.rtol, args.atol, args.dt,
                  CLI_NAMES)
    _check_outputs(args)
    _check_signals(model, args)
    try:
        results = model.simulate(args.t_end, backend=args.backend, dt_out=args.dt_out,
                                 method=args.method, rtol=args.rtol, atol=args.atol,
                                 dt=args.dt, state=args.state, progress=not args.quiet,
                                 columns=_columns(args))
    except SimulationError as err:
        if err.results is not None and len(err.results.time):
            _write_results(err.results, args)
            if _is_null(args.output):
                raise
            where = "standard output" if _results_to_stdout(args) else args.output
            rows = len(err.results.time)
            err.note = (f"the {_count(rows, 'row')} computed up to t = "
                        f"{err.results.time[-1]:.9g} s {'was' if rows == 1 else 'were'} "
                        f"written to {where}")
        raise
    _write_results(results, args)
    args.run_warnings = results.warnings  # printed by main once the command is done
    return 0


STDOUT = "-"  # -o -: the results as CSV on standard output (as without -o)


def _is_null(path: str | None) -> bool:
    """Whether ``path`` is the null device (the results are then not written at all)."""
    if path is None or path == STDOUT:
        return False
    try:
        return os.path.realpath(path) == os.path.realpath(os.devnull) or (
            os.path.exists(path) and os.path.samefile(path, os.devnull))
    except (OSError, ValueError):
        return False


def _results_to_stdout(args: argparse.Namespace) -> bool:
    return args.output is None or args.output == STDOUT


def _columns(args: argparse.Namespace) -> list[str] | None:
    """The columns a run keeps: --columns' patterns (with the energies for --energies), or
    None for all."""
    if args.columns is None:
        return None
    return [*args.columns.split(","), *(["energy.*"] if args.energies else [])]


def _check_signals(model: Model, args: argparse.Namespace) -> None:
    """Before simulating: --signals goes with --plot, and each of its patterns names a
    signal of the model (one of --columns, when given)."""
    if args.signals is None:
        return
    if not args.plot:
        raise UsageError("--signals chooses what --plot draws: give --plot PNG as well")
    import fnmatch
    names = [f"{n}.{q}" for n in model.nodes for q in ("phi", "w")]
    names += [f"{e}.tau" for e in model.elements] + list(model.probes)
    if args.columns is not None:
        kept = [p.strip() for p in args.columns.split(",")]
        names = [n for n in names if any(fnmatch.fnmatch(n, p) for p in kept)]
    for pattern in (p.strip() for p in args.signals.split(",")):
        if pattern and not fnmatch.filter(names, pattern):
            which = "signals" if args.columns is None else "signals that --columns keeps"
            raise UsageError(f"--signals: '{pattern}' matches no signal ({which}: "
                             f"{', '.join(names)})")


def _check_outputs(args: argparse.Namespace) -> None:
    """Before simulating: the results file's kind, and that every output file (-o,
    --events, --plot) can be written and is named once. ``-o -`` is standard output and
    ``-o /dev/null`` (the null device) writes no results."""
    if (not _results_to_stdout(args) and not _is_null(args.output)
            and not args.output.endswith((".csv", ".npz"))):
        raise UsageError(f"-o {args.output}: the results file ends in .csv or .npz (or is "
                         f"'-' for standard output, or {os.devnull})")
    named: dict[str, str] = {}
    for option, path in (("-o", args.output), ("--events", args.events),
                         ("--plot", args.plot)):
        if path is None or (option == "-o" and (path == STDOUT or _is_null(path))):
            continue
        check_writable(path)
        same = named.setdefault(os.path.realpath(path), option)
        if same != option:
            raise UsageError(f"{same} and {option} name the same file {path}")


def _write_results(results: Results, args: argparse.Namespace) -> None:
    """Write the results (stdout, or -o), the event log and the plot; each file appears
    complete or not at all (an earlier file of that name stays as it was)."""
    if _results_to_stdout(args):
        for block in results.csv_blocks(energies=args.energies):
            sys.stdout.write(block)
    elif not _is_null(args.output):
        with _writing(args.output):
            if args.output.endswith(".npz"):
                results.to_npz(args.output)
            else:
                results.to_csv(args.output, energies=args.energies)
    with _writing(args.events):
        if args.events:
            results.events_csv(args.events)
    if args.plot:
        from .runtime.plot import PlotUnavailable, plot_results
        try:
            with _writing(args.plot), atomic_path(args.plot) as tmp:
                plot_results(results, tmp, signals=args.signals,
                             speed_unit=args.speed_unit, angle_unit=args.angle_unit)
        except PlotUnavailable as err:
            raise UsageError(str(err)) from None


@contextlib.contextmanager
def _writing(path: str | Path | None) -> Iterator[None]:
    """An OSError inside the block becomes ``could not write PATH: reason`` (exit 1)."""
    try:
        yield
    except OSError as err:
        raise OutputError(path, reason(err)) from None


def _emit(model: Model, args: argparse.Namespace) -> int:
    if args.target == "fmu":
        if not args.output.endswith(".fmu"):
            raise UsageError(f"-o {args.output}: an FMU file ends in .fmu")
        check_writable(args.output)
        with _writing(args.output):
            print(model.export_fmu(args.output))
        return 0
    files = model.emit(args.target)
    folder = Path(args.output)
    with _writing(folder):
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError(f"{folder} is a file, not a folder")
        folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        with _writing(folder / name):
            write_atomic(folder / name, text)
        print(folder / name)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
