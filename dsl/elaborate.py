"""AST → System IR: names bound, units converted to SI, dimensions checked, overrides applied.

Errors are collected (several per run where they are independent) and raised together as
one :class:`ModelError`. Parameter overrides that name no parameter, or whose unit does not
fit, are :class:`UsageError` (they come from the command line or the API, not the model).
"""

from __future__ import annotations

import keyword
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import sympy as sp

from ..core.diagnostics import Span, did_you_mean
from ..core.errors import DiagnosticSink, ModelError, UsageError, override
from ..core.ir import (
    GROUND,
    Element,
    GearState,
    InitialCondition,
    Node,
    Parameter,
    Probe,
    Schedule,
    System,
    evaluate,
)
from ..core.phase import cycle_mean
from ..core.symbols import MESH_PHASE, Interp1, Modulo, Table
from ..core.units import ANGLE, ANGULAR_SPEED, LENGTH, TIME, TORQUE, Dim, format_si, parse_unit
from ..elements import (
    MASS_ATTRIBUTES,
    NODE_ATTRIBUTES,
    AttributeSpec,
    element_kind,
    element_kinds,
)
from . import ast
from .expressions import (
    CONSTANTS,
    FUNCTIONS,
    PARAMETERS_ONLY,
    ExpressionBuilder,
    Quantity,
    Scope,
    describe_dim,
)
from .includes import Program
from .lint import lint
from .overrides import override_quantity
from .syntax_errors import KEYWORDS
from .tables import build_table

RESERVED = (
    {GROUND, "t", "lock", "open"} | set(CONSTANTS) | set(FUNCTIONS) | set(KEYWORDS)
    | set(keyword.kwlist)
    | {"step", "ramp", "sine", "pulse", "table", "map", "at", "engage", "disengage"}
)

INITIAL_ATTRIBUTES = (
    AttributeSpec("phi", ANGLE, "angle", "initial angle [rad]", default=sp.Integer(0)),
    AttributeSpec("w", ANGULAR_SPEED, "speed", "initial speed [rad/s]", default=sp.Integer(0)),
)
MASS_INITIAL_ATTRIBUTES = (  # of a mass
    AttributeSpec("x", LENGTH, "length", "initial position [m]", default=sp.Integer(0)),
    AttributeSpec("v", LENGTH / TIME, "speed", "initial speed [m/s]", default=sp.Integer(0)),
)


Override = float | int | str


@dataclass(frozen=True)
class _Declared:
    what: str  # "parameter", "node", "element", "state"
    span: Span


def elaborate(program: Program, overrides: Mapping[str, Override] | None = None) -> System:
    """Elaborate a parsed program. ``overrides`` maps parameter names to SI numbers or to
    value text with an optional unit (``"1500 N*m/deg"``)."""
    return _Elaborator(program, dict(overrides or {})).run()


