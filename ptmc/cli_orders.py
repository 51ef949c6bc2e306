"""``ptmc campbell`` and ``ptmc order-response``: analyses over the speed of a reference
node (see runtime/orders.py and docs/analysis.md)."""

from __future__ import annotations

import argparse
import csv
import json
import math
from typing import TYPE_CHECKING

from .cli_analysis import plot, print_lines
from .cli_linear import SPEED_UNITS, _outputs, _point, _point_options, parse_grid
from .core.errors import UsageError
from .runtime.files import reason

if TYPE_CHECKING:  # imported where used: `ptmc --help` stays light
    from .runtime.orders import Excitation


def add_commands(sub, common: argparse.ArgumentParser) -> None:
    camp = sub.add_parser(
        "campbell", parents=[common], help="Campbell diagram and critical speeds",
        description="Natural frequencies of every gear state against the speed of a "
        "reference node, with order lines; their crossings are the critical speeds.")
    camp.add_argument("--orders", required=True, metavar="K1,K2,…",
                      help="orders (cycles per revolution of the reference node)")
    camp.add_argument("--speed", required=True, nargs="+", metavar="RANGE",
                      help="speed range START:STOP, optionally followed by a unit: rpm "
                      "(default), rad/s, Hz")
    camp.add_argument("--of", required=True, metavar="NODE", help="the reference node")
    camp.add_argument("--state", help="only this gear state (default: every state)")
    camp.add_argument("--json", action="store_true", help="print JSON")
    camp.add_argument("-o", dest="table", metavar="FILE",
                      help="write the crossings to FILE (.csv or .json)")
    camp.add_argument("--plot", metavar="PNG", help="draw the Campbell diagram to a PNG")
    camp.set_defaults(run=_campbell)

    order = sub.add_parser(
        "order-response", parents=[common], help="steady-state response to engine orders",
        description="Steady-state vibratory torque of every element and speed amplitude of "
        "every node over a speed range, under harmonic torques A*sin(k*theta + phase) of "
        "the orders k of a reference node's angle theta (superposed over the orders).")
    order.add_argument("--of", required=True, metavar="NODE", help="the reference node")
    order.add_argument("--speed", required=True, nargs="+", metavar="RANGE",
                       help="speeds START:STOP:STEP, START:STOP (500) or N1,N2,…, "
                       "optionally followed by a unit: rpm (default), rad/s, Hz")
    order.add_argument("--excite", action="append", default=[], metavar="AT:ORDER:AMP[:PHASE]",
                       help="a harmonic torque at a node or torque source AT: order, "
                       "amplitude [N*m], phase [deg] (repeatable)")
    order.add_argument("--harmonics", metavar="CSV",
                       help="a table of excitations: header at,order,amplitude[,phase_deg]"
                       "[,speed_rpm] (N*m, deg, rpm; with speed_rpm a table over speed)")
    order.add_argument("--output", action="append", metavar="OUT",
                       help="an output (repeatable; default: every element torque and node "
                       "speed)")
    _point_options(order)
    order.add_argument("--json", action="store_true", help="print JSON")
    order.add_argument("-o", dest="table", metavar="FILE",
                       help="write the table (speed and Σ|Y_k| per output) to .csv or .json")
    order.add_argument("--peaks", type=int, default=5, metavar="N",
                       help="list at most N peaks per output (default 5)")
    order.add_argument("--plot", metavar="PNG", help="draw the amplitudes to a PNG file")
    order.set_defaults(run=_order_response)


def _speed_range(args) -> tuple[float, float]:
    speeds, _ = parse_grid(args.speed, "--speed", SPEED_UNITS, "rpm")
    if len(speeds) < 2:
        raise UsageError("--speed: give a range START:STOP")
    return float(speeds.min()), float(speeds.max())


def _orders(text: str) -> list[float]:
    try:
        return [float(k) for k in text.split(",")]
    except ValueError:
        raise UsageError(f"--orders '{text}': expected numbers separated by commas") from None


# ---- campbell -----------------------------------------------------------------------------

