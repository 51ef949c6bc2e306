"""Elaboration of ``table`` (1-D) and ``map`` (2-D) declarations, inline or from CSV.

    table mu = [0 rad/s, 0.5; 10 rad/s, 0.4]          rows "x, y"
    map torque = [_, 0, 1; 1000 rpm, 0 N*m, 90 N*m]    first row "_, y…", then "x, z…"
    table load = csv("load.csv", "s", "N*m")          two columns x, y; units of each column
    map torque = csv("engine.csv", "rpm", "1", "N*m")  header row of y, then rows x, z…

Entries are constants (literals with units); every column has one dimension; x (and y) must
increase strictly; every value must be finite. A CSV path is relative to the model file;
lines starting with '#' and blank lines are skipped, and a first row that is not numeric is
taken as a header. A CSV file is a regular file of at most
:data:`~ptmc.core.limits.MAX_CSV_BYTES` of UTF-8 text, read like a model file
(:func:`ptmc.dsl.includes.read_file`).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import math
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

from ..core.diagnostics import Span
from ..core.errors import ModelError
from ..core.ir import evaluate
from ..core.limits import MAX_CSV_BYTES
from ..core.symbols import Interp1, Interp2, Table
from ..core.units import DIMENSIONLESS, Dim, parse_unit
from . import ast
from .expressions import ExpressionBuilder, describe_dim
from .includes import STDLIB_PREFIX, FileProblem, decode, read_file, stdlib_name_ok


def build_table(decl: ast.TableDecl, builder: ExpressionBuilder) -> Table:
    """The Table of one declaration (SI values). Raises ModelError.

    A ``periodic`` table (or map, periodic in x) repeats its x range x[0] … x[-1]: its
    period is that range's length, which must not be 0 (one row)."""
    is_map = decl.kind.name == "map"
    table = _inline(decl, builder, is_map) if decl.rows is not None else _from_file(decl, is_map)
    if decl.periodic is None:
        return table
    if not table.period > 0:
        raise ModelError.at(decl.periodic, f"{'map' if is_map else 'table'} '{table.name}' "
                            "cannot be periodic: its x values span a period of zero length "
                            "(it needs at least two rows)")
    return dataclasses.replace(table, periodic=True)


def _constant(expr: ast.Expr, builder: ExpressionBuilder) -> tuple[float, Dim]:
    q = builder.build(expr)
    if q.expr.free_symbols or q.expr.has(Interp1, Interp2):
        raise ModelError.at(expr.span, "table entries must be literals (numbers with units)")
    try:
        value = evaluate(q.expr, {})
    except ValueError:  # complex
        value = math.nan
    if not math.isfinite(value):
        raise ModelError.at(expr.span, f"the table entry '{expr.span.text}' is not a finite "
                                       "real number")
    return value, q.dim


def _inline(decl: ast.TableDecl, builder: ExpressionBuilder, is_map: bool) -> Table:
    rows = list(decl.rows)
    name = decl.name.name
    if is_map:
        header, rows = rows[0], rows[1:]
        if not (isinstance(header[0], ast.Name) and header[0].name == "_"):
            raise ModelError.at(header[0].span, "the first row of a map starts with '_', then "
                                                "the y values: [_, y1, y2; x1, z11, z12; …]")
        if not rows:
            raise ModelError.at(decl.span, f"map '{name}' has no rows of values")
        ys, y_dim = _column([(c, c.span) for c in header[1:]], builder, "y")
        width = len(header)
    else:
        width, ys, y_dim = 2, None, DIMENSIONLESS
    for row in rows:
        if len(row) != width:
            raise ModelError.at(row[0].span, f"a row of {'map' if is_map else 'table'} '{name}' "
                                f"has {len(row)} values, expected {width}"
                                + ("" if is_map else " (x, y)"))
    xs, x_dim = _column([(r[0], r[0].span) for r in rows], builder, "x")
    _increasing(xs, [r[0].span for r in rows], "x")
    if is_map:
        _increasing(ys, [c.span for c in header[1:]], "y")
        cells = [(c, c.span) for r in rows for c in r[1:]]
        flat, z_dim = _column(cells, builder, "value")
        n = len(ys)
        z = tuple(tuple(flat[i * n:(i + 1) * n]) for i in range(len(xs)))
        return Table(name, tuple(xs), tuple(ys), z, x_dim, y_dim, z_dim)
    vals, v_dim = _column([(r[1], r[1].span) for r in rows], builder, "y")
    return Table(name, tuple(xs), tuple(vals), None, x_dim, v_dim, None)


def _column(cells, builder: ExpressionBuilder, what: str) -> tuple[list[float], Dim]:
    values, dim = [], None
    for expr, span in cells:
        value, d = _constant(expr, builder)
        if dim is None:
            dim = d
        elif not d.compatible(dim):
            raise ModelError.at(span, f"every {what} of a table has one dimension: "
                                      f"{describe_dim(dim)}, not {describe_dim(d)}")
        values.append(value)
    return values, dim or DIMENSIONLESS