class _Elaborator:
    def __init__(self, program: Program, overrides: dict[str, Override]):
        self.program = program
        self.overrides = overrides
        self.sink = DiagnosticSink()
        self.declared: dict[str, _Declared] = {}
        self.params: dict[str, Quantity] = {}
        self.values: dict[sp.Symbol, float] = {}
        self.failed: set[str] = set()  # parameters whose value had an error
        self.tables: dict[str, tuple[int, Table]] = {}
        self.breakpoints: list[sp.Expr] = []
        self.ramps: list = []  # ramp(t0, t1) calls, for the reversed-times warning
        self._relative: dict[str, tuple[str | None, str | None]] | None = None
        self.inputs: list[Parameter] = []  # NAME.tau of the ``input torque`` sources

    def run(self) -> System:
        stmts = self.program.statements
        self._declare(stmts)
        self._check_overrides()
        parameters = self._parameters([s for s in stmts if isinstance(s, ast.ParamDecl)])
        tables = [self._table(s) for s in stmts if isinstance(s, ast.TableDecl)]
        self.tables = {t.name: (i, t) for i, t in enumerate(t for t in tables if t)}
        nodes = [self._node(s) for s in stmts if isinstance(s, ast.NodeDecl)]
        elements = [self._element(s) if isinstance(s, ast.ElementDecl) else self._source(s)
                    for s in stmts if isinstance(s, ast.ElementDecl | ast.SourceDecl)]
        elements = [e for e in elements if e]
        parameters += self.inputs
        self._one_prescribed_motion_per_node(elements)
        initial = self._initial([s for s in stmts if isinstance(s, ast.InitialDecl)], elements)
        probes = [self._probe(s) for s in stmts if isinstance(s, ast.ProbeDecl)]
        states = [self._state(s) for s in stmts if isinstance(s, ast.StateDecl)]
        schedules = [self._schedule(s, elements) for s in stmts
                     if isinstance(s, ast.ScheduleDecl)]
        keep = self._keep([s for s in stmts if isinstance(s, ast.KeepDecl)])
        free = self._free([s for s in stmts if isinstance(s, ast.FreeDecl)])
        name, description = self._header()
        self.sink.raise_if_any()
        if not states:
            states = [GearState("default", frozenset(), None, "the only state")]
        nodes = [n for n in nodes if n]
        parameters = _shown_as_used(parameters, nodes, elements)
        headers = [s for s in self.program.main.statements if isinstance(s, ast.ModelDecl)]
        warnings = lint(stmts, nodes, elements, parameters, free, self.ramps, self.values,
                        headers[0].span if headers else None)
        return System(name, description, tuple(parameters), tuple(nodes),
                      tuple(elements), tuple(s for s in states if s),
                      keep, self.program.files, tuple(t for _, t in self.tables.values()),
                      tuple(initial), tuple(p for p in probes if p),
                      tuple(_unique(self.breakpoints)), tuple(s for s in schedules if s),
                      tuple(warnings))

    # --- names -----------------------------------------------------------------------------

    def _declare(self, stmts: tuple[ast.Statement, ...]) -> None:
        kinds = {ast.ParamDecl: "parameter", ast.NodeDecl: "node", ast.ElementDecl: "element",
                 ast.StateDecl: "state", ast.SourceDecl: "source", ast.ProbeDecl: "probe",
                 ast.TableDecl: "table"}
        for stmt in stmts:
            what = kinds.get(type(stmt))
            if what is None:
                continue
            ident = stmt.name
            if ident.name in RESERVED:
                self.sink.error(ident.span, f"'{ident.name}' is reserved and cannot name "
                                f"{_a(what)}")
            elif ident.name in self.declared:
                first = self.declared[ident.name]
                self.sink.error(ident.span, f"duplicate name '{ident.name}': already declared "
                                f"as {_a(first.what)}", (first.span, "first declared here"))
            else:
                self.declared[ident.name] = _Declared(what, ident.span)
                if isinstance(stmt, ast.SourceDecl) and stmt.input:
                    self.declared[f"{ident.name}.tau"] = _Declared("parameter", ident.span)

    def _what(self, name: str) -> str | None:
        d = self.declared.get(name)
        return d.what if d else None

    def _header(self) -> tuple[str, str | None]:
        headers = [s for s in self.program.main.statements if isinstance(s, ast.ModelDecl)]
        for extra in headers[1:]:
            self.sink.error(extra.span, "a file has at most one 'model' line",
                            (headers[0].span, "first 'model' line"))
        if headers:
            return headers[0].name.name, headers[0].doc
        stem = Path(self.program.main.source.name.split(":")[-1]).stem
        return stem, None

    # --- parameters ------------------------------------------------------------------------

    def _check_overrides(self) -> None:
        params = [n for n, d in self.declared.items() if d.what == "parameter"]
        for name in self.overrides:
            if self._what(name) != "parameter":
                raise UsageError(f"{override(name)}: the model has no parameter '{name}'"
                                 + did_you_mean(name, params)
                                 + (f" (parameters: {', '.join(params)})" if params else ""))

    def _parameters(self, decls: list[ast.ParamDecl]) -> list[Parameter]:
        later = {d.name.name: d.name.span.location for d in decls}
        result = []
        for decl in decls:
            name = decl.name.name
            later.pop(name, None)
            if self.declared.get(name, _Declared("", decl.name.span)).span != decl.name.span:
                continue  # a duplicate, already reported
            builder = self._builder(declared_later=later)
            try:
                q = builder.build(decl.value)
            except ModelError as err:
                self.sink.add(err)
                self.failed.add(name)
                continue
            overridden = name in self.overrides
            q, value = self._valued(name, q)
            if value is None:
                self.sink.error(decl.value.span, f"the value of '{name}' is not a finite number")
                self.failed.add(name)
                continue
            symbol = sp.Symbol(name)
            self.params[name] = Quantity(symbol, q.dim)
            self.values[symbol] = value
            result.append(Parameter(name, symbol, value, q.dim, q.expr, decl.doc, decl.span,
                                    overridden))
        return result

    def _valued(self, name: str, q: Quantity) -> tuple[Quantity, float | None]:
        """``q``, or its ``-p NAME=…`` override, and its finite SI value (None if it has
        none): what a parameter and an input's start value share."""
        if name in self.overrides:
            q = self._override(name, q.dim)
        try:
            value = evaluate(q.expr, self.values)
        except (TypeError, ValueError):
            return q, None
        return q, value if _finite(value) else None

    def _builder(self, **options) -> ExpressionBuilder:
        # the name sets, made again only when they grew (once per parameter would make a
        # model's parameters cost quadratic time)
        key = (len(self.declared), len(self.failed))
        if getattr(self, "_names_key", None) != key:
            self._names_key = key
            self._name_sets = (frozenset(self.declared), frozenset(self.failed))
        all_names, failed = self._name_sets
        return ExpressionBuilder(self.params, all_names=all_names, failed=failed, **options)

    def _override(self, name: str, dim: Dim) -> Quantity:
        raw = self.overrides[name]
        if not isinstance(raw, str):
            try:
                number = float(raw)
            except (TypeError, ValueError, OverflowError):  # 10**400, None, a list
                raise UsageError(f"{override(name)}: the value is not a finite number") from None
            if not _finite(number):
                raise UsageError(f"{override(name, raw)}: the value is not a finite number")
            return Quantity(sp.Float(number), dim)
        return override_quantity(name, raw, dim)

    # --- nodes and elements ----------------------------------------------------------------

    def _attributes(self, decl_attrs: tuple[ast.Attr, ...], specs: tuple[AttributeSpec, ...],
                    owner: str, owner_span: Span, ports: tuple = (), kind=None
                    ) -> tuple[dict[str, sp.Expr], dict[str, Span]]:
        values: dict[str, sp.Expr] = {}
        spans: dict[str, Span] = {}
        by_name = {s.name: s for s in specs}
        for attr in decl_attrs:
            name = attr.name.name
            spec = by_name.get(name)
            if spec is None:
                known = ", ".join(by_name) or "none"
                self.sink.error(attr.name.span, f"{owner} has no attribute '{name}'"
                                + (did_you_mean(name, by_name.keys()) or f" (attributes: {known})"))
                continue
            if name in spans:
                self.sink.error(attr.name.span, f"attribute '{name}' is given twice",
                                (spans[name], "first given here"))
                continue
            spans[name] = attr.span
            if spec.choices:
                word = attr.value.name if isinstance(attr.value, ast.Name) else None
                if word not in spec.choices:
                    self.sink.error(attr.value.span, f"'{name}' of {owner} is "
                                    + " or ".join(f"'{c}'" for c in spec.choices)
                                    + f", not '{attr.value.span.text}'")
                    continue
                values[name] = sp.Integer(spec.choices.index(word))
                continue
            if spec.many or isinstance(attr.value, ast.ListValue):
                q = self._list_attribute(attr, spec, owner)
                if q is None:
                    continue
            elif (spec.table_argument is not None and isinstance(attr.value, ast.Name)
                    and attr.value.name in self.tables):
                q = self._table_attribute(attr, spec, ports, owner)
                if q is None:
                    continue
            else:
                if spec.phase:  # the mesh phase and tables (of it)
                    scope = Scope(f"'{name}' of {owner}", tables=self.tables,
                                  variables={"phase": Quantity(MESH_PHASE, ANGLE)})
                elif spec.time:
                    scope = Scope(f"'{name}' of {owner}", time=True, tables=self.tables)
                else:
                    scope = PARAMETERS_ONLY
                q = self._build(attr.value, scope)
                if q is None:
                    continue
            if not q.dim.compatible(spec.dim):
                hint = (f"; add a unit, e.g. '{attr.value.span.text} {spec.dim.si_unit()}'"
                        if q.dim.dimensionless else "")
                self.sink.error(attr.value.span, f"'{name}' of {owner} must be "
                                f"{_a(spec.quantity)} ({spec.dim.si_unit()}), but "
                                f"'{attr.value.span.text}' is {describe_dim(q.dim)}{hint}")
                continue
            values[name] = q.expr
        required = (kind.required({a.name.name for a in decl_attrs}) if kind is not None
                    else tuple(s.name for s in specs if s.required))
        for spec in specs:
            if spec.name in values or spec.name in spans:
                continue
            if spec.name in required:
                self.sink.error(owner_span, f"{owner} needs '{spec.name}' ({spec.doc})")
            elif spec.default is not None:
                values[spec.name] = spec.default
        return values, spans

    def _list_attribute(self, attr: ast.Attr, spec: AttributeSpec, owner: str
                        ) -> Quantity | None:
        """``[v1, v2, …] unit`` for an attribute that takes a list: a Tuple of constants."""
        name, value = attr.name.name, attr.value
        if not isinstance(value, ast.ListValue) or not spec.many:
            self.sink.error(value.span, f"'{name}' of {owner} takes "
                            + ("a list of values, as in '[0, 180, 540, 360] deg'" if spec.many
                               else "one value, not a list"))
            return None
        unit = (parse_unit(value.unit.text, value.unit.span, frozenset(self.declared))
                if value.unit is not None else None)
        items, dim = [], None
        for item in value.items:
            q = self._build(item, PARAMETERS_ONLY)
            if q is None:
                return None
            expr, d = (q.expr * unit.factor, q.dim * unit.dim) if unit else (q.expr, q.dim)
            if dim is not None and not d.compatible(dim):
                self.sink.error(item.span, f"every value of '{name}' has one dimension: "
                                f"{describe_dim(dim)}, not {describe_dim(d)}")
                return None
            items.append(expr)
            dim = d
        return Quantity(sp.Tuple(*items), dim)

    def _table_attribute(self, attr: ast.Attr, spec: AttributeSpec, ports: tuple, owner: str
                         ) -> Quantity | None:
        """A bare table name as an attribute: the table at the kind's argument."""
        index, table = self.tables[attr.value.name]
        if table.is_map or not table.value_dim.compatible(spec.dim):
            self.sink.error(attr.value.span, f"'{attr.name.name}' of {owner} takes a 1-D table "
                            f"of {describe_dim(spec.dim)}")
            return None
        if spec.phase and not table.x_dim.compatible(ANGLE):
            self.sink.error(attr.value.span, f"'{attr.name.name}' of {owner} takes a table of "
                            f"the mesh phase (x an angle, one mesh cycle 0 to 360 deg), but "
                            f"the x values of '{table.name}' are {describe_dim(table.x_dim)}")
            return None
        wrong = next((v for v in table.y if spec.out_of_bounds(v)), None)
        if wrong is not None:
            self.sink.error(attr.value.span, f"{owner}: {spec.described} "
                            f"{spec.out_of_bounds(wrong)}, but table '{table.name}' holds "
                            f"{format_si(wrong, spec.dim)}")
            return None
        x = spec.table_argument(ports)
        if table.periodic:  # wrapped into [x0, x0 + period), as a call of the table is
            x0 = sp.Float(table.x[0]) if table.x[0] != 0 else sp.Integer(0)
            x = x0 + Modulo(x - x0, sp.Float(table.period))
        return Quantity(Interp1(sp.Integer(index), x), spec.dim)

    def _node(self, decl: ast.NodeDecl) -> Node | None:
        mass = decl.kind.name == "mass"  # a translational node: m [kg], c [N*s/m]
        owner = f"{decl.kind.name} '{decl.name.name}'"
        specs = MASS_ATTRIBUTES if mass else NODE_ATTRIBUTES
        inertia = specs[0].name
        values, spans = self._attributes(decl.attrs, specs, owner, decl.name.span)
        if set(values) != {inertia, "c"}:
            return None
        bad = next((k for k in (inertia, "c") if not _evaluates(values[k], self.values)),
                   None)
        if bad is not None:
            self.sink.error(spans.get(bad, decl.span),
                            f"'{bad}' of {owner} is not a finite number")
            return None
        numeric = {k: evaluate(v, self.values) for k, v in values.items()}
        problems = _bound_problems(specs, numeric, values)
        for attr, message in problems:
            self.sink.error(spans.get(attr, decl.span), f"{owner}: {message}")
        if problems:
            return None
        return Node(decl.name.name, values[inertia], values["c"], decl.doc, decl.span, mass)

    def _element(self, decl: ast.ElementDecl) -> Element | None:
        try:
            kind = element_kind(decl.kind.name)
        except KeyError:
            hint = did_you_mean(decl.kind.name, [*_element_kinds(), *KEYWORDS])
            if any(hint == f"; did you mean '{k}'?" for k in KEYWORDS):
                self.sink.error(decl.kind.span, f"'{decl.kind.name}' is not a keyword{hint}")
            else:
                self.sink.error(decl.kind.span, f"unknown element kind '{decl.kind.name}'"
                                + (hint or f" (kinds: {', '.join(_element_kinds())})"))
            return None
        owner = f"{decl.kind.name} '{decl.name.name}'"
        if decl.at != kind.at_node:
            form = (f"'{decl.kind.name} NAME at NODE …'" if kind.at_node else
                    f"'{decl.kind.name} NAME {' -- '.join(kind.port_names)} …'")
            self.sink.error(decl.kind.span, f"{_a(decl.kind.name)} is declared {form}")
            return None
        if decl.at:
            return self._element_at(decl, kind, owner)
        idents, attrs = self._port_idents(decl, kind, owner)
        if idents is None:
            return None
        ports = tuple(self._port(p, owner) for p in idents)
        # attributes are checked even when a port is wrong, to report all errors at once
        values, spans = self._attributes(attrs, kind.attributes, owner, decl.name.span,
                                         tuple(None if p is False else p for p in ports), kind)
        if any(p is False for p in ports) or any(
                name not in values for name in kind.required(set(spans))) or (
                set(spans) - set(values)):
            return None
        seen: dict[str, ast.Ident] = {}
        for ident in idents:
            if ident.name in seen and ident.name != GROUND:
                which = "both ends" if len(idents) == 2 else "two ports"
                self.sink.error(ident.span, f"{which} of {owner} are '{ident.name}'")
                return None
            seen[ident.name] = ident
        if None in ports and not kind.allow_ground:
            bad = idents[ports.index(None)]
            self.sink.error(bad.span, f"a {decl.kind.name} cannot connect to ground")
            return None
        if kind.requires_ground and ports[-1] is not None:
            self.sink.error(idents[-1].span, f"a {decl.kind.name} holds a node against "
                            f"ground: '{decl.kind.name} NAME node -- ground …'")
            return None
        return self._checked(decl, kind, owner, ports, values, spans, idents)

    def _motions_fit(self, kind, ports: tuple, idents: tuple, owner: str) -> bool:
        """Each port joins the node kind it needs: a mass where the kind's
        ``translational_ports`` says so, an inertia elsewhere. Reports the first misfit."""
        masses = self._masses()
        want = kind.translational_ports or (False,) * len(ports)
        idents = idents if len(idents) == len(ports) else (None, *idents)
        for port, ident, translational in zip(ports, idents, want, strict=True):
            if port is None or (port in masses) == translational:
                continue
            what = "a mass" if translational else "an inertia (a rotational node)"
            self.sink.error(ident.span, f"{owner} needs {what} here; '{port}' is "
                            + ("a mass" if port in masses else "an inertia"))
            return False
        return True

    def _masses(self) -> frozenset[str]:
        """The translational nodes (``mass NAME …``), found once (every element asks)."""
        found = self.__dict__.get("_mass_names")
        if found is None:
            found = self._mass_names = frozenset(
                s.name.name for s in self.program.statements
                if isinstance(s, ast.NodeDecl) and s.kind.name == "mass")
        return found

    def _element_at(self, decl: ast.ElementDecl, kind, owner: str) -> Element | None:
        """``KIND NAME at NODE attrs``: ports (None, NODE)."""
        node = self._port(decl.ports[0], owner)
        if node is None:
            self.sink.error(decl.ports[0].span, f"{owner} acts at a node, not at ground")
        ports = (None, None if node is False else node)
        values, spans = self._attributes(decl.attrs, kind.attributes, owner, decl.name.span,
                                         ports, kind)
        if not node or any(name not in values for name in kind.required(set(spans))) or (
                set(spans) - set(values)):
            return None
        return self._checked(decl, kind, owner, ports, values, spans, decl.ports)

    def _checked(self, decl: ast.ElementDecl, kind, owner: str, ports: tuple,
                 values: dict[str, sp.Expr], spans: dict[str, Span], idents: tuple
                 ) -> Element | None:
        """The element, once its constant attribute values pass the kind's checks (and
        those derived from them, such as a ratio from tooth counts)."""
        if not self._motions_fit(kind, ports, idents, owner):
            return None
        problems = [*kind.check_given(set(spans)), *kind.check_values(values, set(spans))]
        if not problems:
            values = {**values, **kind.derive(values, set(spans))}
            tables = tuple(t for _, t in self.tables.values())
            values.update({f"{k}_mean": cycle_mean(v, tables) for k, v in list(values.items())
                           if isinstance(v, sp.Basic) and v.has(MESH_PHASE)})
        constant = {k: v for k, v in values.items()
                    if not (v.free_symbols - set(self.values)) and not v.has(Interp1)}
        numeric = {k: tuple(_finite_value(x, self.values) for x in v)
                   if isinstance(v, sp.Tuple) else _finite_value(v, self.values)
                   for k, v in constant.items()}
        bad = next((k for k, v in numeric.items()
                    if v is None or (isinstance(v, tuple) and None in v)), None)
        if bad is not None and not problems and bad not in spans:
            # a derived value (a ratio zb/za) that is not finite: say first what is wrong
            # with the given ones it comes from (za = 0)
            given = {k: v for k, v in numeric.items() if k in spans and v is not None
                     and not isinstance(v, tuple)}
            problems = _bound_problems(kind.attributes, given, values)
        if bad is not None and not problems:
            self.sink.error(spans.get(bad, decl.name.span),
                            f"'{bad}' of {owner} is not a finite number")
            return None
        numeric = {k: v for k, v in numeric.items() if v is not None}
        problems += _bound_problems(kind.attributes, numeric, values) if not problems else []
        problems += kind.check(numeric) if not problems else []
        for attr, message in problems:
            self.sink.error(spans.get(attr, decl.name.span), f"{owner}: {message}")
        if problems:
            return None
        return Element(decl.name.name, decl.kind.name, ports, values, decl.span, spans, decl.doc)

    def _port_idents(self, decl: ast.ElementDecl, kind, owner: str
                     ) -> tuple[tuple[ast.Ident, ...] | None, tuple[ast.Attr, ...]]:
        """The ports of an element, in the kind's order, and its other attributes. Ports
        are listed in order (``sun -- carrier -- ring``) or named like attributes
        (``sun = s, carrier = c, ring = r``); (None, …) after an error."""
        names = kind.port_names
        named = [a for a in decl.attrs if a.name.name in names]
        rest = tuple(a for a in decl.attrs if a.name.name not in names)
        if decl.ports:
            if named:
                self.sink.error(named[0].name.span, f"{owner} lists its ports with '--': "
                                f"'{named[0].name.name} = …' names one of them again")
                return None, rest
            if len(decl.ports) != len(names):
                joined = " -- ".join(names)
                self.sink.error(decl.ports[min(len(decl.ports), len(names)) - 1].span,
                                f"{owner} joins {len(names)} nodes: '{joined}', "
                                f"not {len(decl.ports)}")
                return None, rest
            return decl.ports, rest
        given: dict[str, ast.Ident] = {}
        for attr in named:
            port = attr.name.name
            if port in given:
                self.sink.error(attr.name.span, f"port '{port}' of {owner} is given twice",
                                (given[port].span, "first given here"))
                return None, rest
            if not isinstance(attr.value, ast.Name):
                self.sink.error(attr.value.span, f"port '{port}' of {owner} names a node "
                                f"(or ground), not '{attr.value.span.text}'")
                return None, rest
            given[port] = ast.Ident(attr.value.name, attr.value.span)
        missing = [p for p in names if p not in given]
        if missing:
            listed = ", ".join(f"{p} = NODE" for p in missing)
            plural = "s" if len(missing) > 1 else ""
            known = {a.name for a in kind.attributes}
            typo = next((a for a in rest if a.name.name not in known
                         and did_you_mean(a.name.name, missing)), None)
            if typo is not None:  # 'rng = r' for 'ring = r'
                self.sink.error(typo.name.span, f"{owner} has no attribute or port "
                                f"'{typo.name.name}'" + did_you_mean(typo.name.name, missing))
            else:
                self.sink.error(decl.name.span, f"{owner} needs its port{plural} {listed} "
                                f"(or all of them in order: '{' -- '.join(names)}')")
            return None, rest
        return tuple(given[p] for p in names), rest

    # --- sources, tables, initial conditions, probes ---------------------------------------

    def _source(self, decl: ast.SourceDecl) -> Element | None:
        kind = element_kind(decl.kind.name)
        owner = f"{decl.kind.name} source '{decl.name.name}'"
        prescribed = decl.kind.name not in ("torque", "force")
        if prescribed and len(decl.ports) != 1:
            self.sink.error(decl.ports[0].span, f"a prescribed {decl.kind.name} acts at one "
                            f"node: '{decl.kind.name} NAME at NODE = …'")
            return None
        ports = tuple(self._port(p, owner) for p in decl.ports)
        if any(p is False for p in ports):
            return None
        if len(ports) == 1:
            if ports[0] is None:
                self.sink.error(decl.ports[0].span, f"{owner} acts at a node, not at ground")
                return None
            ports = (None, ports[0])  # acts on the node, reacting on ground
        elif ports[0] == ports[1]:
            self.sink.error(decl.ports[1].span, f"both ends of {owner} are "
                            f"'{decl.ports[1].name}'")
            return None
        if not self._motions_fit(kind, ports, decl.ports, owner):
            return None
        if decl.input:
            return self._input(decl, ports)
        nodes = frozenset() if prescribed else self._node_names()
        where = f"a prescribed {decl.kind.name}" if prescribed else f"a {decl.kind.name} source"
        spec = kind.attributes[0]
        engaged = frozenset() if prescribed else self._engageable()
        relative = {} if prescribed else self._relative_ports()
        q = self._build(decl.value, Scope(where, time=True, nodes=nodes, tables=self.tables,
                                          engaged=engaged, relative=relative,
                                          masses=self._masses() & nodes))
        if q is None:
            return None
        if not q.dim.compatible(spec.dim):
            self.sink.error(decl.value.span, f"{owner} must be {_a(spec.quantity)} "
                            f"({spec.dim.si_unit()}), but '{decl.value.span.text}' is "
                            f"{describe_dim(q.dim)}")
            return None
        return Element(decl.name.name, decl.kind.name, ports, {"value": q.expr}, decl.span,
                       {"value": decl.value.span}, decl.doc)

    def _input(self, decl: ast.SourceDecl, ports: tuple) -> Element | None:
        """``input torque NAME … = START``: a torque source whose value is the parameter
        ``NAME.tau`` (an FMU input; START, of parameters only, its value)."""
        owner = f"input '{decl.name.name}'"
        if decl.kind.name != "torque":
            self.sink.error(decl.kind.span, f"{owner}: only a torque can be an input "
                            "('input torque NAME at NODE = START')")
            return None
        q = self._build(decl.value, Scope(f"the start value of {owner}"))
        if q is None:
            return None
        name = f"{decl.name.name}.tau"
        if not q.dim.compatible(TORQUE):
            self.sink.error(decl.value.span, f"{owner} must be a torque (N*m), but "
                            f"'{decl.value.span.text}' is {describe_dim(q.dim)}")
            return None
        overridden = name in self.overrides
        q, value = self._valued(name, q)
        if value is None:
            self.sink.error(decl.value.span, f"the start value of {owner} is not a finite "
                            "number")
            return None
        symbol = sp.Symbol(name)
        self.values[symbol] = value
        doc = decl.doc or f"input torque of source {decl.name.name} [N*m]"
        self.inputs.append(Parameter(name, symbol, value, TORQUE, q.expr, doc, decl.span,
                                     overridden, input=True))
        return Element(decl.name.name, decl.kind.name, ports, {"value": symbol}, decl.span,
                       {"value": decl.value.span}, decl.doc)

    def _build(self, expr: ast.Expr, scope: Scope) -> Quantity | None:
        builder = self._builder(scope=scope)
        try:
            q = builder.build(expr)
        except ModelError as err:
            self.sink.add(err)
            return None
        if not self._pulses_ok(builder.pulses):
            return None
        self.breakpoints.extend(builder.breakpoints)
        self.ramps.extend(builder.ramps)
        return q

    def _pulses_ok(self, pulses) -> bool:
        """A periodic pulse(t0, width, period) needs 0 < width < period (at the parameter
        values): otherwise it is never on, or always."""
        ok = True
        for call, width, period in pulses:
            w, p = _finite_value(width, self.values), _finite_value(period, self.values)
            if p is None or p <= 0:
                self.sink.error(call.args[2].span, "the period of pulse(t0, width, period) "
                                "must be positive" + (f" (it is {p:g} s)" if p is not None
                                                      else ""))
                ok = False
            elif w is None or not 0 < w < p:
                self.sink.error(call.args[1].span, "the width of pulse(t0, width, period) "
                                "must be positive and shorter than the period (it is "
                                + (f"{w:g} s" if w is not None else "not a number")
                                + f", the period {p:g} s)")
                ok = False
        return ok

    def _engageable(self) -> frozenset[str]:
        """Dog clutches and couplings, whose ``.engaged`` sources and probes may use."""
        return frozenset(s.name.name for s in self.program.statements
                         if isinstance(s, ast.ElementDecl) and s.kind.name in ("dog",
                                                                               "coupling"))

    def _relative_ports(self) -> dict[str, tuple[str | None, str | None]]:
        """The elements and sources with two ports (a, b; None for ground), whose
        ``NAME.phi_rel`` and ``NAME.w_rel`` expressions may use (computed once)."""
        if self._relative is not None:
            return self._relative
        nodes = self._node_names()
        found: dict[str, tuple[str | None, str | None]] = {}
        for stmt in self.program.statements:
            names: list[str] = []
            if isinstance(stmt, ast.ElementDecl) and stmt.kind.name in element_kinds():
                kind = element_kind(stmt.kind.name)
                if len(kind.port_names) != 2:
                    continue
                if stmt.ports:
                    names = [p.name for p in stmt.ports]
                else:
                    given = {a.name.name: a.value for a in stmt.attrs}
                    names = [v.name for v in (given.get(p) for p in kind.port_names)
                             if isinstance(v, ast.Name)]
            elif isinstance(stmt, ast.SourceDecl):
                names = [p.name for p in stmt.ports]
                names = [GROUND, *names] if len(names) == 1 else names
            if len(names) == 2 and all(n in nodes or n == GROUND for n in names):
                a, b = (None if n == GROUND else n for n in names)
                found[stmt.name.name] = (a, b)
        self._relative = found
        return found

    def _node_names(self) -> frozenset[str]:
        return frozenset(n for n, d in self.declared.items() if d.what == "node")

    def _table(self, decl: ast.TableDecl) -> Table | None:
        try:
            return build_table(decl, self._builder())
        except ModelError as err:
            self.sink.add(err)
            return None

    def _initial(self, decls: list[ast.InitialDecl], elements: list[Element]
                 ) -> list[InitialCondition]:
        prescribed = {e.ports[1]: e for e in elements if e.kind in ("speed", "angle")}
        seen: dict[str, Span] = {}
        result = []
        for decl in decls:
            node = decl.node.name
            if self._what(node) != "node":
                self._port(decl.node, "an initial condition")
                continue
            if node in seen:
                self.sink.error(decl.node.span, f"initial conditions of '{node}' are given "
                                "twice", (seen[node], "first given here"))
                continue
            seen[node] = decl.node.span
            mass = node in self._masses()  # x [m], v [m/s] for a mass
            values, spans = self._attributes(decl.attrs, MASS_INITIAL_ATTRIBUTES if mass
                                             else INITIAL_ATTRIBUTES, f"initial '{node}'",
                                             decl.node.span)
            if mass:
                values = {{"x": "phi", "v": "w"}[k]: v for k, v in values.items()}
                spans = {{"x": "phi", "v": "w"}[k]: v for k, v in spans.items()}
            source = prescribed.get(node)
            for attr in ("w",) if source is not None and source.kind == "speed" else (
                    ("phi", "w") if source is not None else ()):
                if attr in spans:
                    self.sink.error(spans[attr], f"the {'speed' if attr == 'w' else 'angle'} "
                                    f"of '{node}' is prescribed by {source.kind} source "
                                    f"'{source.name}'")
            phi, w = (values.get(a) if a in spans else None for a in ("phi", "w"))
            result.append(InitialCondition(node, phi, w, decl.span))
        return result

    def _probe(self, decl: ast.ProbeDecl) -> Probe | None:
        torques = frozenset(n for n, d in self.declared.items() if d.what in ("element",
                                                                               "source"))
        scope = Scope("a probe", time=True, nodes=self._node_names(), torques=torques,
                      tables=self.tables, engaged=self._engageable(),
                      relative=self._relative_ports(), masses=self._masses())
        q = self._build(decl.value, scope)
        if q is None:
            return None
        return Probe(decl.name.name, q.expr, q.dim, decl.span, decl.doc)

    def _port(self, ident: ast.Ident, owner: str) -> str | None | bool:
        if ident.name == GROUND:
            return None
        what = self._what(ident.name)
        if what == "node":
            return ident.name
        if what is None:
            nodes = [n for n, d in self.declared.items() if d.what == "node"] + [GROUND]
            self.sink.error(ident.span, f"unknown node '{ident.name}' in {owner}"
                            + did_you_mean(ident.name, nodes))
        else:
            self.sink.error(ident.span, f"'{ident.name}' is {_a(what)}, not a node")
        return False

    # --- states and elimination preferences ------------------------------------------------

    def _state(self, decl: ast.StateDecl) -> GearState | None:
        lockable = [s.name.name for s in self.program.statements
                    if isinstance(s, ast.ElementDecl) and s.kind.name in element_kinds()
                    and element_kind(s.kind.name).lockable]
        locked: set[str] = set()
        mentioned: dict[str, Span] = {}
        ok = True
        for clause in decl.clauses:
            for target in clause.targets:
                name = target.name
                if name not in lockable:
                    what = self._what(name)
                    if what is None:
                        message = (f"state '{decl.name.name}' names unknown coupling '{name}'"
                                   + did_you_mean(name, lockable))
                    else:
                        kind = next((s.kind.name for s in self.program.statements
                                     if isinstance(s, ast.ElementDecl) and s.name.name == name),
                                    what)
                        message = (f"'{name}' is {_a(kind)}, which cannot be locked or "
                                   f"opened; only couplings can")
                    self.sink.error(target.span, message)
                    ok = False
                elif name in mentioned:
                    self.sink.error(target.span, f"'{name}' appears twice in state "
                                    f"'{decl.name.name}'", (mentioned[name], "first here"))
                    ok = False
                else:
                    mentioned[name] = target.span
                    if clause.action.name == "lock":
                        locked.add(name)
        return GearState(decl.name.name, frozenset(locked), decl.span, decl.doc) if ok else None

    def _schedule(self, decl: ast.ScheduleDecl, elements: list[Element]) -> Schedule | None:
        q = self._build(decl.time, PARAMETERS_ONLY)
        if q is None:
            return None
        if not q.dim.compatible(TIME):
            self.sink.error(decl.time.span, f"a schedule time must be a time, not "
                            f"{describe_dim(q.dim)}")
            return None
        if _evaluates(q.expr, self.values) and evaluate(q.expr, self.values) < 0:
            self.sink.error(decl.time.span, "a schedule time must not be negative (it is "
                            f"{evaluate(q.expr, self.values):g} s; simulations start at 0)")
            return None
        action, target = decl.action.name, decl.target.name
        if action == "state":
            if self._what(target) != "state":
                states = [n for n, d in self.declared.items() if d.what == "state"]
                self.sink.error(decl.target.span, f"unknown state '{target}'"
                                + did_you_mean(target, states))
                return None
        else:
            element = next((e for e in elements if e.name == target), None)
            if element is None or not _commanded(element):
                what = element.kind if element else self._what(target)
                self.sink.error(decl.target.span, f"'{action}' takes a dog clutch, a "
                                f"coupling or a synchro; '{target}' is "
                                + (_a(what) if what else "not declared"))
                return None
        return Schedule(q.expr, action, target, decl.span)

    def _free(self, decls: list[ast.FreeDecl]) -> dict[str, Span]:
        """``free a, b``: nodes whose subsystems are free bodies on purpose."""
        free: dict[str, Span] = {}
        for decl in decls:
            for ident in decl.names:
                if self._what(ident.name) != "node":
                    self.sink.error(ident.span, f"'free' lists nodes; '{ident.name}' is "
                                    + (_a(self._what(ident.name)) if self._what(ident.name)
                                       else "not declared"))
                else:
                    free.setdefault(ident.name, ident.span)
        return free

    def _one_prescribed_motion_per_node(self, elements: list[Element]) -> None:
        """A node takes at most one prescribed speed or angle: a second one would be
        ignored, or contradict the first."""
        first: dict[str, Element] = {}
        for e in elements:
            if e.kind not in ("speed", "angle"):
                continue
            node = e.ports[1]
            if node in first:
                other = first[node]
                self.sink.error(e.span, f"node '{node}' already has a prescribed {other.kind}, "
                                f"'{other.name}': a node takes at most one prescribed motion",
                                (other.span, "first prescribed here"))
            else:
                first[node] = e

    def _keep(self, decls: list[ast.KeepDecl]) -> tuple[str, ...]:
        keep: list[str] = []
        for decl in decls:
            for ident in decl.names:
                if self._what(ident.name) != "node":
                    self.sink.error(ident.span, f"'keep' lists nodes; '{ident.name}' is "
                                    + (_a(self._what(ident.name)) if self._what(ident.name)
                                       else "not declared"))
                elif ident.name not in keep:
                    keep.append(ident.name)
        return tuple(keep)


