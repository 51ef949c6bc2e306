"""The linear-analysis commands of the ``ptmc`` command line: ``frf``, ``linearize``,
``campbell`` and ``order-response`` (see docs/analysis.md). :func:`add_commands` registers
them; each takes the common options (FILE, -p, --warnings-as-errors)."""

from __future__ import annotations

import argparse
import json
import math

from .cli_analysis import check_outputs, plot, print_lines, write_table
from .core.errors import UsageError
from .core.lazy import lazy

np = lazy("numpy")  # imported on first use: `ptmc --help` needs none

GRID_POINTS = 500  # points of a START:STOP range without a step
MAX_POINTS = 1_000_000

FREQUENCY_UNITS = {"hz": 1.0, "rpm": 1 / 60, "cpm": 1 / 60}   # → Hz
SPEED_UNITS = {"rpm": 1.0, "rad/s": 60 / (2 * math.pi), "hz": 60.0}  # → rpm


def add_commands(sub, common: argparse.ArgumentParser) -> None:
    frf = sub.add_parser(
        "frf", parents=[common], help="frequency response of an output to an input",
        description="Frequency response H(jω) = c(K − ω²M + jωC)⁻¹b of one output (NODE.phi, "
        "NODE.w, ELEMENT.tau, a probe) to one input (a torque source, or a prescribed "
        "angle or speed: base excitation) in the reduced coordinates of a gear state.")
    frf.add_argument("--input", required=True, metavar="SRC",
                     help="torque source [N*m], or prescribed angle [rad] / speed [rad/s]")
    frf.add_argument("--output", required=True, metavar="OUT",
                     help="NODE.phi [rad], NODE.w [rad/s], ELEMENT.tau [N*m] or a probe")
    frf.add_argument("--f", required=True, nargs="+", metavar="RANGE",
                     help="frequencies: START:STOP:STEP, START:STOP (500 points) or "
                     "F1,F2,…, optionally followed by a unit: Hz (default), rpm, cpm")
    _point_options(frf)
    frf.add_argument("--json", action="store_true", help="print JSON")
    frf.add_argument("-o", dest="table", metavar="FILE",
                     help="write the table to FILE (.csv or .json)")
    frf.add_argument("--peaks", type=int, default=10, metavar="N",
                     help="list at most N resonance peaks (default 10)")
    frf.add_argument("--plot", metavar="PNG", help="draw the Bode diagram to a PNG file")
    frf.set_defaults(run=_frf)

    lin = sub.add_parser(
        "linearize", parents=[common], help="M, C, K and state space at an operating point",
        description="Reduced M, C, K of a gear state at an operating point with the "
        "Jacobians of the torques that depend on angles or speeds added, and a state space "
        "(A, B, C, D) of the named inputs and outputs.")
    _point_options(lin)
    lin.add_argument("--input", action="append", metavar="SRC",
                     help="an input (repeatable; default: every torque source and "
                     "prescribed motion)")
    lin.add_argument("--output", action="append", metavar="OUT",
                     help="an output (repeatable; default: every node speed, element "
                     "torque and probe)")
    lin.add_argument("--json", action="store_true", help="print JSON")
    lin.add_argument("-o", dest="table", metavar="FILE",
                     help="write the matrices to FILE (.json or .npz)")
    lin.set_defaults(run=_linearize, output_kinds=(".json", ".npz"))


def _point_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--state", help="gear state (default: the first declared)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--t", type=float, dest="at_time", metavar="T",
                       help="linearise at the state a simulation reaches at time T [s] "
                       "(default: the initial state)")
    group.add_argument("--equilibrium", action="store_true",
                       help="linearise at the static equilibrium under the loads at t = 0")


def _point(args) -> dict:
    return {"t": args.at_time, "equilibrium": args.equilibrium}


def _outputs(args) -> None:
    """check_outputs of cli_analysis, for the ``-o`` of these commands."""
    shim = argparse.Namespace(output=args.table, plot=getattr(args, "plot", None),
                              peaks=getattr(args, "peaks", 1),
                              output_kinds=getattr(args, "output_kinds", (".csv", ".json")))
    check_outputs(shim)


# ---- ranges -----------------------------------------------------------------------------

def parse_grid(tokens: list[str], option: str, units: dict[str, float],
               default_unit: str) -> tuple[np.ndarray, str]:
    """``START:STOP:STEP`` (inclusive of STOP when on the grid), ``START:STOP``
    (GRID_POINTS points) or ``V1,V2,…``, with an optional unit token (``Hz``, ``rpm``, …),
    as values times the unit's factor; returns (values, unit name as given)."""
    if len(tokens) > 2:
        raise UsageError(f"{option} takes a range and at most one unit, got "
                         f"'{' '.join(tokens)}'")
    text = tokens[0]
    unit = tokens[1] if len(tokens) == 2 else None
    if unit is None:   # a unit glued to the range: 1:500:0.5Hz
        for name in sorted(units, key=len, reverse=True):
            if text.lower().endswith(name) and text[:-len(name)][-1:].isdigit():
                text, unit = text[:-len(name)], name
                break
    unit = unit or default_unit
    if unit.lower() not in units:
        raise UsageError(f"{option}: unknown unit '{unit}' (units: "
                         f"{', '.join(units)})")
    factor = units[unit.lower()]
    try:
        if ":" in text:
            parts = [float(x) for x in text.split(":")]
            if len(parts) not in (2, 3):
                raise ValueError
            start, stop = parts[0], parts[1]
            if not (math.isfinite(start) and math.isfinite(stop)) or stop < start:
                raise UsageError(f"{option} {text}: STOP must not be below START")
            if len(parts) == 3:
                step = parts[2]
                if not step > 0 or not math.isfinite(step):
                    raise UsageError(f"{option} {text}: STEP must be positive")
                count = int(math.floor((stop - start) / step * (1 + 1e-12))) + 1
                if count > MAX_POINTS:
                    raise UsageError(f"{option} {text}: {count} points, more than "
                                     f"{MAX_POINTS}")
                values = start + step * np.arange(count)
            else:
                values = np.linspace(start, stop, GRID_POINTS if stop > start else 1)
        else:
            values = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise UsageError(f"{option} '{text}': expected START:STOP:STEP, START:STOP or "
                         "V1,V2,… (numbers)") from None
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise UsageError(f"{option}: the values must be positive")
    return values * factor, unit