def _campbell(model, args) -> int:
    _outputs(args)
    lo, hi = _speed_range(args)
    states = [args.state] if args.state else None
    diagram = model.campbell(_orders(args.orders), [lo, hi], args.of, states)
    doc = diagram.as_dict()
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        lines = [f"Campbell diagram of model {model.name} over {lo:.6g} to {hi:.6g} rpm of "
                 f"{args.of}, orders {', '.join(f'{k:g}' for k in diagram.orders)}"]
        for state, modes in diagram.frequencies.items():
            listed = ", ".join(f"mode {i} {f:.6g} Hz" for i, f in modes) or "none (no "\
                "elastic mode)"
            lines.append(f"state {state}: natural frequencies {listed}")
        lines.append(f"critical speeds (order line meets a natural frequency, "
                     f"n = 60*f/k): {len(diagram.crossings)}")
        lines.append(f"  {'speed [rpm]':>12}  {'order':>6}  {'f [Hz]':>10}  state, mode")
        lines += [f"  {c.speed_rpm:>12.6g}  {c.order:>6g}  {c.frequency_hz:>10.6g}  "
                  f"{c.state}, mode {c.mode}" for c in diagram.crossings]
        print_lines(lines)
    if args.table:
        _write(args.table, doc, ["speed_rpm", "order", "frequency_hz", "state", "mode"],
               [[c.speed_rpm, c.order, c.frequency_hz, c.state, c.mode]
                for c in diagram.crossings])
    if args.plot:
        plot(args.plot, "plot_campbell", (lo, hi), diagram.orders, diagram.frequencies,
             [(c.speed_rpm, c.frequency_hz) for c in diagram.crossings],
             reference=args.of, title=f"{model.name}: Campbell diagram")
    return 0


def _write(path: str, doc: dict, header: list[str], rows: list[list]) -> None:
    from .cli import _writing
    from .runtime.files import write_atomic
    if path.endswith(".json"):
        text = json.dumps(doc, indent=2) + "\n"
    else:
        def cell(v):
            return repr(float(v) + 0.0) if isinstance(v, float) else str(v)
        text = ",".join(header) + "\n" + "".join(",".join(cell(v) for v in row) + "\n"
                                                 for row in rows)
    with _writing(path):
        write_atomic(path, text)


# ---- order response ---------------------------------------------------------------------------

def parse_excitation(text: str, where: str):
    parts = text.split(":")
    if len(parts) not in (3, 4) or not parts[0].strip():
        raise UsageError(f"{where}: expected AT:ORDER:AMPLITUDE[:PHASE], got '{text}'")
    try:
        numbers = [float(x) for x in parts[1:]]
    except ValueError:
        raise UsageError(f"{where}: ORDER, AMPLITUDE [N*m] and PHASE [deg] are numbers, "
                         f"got '{text}'") from None
    from .runtime.orders import Excitation
    return Excitation(parts[0].strip(), *numbers)


HARMONIC_COLUMNS = ("at", "order", "amplitude", "phase_deg", "speed_rpm")