def _shown_as_used(parameters: list[Parameter], nodes: list[Node], elements: list[Element]
                   ) -> list[Parameter]:
    """Parameters whose dimension lost its angle in the arithmetic that made them (a shaft
    stiffness G·π·D⁴/(32·L) is in N*m) take the unit of the one attribute they are given to
    directly (N*m/rad for a shaft's k), for listings and messages. Checking is unchanged:
    the radian is dimensionless."""
    used: dict[sp.Symbol, set] = {}
    for node in nodes:
        for spec, value in zip(NODE_ATTRIBUTES, (node.inertia, node.damping), strict=True):
            used.setdefault(value, set()).add(spec.dim)
    for element in elements:
        kind = element_kind(element.kind)
        for spec in kind.attributes:
            value = element.attrs.get(spec.name if not kind.is_source else "value")
            if isinstance(value, sp.Symbol):
                used.setdefault(value, set()).add(spec.dim)
    shown = []
    for p in parameters:
        dims = used.get(p.symbol, set())
        if p.dim.A == 0 and len(dims) == 1:
            (dim,) = dims
            if dim.compatible(p.dim) and dim.A != 0:
                p = replace(p, dim=dim)
        shown.append(p)
    return shown
def _commanded(element: Element) -> bool:
    """Whether schedules may engage and disengage the element: its kind's modes answer
    those commands (dog clutches, couplings, synchronisers)."""
    discrete = element_kind(element.kind).contribute(element).discrete
    return discrete is not None and bool(discrete.commands)