def _increasing(values: list[float], spans: list[Span], what: str) -> None:
    for i in range(1, len(values)):
        if not values[i] > values[i - 1]:
            raise ModelError.at(spans[i], f"table {what} values must increase strictly")


def _from_file(decl: ast.TableDecl, is_map: bool) -> Table:
    file = decl.file
    name = decl.name.name
    if file.func.name != "csv":
        raise ModelError.at(file.func.span, f"a table is read with csv(\"file.csv\", …), "
                                            f"not {file.func.name}(…)")
    if not file.args:
        raise ModelError.at(file.span, "csv() needs the file name")
    (path_text, path_span), units = file.args[0], file.args[1:]
    want = 3 if is_map else 2
    if units and len(units) != want:
        columns = "x, y, value" if is_map else "x, y"
        raise ModelError.at(file.span, f"csv() of a {'map' if is_map else 'table'} takes the "
                                       f"file and {want} units ({columns}), got {len(units)}")
    parsed = [parse_unit(u, span.shifted(1, len(u))) for u, span in units]
    factors = [float(u.factor) for u in parsed] or [1.0] * want
    dims = [u.dim for u in parsed] or [DIMENSIONLESS] * want
    records = _records(_read_csv(decl, path_text, path_span))
    xs: list[float] = []
    ys: list[float] = []
    z: list[tuple[float, ...]] = []
    try:
        first = next(records, None)
        if first is None:
            raise ModelError.at(path_span, f"{path_text}: the file has no rows")
        if is_map:
            line, header = first
            ys = [_value(v, line, factors[1]) for v in header[1:]]
            for line, row in records:
                if len(row) != len(header):
                    raise ValueError(f"line {line}: {len(row)} values, expected {len(header)}")
                xs.append(_value(row[0], line, factors[0]))
                z.append(tuple(_value(v, line, factors[2]) for v in row[1:]))
        else:
            rows = records if not _numeric(first[1]) else itertools.chain([first], records)
            for line, row in rows:  # a first row that is not numeric is a header
                if len(row) != 2:
                    raise ValueError(f"line {line}: {len(row)} values, expected 2 (x, y)")
                xs.append(_value(row[0], line, factors[0]))
                ys.append(_value(row[1], line, factors[1]))
    except ValueError as err:
        raise ModelError.at(path_span, f"{path_text}: {err}") from None
    for label, values in (("x", xs), ("y", ys)) if is_map else (("x", xs),):
        if any(not b > a for a, b in zip(values, values[1:], strict=False)):
            raise ModelError.at(path_span, f"{path_text}: table {label} values must increase "
                                           "strictly")
    if not xs:
        raise ModelError.at(path_span, f"{path_text}: no rows of values")
    if is_map:
        return Table(name, tuple(xs), tuple(ys), tuple(z), dims[0], dims[1], dims[2])
    return Table(name, tuple(xs), tuple(ys), None, dims[0], dims[1], None)


def _read_csv(decl: ast.TableDecl, path_text: str, span: Span) -> str:
    """The text of a CSV file: next to the model, or in the bundled library for a bundled
    model. A regular file of at most MAX_CSV_BYTES of UTF-8 text (see includes.read_file)."""
    model = decl.span.source.name
    try:
        if model.startswith(STDLIB_PREFIX):
            entry = resources.files("ptmc.stdlib_models").joinpath(path_text)
            if not stdlib_name_ok(path_text) or not entry.is_file():
                raise FileProblem("no such file in the bundled library")
            return entry.read_text(encoding="utf-8")
        data = read_file(Path(model).parent / path_text, MAX_CSV_BYTES)
        return decode(data, "CSV text")
    except FileProblem as err:
        raise ModelError.at(span, f"cannot read table file '{path_text}': {err}") from None


def _records(text: str) -> Iterator[tuple[int, list[str]]]:
    """(line number, stripped cells) of the rows that are not blank or comments, read lazily;
    a malformed row (a field over the csv module's limit, say) is a ValueError."""
    reader = csv.reader(io.StringIO(text))
    number = 0
    while True:
        try:
            cells = next(reader)
        except StopIteration:
            return
        except csv.Error as err:
            raise ValueError(f"line {reader.line_num}: {err}") from None
        number += 1
        cells = [c.strip() for c in cells]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        yield number, cells


_SHOWN = 20  # characters of a CSV cell quoted in a message


def _value(cell: str, line: int, factor: float) -> float:
    """A cell in SI units: finite, or a ValueError naming the line."""
    shown = repr(cell) if len(cell) <= _SHOWN else repr(cell[:_SHOWN] + "…")
    try:
        value = float(cell) * factor
    except ValueError:
        raise ValueError(f"line {line}: {shown} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"line {line}: {shown} is not a finite number (in SI units)")
    return value


def _numeric(cells: list[str]) -> bool:
    try:
        [float(c) for c in cells]
    except ValueError:
        return False
    return True