def read_harmonics(path: str) -> list:
    """Excitations from a CSV table: the columns ``at``, ``order``, ``amplitude`` [N·m], and
    optionally ``phase_deg`` [deg] (default 0) and ``speed_rpm``; with ``speed_rpm`` the rows
    of one (at, order) form a table over the reference speed. Lines starting with ``#`` and
    blank lines are skipped; an error names the file and line."""
    from .runtime.orders import Excitation, excitation_table
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        raise UsageError(f"cannot read {path}: {reason(err)}") from None
    except (UnicodeDecodeError, csv.Error):
        raise UsageError(f"{path} is not a CSV table (not UTF-8 text)") from None
    rows = [(k + 1, [c.strip() for c in r]) for k, r in enumerate(rows)
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    header = rows[0][1] if rows else []
    if (not {"at", "order", "amplitude"} <= set(header) or len(set(header)) != len(header)
            or set(header) - set(HARMONIC_COLUMNS)):
        line = rows[0][0] if rows else 1
        raise UsageError(f"{path}:{line}: the header must name the columns at, order, "
                         "amplitude and optionally phase_deg, speed_rpm (each once)")
    column = {name: k for k, name in enumerate(header)}
    tables: dict[tuple[str, float], list[tuple[float, float, float]]] = {}
    found: list = []
    for line, row in rows[1:]:
        where = f"{path}:{line}"
        if len(row) != len(header):
            raise UsageError(f"{where}: {len(row)} values, the header has {len(header)}")
        try:
            numbers = {name: float(row[column[name]]) for name in HARMONIC_COLUMNS[1:]
                       if name in column}
        except ValueError:
            raise UsageError(f"{where}: order, amplitude, phase_deg and speed_rpm are "
                             "numbers") from None
        if not all(math.isfinite(v) for v in numbers.values()) or not row[column["at"]]:
            raise UsageError(f"{where}: a value is missing or not a finite number")
        phase = numbers.get("phase_deg", 0.0)
        if "speed_rpm" in numbers:
            key = (row[column["at"]], numbers["order"])
            tables.setdefault(key, []).append((numbers["speed_rpm"], numbers["amplitude"],
                                               phase))
        else:
            found.append(Excitation(row[column["at"]], numbers["order"],
                                    numbers["amplitude"], phase))
    found += [excitation_table(at, order, table) for (at, order), table in tables.items()]
    if not found:
        raise UsageError(f"{path}: no excitation rows")
    return found


def _order_response(model, args) -> int:
    _outputs(args)
    if args.peaks < 1:
        raise UsageError(f"--peaks must be a positive integer, not {args.peaks}")
    speeds, _ = parse_grid(args.speed, "--speed", SPEED_UNITS, "rpm")
    excitations = [parse_excitation(e, "--excite") for e in args.excite]
    if args.harmonics:
        excitations += read_harmonics(args.harmonics)
    if not excitations:
        raise UsageError("give the excitation: --excite AT:ORDER:AMPLITUDE[:PHASE] or "
                         "--harmonics CSV")
    result = model.order_response(excitations, speeds, args.of, state=args.state,
                                  outputs=args.output, **_point(args))
    doc = result.as_dict(args.peaks)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print_lines(order_text(result, args.peaks))
    if args.table:
        names = list(result.amplitudes)
        _write(args.table, doc, ["speed_rpm"] + names,
               [[float(s)] + [float(result.sum(n)[j]) for n in names]
                for j, s in enumerate(result.speed_rpm)])
    if args.plot:
        curves = {n: (result.units[n], result.sum(n)) for n in result.amplitudes}
        plot(args.plot, "plot_order_response", result.speed_rpm, curves,
             {n: result.peaks(n, args.peaks) for n in result.amplitudes},
             reference=args.of, title=f"{model.name}, state {result.state}: order response "
             f"(orders {', '.join(f'{k:g}' for k in result.orders)}), Σ|Y_k|")
    return 0


def _described(e: Excitation) -> str:
    if e.speed_rpm:
        return (f"order {e.order:g} at {e.target}: table over {len(e.speed_rpm)} speeds, "
                f"{min(e.amplitude_table):g} to {max(e.amplitude_table):g} N*m")
    return (f"{e.amplitude:g} N*m order {e.order:g} at {e.target}"
            + (f" ({e.phase_deg:g} deg)" if e.phase_deg else ""))


def order_text(result, peaks: int) -> list[str]:
    excite = "; ".join(_described(e) for e in result.excitations)
    lines = [f"order response of model {result.model}, state {result.state}: "
             f"{len(result.speed_rpm)} speeds of {result.reference}, "
             f"{result.speed_rpm.min():.6g} to {result.speed_rpm.max():.6g} rpm",
             f"excitation: {excite}",
             "amplitudes: sum = Σ|Y_k| over the orders, peak = the superposed amplitude",
             f"{'output':<24} {'unit':>6}  {'max sum':>12}  {'at [rpm]':>10}  "
             f"{'max peak':>12}  peaks (rpm: sum)"]
    for name in result.amplitudes:
        total, exact = result.sum(name), result.peak(name)
        k = int(total.argmax())
        listed = ", ".join(f"{s:.6g}: {a:.4g}" for s, a in result.peaks(name, peaks))
        lines.append(f"{name:<24} {result.units[name]:>6}  {total[k]:>12.6g}  "
                     f"{result.speed_rpm[k]:>10.6g}  {exact.max():>12.6g}  {listed}")
    return lines