def _bound_problems(specs: tuple[AttributeSpec, ...], numeric: dict[str, float],
                    exprs: Mapping[str, sp.Expr]) -> list[tuple[str, str]]:
    """(attribute, message) for every known value outside its kind's bound: a negative
    stiffness, inertia or damping, a radius or tooth count that is not positive."""
    problems = []
    for spec in specs:
        if spec.name not in numeric or spec.out_of_bounds(numeric[spec.name]) is None:
            continue
        expr = exprs[spec.name]
        where = " at the parameter values" if isinstance(expr, sp.Basic) and \
            expr.free_symbols else ""
        problems.append((spec.name, f"{spec.described} {spec.out_of_bounds(numeric[spec.name])}"
                                    f" (it is {format_si(numeric[spec.name], spec.dim)}{where})"))
    return problems


def _finite_value(expr: sp.Expr, values: dict[sp.Symbol, float]) -> float | None:
    """The value of ``expr`` at the parameter values if it is a finite number, else None."""
    try:
        value = evaluate(expr, values)
    except ValueError:
        return None
    return value if _finite(value) else None


def _evaluates(expr: sp.Expr, values: dict[sp.Symbol, float]) -> bool:
    try:
        return _finite(evaluate(expr, values))
    except ValueError:
        return False


def _element_kinds() -> list[str]:
    """Kinds that the element statement ``KIND NAME a -- b …`` declares (not sources)."""
    return sorted(k for k, kind in element_kinds().items() if not kind.is_source)


def _unique(exprs: list[sp.Expr]) -> list[sp.Expr]:
    out: list[sp.Expr] = []
    for e in exprs:
        if e not in out:
            out.append(e)
    return out


def _finite(value: float) -> bool:
    return value == value and value not in (float("inf"), float("-inf"))


def _a(noun: str) -> str:
    """'a node', 'an element'."""
    return f"{'an' if noun[:1] in 'aeiou' else 'a'} {noun}"
