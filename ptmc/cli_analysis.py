"""The analysis commands of the ``ptmc`` command line: ``spectrum`` (of a results CSV) here,
and, registered from :mod:`.cli_linear` and :mod:`.cli_orders`, the model commands ``frf``,
``linearize``, ``campbell`` and ``order-response`` (see docs/analysis.md).
:func:`add_commands` registers them all on the main parser."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .core.errors import UsageError
from .core.lazy import lazy
from .runtime.files import atomic_path, check_writable, reason, write_atomic

np = lazy("numpy")  # imported on first use: `ptmc --help` needs none
# the names of runtime.spectrum.WINDOWS (a test keeps them equal), without importing it
WINDOW_NAMES = ("rect", "hann", "hamming", "blackman", "flattop")


def add_commands(sub, common: argparse.ArgumentParser) -> None:
    """Add the analysis sub-commands; ``common`` holds FILE, -p and --warnings-as-errors."""
    spec = sub.add_parser(
        "spectrum", help="amplitude spectrum of a results column",
        description="Single-sided amplitude spectrum of one column of a results CSV "
        "(written by 'ptmc simulate'): event rows dropped, uniform grid, mean removed, "
        "window gain corrected; or its order spectrum over a node's angle.")
    spec.add_argument("results", metavar="RESULTS.csv", help="results CSV of ptmc simulate")
    spec.add_argument("--column", required=True, metavar="X", help="column to analyse")
    spec.add_argument("--from", dest="t_from", type=float, metavar="T0",
                      help="start of the interval [s] (default: the first row)")
    spec.add_argument("--to", dest="t_to", type=float, metavar="T1",
                      help="end of the half-open interval [s] (default: the last row)")
    spec.add_argument("--window", choices=WINDOW_NAMES, default="hann",
                      help="window (default hann)")
    spec.add_argument("--orders-of", metavar="NODE",
                      help="order spectrum over the angle of NODE (cycles per revolution)")
    spec.add_argument("--member", type=int, metavar="K",
                      help="the member of a batch results file to analyse")
    _output_options(spec, csv=True, peaks=True)
    spec.set_defaults(run=_spectrum, needs_model=False)
    from .cli_linear import add_commands as add_linear
    from .cli_orders import add_commands as add_orders
    add_linear(sub, common)
    add_orders(sub, common)


def _output_options(parser: argparse.ArgumentParser, *, csv: bool, peaks: bool) -> None:
    parser.add_argument("--json", action="store_true", help="print JSON")
    if csv:
        parser.add_argument("-o", "--output", metavar="FILE",
                            help="write the table to FILE (.csv or .json)")
    if peaks:
        parser.add_argument("--peaks", type=int, default=10, metavar="N",
                            help="list at most N peaks (default 10)")
    parser.add_argument("--plot", metavar="PNG", help="draw the result to a PNG file")


# ---- shared helpers -----------------------------------------------------------------------

def check_outputs(args: argparse.Namespace) -> None:
    """Before any work: -o has a known kind, and every output file can be written."""
    output = getattr(args, "output", None)
    kinds = getattr(args, "output_kinds", (".csv", ".json"))
    if output is not None and not output.endswith(kinds):
        raise UsageError(f"-o {output}: the file name ends in {' or '.join(kinds)}")
    for path in (output, getattr(args, "plot", None)):
        if path is not None:
            check_writable(path)
    if output is not None and args.plot is not None and Path(output).resolve() == \
            Path(args.plot).resolve():
        raise UsageError(f"-o and --plot name the same file {output}")
    if getattr(args, "peaks", 1) < 1:
        raise UsageError(f"--peaks must be a positive integer, not {args.peaks}")


def plot(path: str, function: str, *args, **kwargs) -> None:
    """Draw with ``runtime.analysis_plots.FUNCTION`` into ``path`` (atomically); without
    matplotlib a usage error."""
    from .cli import _writing
    from .runtime import analysis_plots
    from .runtime.plot import PlotUnavailable
    try:
        with _writing(path), atomic_path(path) as tmp:
            getattr(analysis_plots, function)(tmp, *args, **kwargs)
    except PlotUnavailable as err:
        raise UsageError(str(err)) from None


def write_table(path: str, header: list[str], columns: list, document: dict) -> None:
    """``-o FILE``: the columns as CSV (``.csv``), or the JSON document (``.json``)."""
    from .cli import _writing
    if path.endswith(".json"):
        text = json.dumps(document, indent=2) + "\n"
    else:
        rows = np.column_stack([np.asarray(c, dtype=float) for c in columns])
        text = ",".join(header) + "\n" + "".join(
            ",".join(repr(float(x) + 0.0) for x in row) + "\n" for row in rows)
    with _writing(path):
        write_atomic(path, text)


def unit_label(unit: str) -> str:
    return f" [{unit}]" if unit else ""


# ---- spectrum ---------------------------------------------------------------------------

def read_results(path: str) -> dict[str, np.ndarray]:
    """The columns of a results CSV; a file that cannot be read or is not one is a usage
    error."""
    import csv
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        raise UsageError(f"cannot read {path}: {reason(err)}") from None
    except (UnicodeDecodeError, csv.Error):
        raise UsageError(f"{path} is not a results CSV (not UTF-8 text)") from None
    if not rows or "time" not in rows[0]:
        raise UsageError(f"{path} is not a results CSV: its first line must be the header "
                         "with a 'time' column")
    header = rows[0]
    try:
        body = np.array([[float(x) for x in row] for row in rows[1:] if row], dtype=float)
    except ValueError:
        raise UsageError(f"{path} is not a results CSV: a row holds something that is not "
                         "a number") from None
    if body.ndim != 2 or body.shape[1] != len(header):
        raise UsageError(f"{path} is not a results CSV: its rows do not all have "
                         f"{len(header)} values")
    return {name: body[:, k] for k, name in enumerate(header)}


def _spectrum(_model, args: argparse.Namespace) -> int:
    from .runtime.spectrum import column_unit, spectrum
    check_outputs(args)
    table = read_results(args.results)
    if "member" in table:
        members = np.unique(table["member"]).astype(int)
        if args.member is None:
            raise UsageError(f"{args.results} holds a batch of {len(members)} runs: choose "
                             "one with --member K")
        if args.member not in members:
            raise UsageError(f"--member {args.member}: the file holds members "
                             f"{members[0]} to {members[-1]}")
        pick = table["member"] == args.member
        table = {k: v[pick] for k, v in table.items() if k != "member"}
    elif args.member is not None:
        raise UsageError(f"--member: {args.results} holds a single run")
    if args.column not in table or args.column == "time":
        names = [n for n in table if n != "time"]
        raise UsageError(f"no column '{args.column}' in {args.results} (columns: "
                         f"{', '.join(names)})")
    angle = None
    if args.orders_of is not None:
        angle = _angle(table, args.orders_of, args.results)
    unit = column_unit(args.column)
    result = spectrum(table["time"], table[args.column], column=args.column, unit=unit,
                      t_from=args.t_from, t_to=args.t_to, window=args.window, angle=angle,
                      reference=args.orders_of, peaks=args.peaks)
    doc = result.as_dict()
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        for line in spectrum_text(result, args.results):
            print(line)
    if args.output:
        write_table(args.output, [result.axis, "amplitude"], [result.x, result.amplitude],
                    doc)
    if args.plot:
        plot(args.plot, "plot_spectrum", result.x, result.amplitude,
             [p.x for p in result.peaks], [p.amplitude for p in result.peaks],
             axis=result.axis, unit=result.unit,
             title=f"{args.column}: {spectrum_caption(result)}")
    return 0


def _angle(table: dict[str, np.ndarray], node: str, path: str) -> np.ndarray:
    if f"{node}.phi" in table:
        return table[f"{node}.phi"]
    if f"{node}.w" in table:
        w, t = table[f"{node}.w"], table["time"]
        return np.concatenate([[0.0], np.cumsum(np.diff(t) * (w[1:] + w[:-1]) / 2)])
    raise UsageError(f"--orders-of {node}: {path} has neither '{node}.phi' nor '{node}.w'")


def spectrum_caption(result) -> str:
    over = (f"orders of {result.reference} over {result.revolutions} revolutions"
            if result.axis == "order" else "amplitude spectrum")
    return (f"{over}, {result.t_from:.6g} to {result.t_to:.6g} s, {result.samples} samples, "
            f"{result.window} window, resolution {result.resolution:.6g}"
            f"{'' if result.axis == 'order' else ' Hz'}")


def spectrum_text(result, source: str) -> list[str]:
    unit = unit_label(result.unit)
    lines = [f"{result.column}{unit} in {source}: {spectrum_caption(result)}"]
    if result.resampled and result.axis != "order":
        lines.append("note: the rows are not on one uniform grid: resampled by linear "
                     "interpolation")
    axis = "order" if result.axis == "order" else "frequency [Hz]"
    lines.append(f"peaks (largest first):  {axis:>14}  {'amplitude' + unit:>18}")
    lines += [f"{'':24}{p.x:>14.6g}  {p.amplitude:>18.6g}" for p in result.peaks]
    if not result.peaks:
        lines.append(f"{'':24}(none: the signal is constant)")
    return lines


def print_lines(lines: list[str]) -> None:
    sys.stdout.write("".join(line + "\n" for line in lines))