# ---- frf ------------------------------------------------------------------------------------

def _frf(model, args) -> int:
    _outputs(args)
    f, _ = parse_grid(args.f, "--f", FREQUENCY_UNITS, "Hz")
    result = model.frf(args.input, args.output, f, state=args.state, **_point(args))
    doc = result.as_dict()
    doc["peaks"] = doc["peaks"][:args.peaks]
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        mag = f"|H| [{result.unit}]"
        lines = [f"frequency response {args.output}/{args.input} of model {model.name}, "
                 f"state {result.state}: {len(f)} frequencies, {f[0]:.6g} to {f[-1]:.6g} Hz",
                 f"peaks (largest first): {len(doc['peaks'])}"]
        lines += [f"  {p['frequency_hz']:>12.6g} Hz  {p['magnitude']:>14.6g} {result.unit}"
                  for p in doc["peaks"]]
        lines.append(f"{'frequency [Hz]':>14}  {mag:>24}  {'phase [deg]':>12}")
        lines += [f"{x:>14.6g}  {m:>24.6g}  {p:>12.2f}" for x, m, p in
                  zip(f, result.magnitude, result.phase_deg, strict=True)]
        print_lines(lines)
    if args.table:
        write_table(args.table, ["frequency_hz", "magnitude", "phase_deg"],
                    [f, result.magnitude, result.phase_deg], doc)
    if args.plot:
        plot(args.plot, "plot_bode", f, result.magnitude, result.phase_deg,
             [p["frequency_hz"] for p in doc["peaks"]],
             [p["magnitude"] for p in doc["peaks"]], unit=result.unit,
             title=f"{model.name}, state {result.state}: {args.output} per {args.input}")
    return 0


# ---- linearize --------------------------------------------------------------------------------

def _linearize(model, args) -> int:
    _outputs(args)
    lin = model.linearize(args.state, inputs=args.input, outputs=args.output, **_point(args))
    doc = lin.as_dict()
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print_lines(linearization_text(lin))
    if args.table:
        from .cli import _writing
        from .runtime.files import atomic_path, write_atomic
        if args.table.endswith(".npz"):
            with _writing(args.table), atomic_path(args.table) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, **lin.npz_arrays())
        else:
            with _writing(args.table):
                write_atomic(args.table, json.dumps(doc, indent=2) + "\n")
    return 0


def _matrix(name: str, A: np.ndarray, rows, columns) -> list[str]:
    if A.size == 0:
        return [f"{name}: (empty)"]
    width = max([12] + [len(c) + 1 for c in columns])
    label = max([len(r) for r in rows] + [4])
    lines = [f"{name}:", " " * (label + 2) + "".join(f"{c:>{width}}" for c in columns)]
    for r, row in zip(rows, A, strict=True):
        lines.append(f"  {r:<{label}}" + "".join(f"{x + 0.0:>{width}.6g}" for x in row))
    return lines


def linearization_text(lin) -> list[str]:
    point = lin.operating_point
    where = {"initial": "the initial state (t = 0)",
             "simulated": f"the simulated state at t = {point['t']:.9g} s",
             "equilibrium": "the static equilibrium (t = 0, speeds 0)"}[point["kind"]]
    q = list(lin.coordinates)
    lines = [f"model {lin.model}, state {lin.state}, linearised at {where}",
             "Jacobians of the torques that depend on angles or speeds: symbolic "
             "(central differences through 2-D maps)",
             "operating point: " + ", ".join(
                 f"{n}.phi = {point['phi'][n]:.6g} rad, {n}.w = {point['w'][n]:.6g} rad/s"
                 for n in point["phi"])]
    for name, A in (("M [kg*m^2]", lin.M), ("C [N*m*s/rad] (Jacobians included)", lin.C),
                    ("K [N*m/rad] (Jacobians included)", lin.K), ("dC (Jacobians)", lin.dC),
                    ("dK (Jacobians)", lin.dK)):
        lines += _matrix(name, A, q, q)
    ins = [f"{n} [{u}]" for n, u in zip(lin.inputs, lin.input_units, strict=True)]
    outs = [f"{n} [{u}]" for n, u in zip(lin.outputs, lin.output_units, strict=True)]
    lines.append(f"state space: x = ({', '.join(lin.states)}), u = ({', '.join(ins)})")
    lines += _matrix("A", lin.A, lin.states, lin.states)
    lines += _matrix("B", lin.B, lin.states, lin.inputs)
    lines += _matrix("C", lin.C_out, outs, lin.states)
    lines += _matrix("D", lin.D, outs, lin.inputs)
    if lin.omitted:
        lines.append("left out (they depend on an input's rate of change: see ptmc frf): "
                     + ", ".join(lin.omitted))
    return lines
