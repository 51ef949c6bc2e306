"""Broken variants of every stdlib model: each one must fail with a located diagnostic.

Every stdlib model is mutated programmatically at deterministic places inside its
statements (a deleted ``=``, ``-``, ``:``, ``(``, ``^``, quote, keyword letter or comma, a
shortened or misspelled name, a wrong or misspelled unit). Each variant is compiled through
the Python API and must raise :class:`ptmc.ModelError` whose first diagnostic is on the line
that was changed, or, where the change only makes a later reference fail (a shortened
declaration name, a parameter given a unit of the wrong dimension), on the line of the first
use. A sample of the variants (one per kind of mutation) also goes through ``ptmc check``:
exit status 1, ``FILE:LINE:COL: error:`` on the first line of stderr, never a traceback.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

import ptmc
from ptmc.dsl.elaborate import RESERVED

from support import STDLIB, run_ptmc

MODELS = sorted(STDLIB.glob("*.ptm"))

_STRING = re.compile(r'"([^"\\\n]|\\.)*"')
_PARAM = re.compile(r"^param\s+(?P<name>\w+)\s*(?P<eq>=)")
_INERTIA = re.compile(r"^inertia\s+(?P<name>\w+)")
_ELEMENT = re.compile(r"^(?P<kind>\w+)\s+(?P<name>\w+)\s+(?P<a>\w+)\s+(?P<dashes>--)\s+(?P<b>\w+)")
_STATE = re.compile(r"^state\s+(?P<name>\w+)\s*(?P<colon>:)")
_IDENT = re.compile(r"[A-Za-z_]\w*")


# --- reading a model's lines -------------------------------------------------------------


@dataclass(frozen=True)
class Line:
    """One source line, with ``code``: the same text with strings and comments blanked out
    (columns unchanged), so that the regular expressions only see statements."""

    index: int  # 0-based
    text: str
    code: str
    strings: tuple[tuple[int, int], ...]  # [start, end) of each string in ``text``

    @property
    def number(self) -> int:
        return self.index + 1


def _scan(index: int, text: str) -> Line:
    code = list(text)
    strings = []
    pos = 0
    while pos < len(text):
        if text[pos] == "#":
            code[pos:] = " " * (len(text) - pos)
            break
        if text[pos] == '"' and (m := _STRING.match(text, pos)):
            strings.append((m.start(), m.end()))
            code[m.start():m.end()] = " " * (m.end() - m.start())
            pos = m.end()
            continue
        pos += 1
    return Line(index, text, "".join(code), tuple(strings))


class Model:
    """A stdlib model's lines and declared names, and where each name is first used."""

    def __init__(self, path: Path):
        self.path = path
        self.text = path.read_text()
        self.lines = [_scan(i, t) for i, t in enumerate(self.text.split("\n"))]
        self.params = [(ln, m) for ln in self.lines if (m := _PARAM.match(ln.code))]
        self.inertias = [(ln, m) for ln in self.lines if (m := _INERTIA.match(ln.code))]
        self.elements = [(ln, m) for ln in self.lines if (m := _ELEMENT.match(ln.code))]
        self.states = [(ln, m) for ln in self.lines if (m := _STATE.match(ln.code))]
        self.names = {m["name"] for _, m in self.params + self.inertias + self.elements
                      + self.states}

    def fresh(self, name: str) -> bool:
        """``name`` is a valid identifier that the model does not declare (and not reserved)."""
        return bool(_IDENT.fullmatch(name)) and name not in self.names and name not in RESERVED

    def first_use(self, name: str, after: int) -> tuple[Line, int] | None:
        """The first line after line index ``after`` that uses ``name``, and its column."""
        word = re.compile(rf"\b{re.escape(name)}\b")
        for line in self.lines[after + 1:]:
            if m := word.search(line.code):
                return line, m.start() + 1
        return None

    def replaced(self, line: Line, new_text: str) -> str:
        lines = [ln.text for ln in self.lines]
        lines[line.index] = new_text
        return "\n".join(lines)


def _delete(text: str, pos: int) -> str:
    return text[:pos] + text[pos + 1:]


def _next_token_col(text: str, pos: int) -> int:
    """1-based column of the first non-blank character at or after ``pos``."""
    while pos < len(text) and text[pos] in " \t":
        pos += 1
    return pos + 1


# --- the variants ------------------------------------------------------------------------


@dataclass(frozen=True)
class Variant:
    model: str
    kind: str
    text: str
    line: int  # where the first diagnostic must be
    col: int | None = None  # and its column, where that is certain
    message: str | tuple[str, ...] = ()  # part(s) of its message

    @property
    def id(self) -> str:
        return f"{self.model}-{self.kind}"


Builder = Callable[[Model], "Variant | None"]
BUILDERS: dict[str, Builder] = {}


def variant(kind: str) -> Callable[[Builder], Builder]:
    def register(fn: Builder) -> Builder:
        BUILDERS[kind] = fn
        return fn
    return register


def _v(model: Model, kind: str, line: Line, new_text: str, expect_line: int,
       col: int | None = None, message: str | tuple[str, ...] = ()) -> Variant:
    return Variant(model.path.stem, kind, model.replaced(line, new_text), expect_line, col,
                   message)


@variant("param-equals-deleted")
def _param_equals(model: Model) -> Variant | None:
    for line, m in model.params[:1]:
        new = _delete(line.text, m.start("eq"))
        return _v(model, "param-equals-deleted", line, new, line.number,
                  _next_token_col(new, m.start("eq")), "expected '='")
    return None


@variant("dash-deleted")
def _dash(model: Model) -> Variant | None:
    for line, m in model.elements[:1]:
        new = _delete(line.text, m.start("dashes"))
        return _v(model, "dash-deleted", line, new, line.number, m.start("dashes") + 1,
                  "expected '--' between the two ends of the element")
    return None


@variant("port-letter-deleted")
def _port_letter(model: Model) -> Variant | None:
    """Delete one letter of a node name used by an element (the first that stays a name)."""
    for line, m in model.elements:
        for port in ("a", "b"):
            name = m[port]
            if name == "ground":
                continue
            for i in range(len(name)):
                new_name = _delete(name, i)
                if model.fresh(new_name):
                    new = line.text[:m.start(port)] + new_name + line.text[m.end(port):]
                    return _v(model, "port-letter-deleted", line, new, line.number,
                              m.start(port) + 1, f"unknown node '{new_name}'")
    return None


@variant("port-misspelled")
def _port_misspelled(model: Model) -> Variant | None:
    """Double the last letter of the second node of the last element (``wheel`` → ``wheell``).

    (A swap of two letters is not used: difflib can rank another node as close, see
    test_diagnostics.test_did_you_mean_prefers_a_transposition.)"""
    for line, m in reversed(model.elements):
        for port in ("b", "a"):
            name = m[port]
            if name == "ground":
                continue
            new_name = name + name[-1]
            if model.fresh(new_name):
                new = line.text[:m.start(port)] + new_name + line.text[m.end(port):]
                return _v(model, "port-misspelled", line, new, line.number, m.start(port) + 1,
                          (f"unknown node '{new_name}' in ", f"; did you mean '{name}'?"))
    return None


@variant("inertia-unit-wrong-dimension")
def _inertia_unit(model: Model) -> Variant | None:
    """``kg*m^2`` → ``N*m/rad`` in a parameter that an inertia uses: located at the use."""
    for line, m in model.params:
        unit = line.code.find("kg*m^2")
        use = model.first_use(m["name"], line.index)
        if unit < 0 or use is None:
            continue
        use_line, use_col = use
        node = _INERTIA.match(use_line.code)
        if not node or not re.search(rf"\bJ\s*=\s*{m['name']}\b", use_line.code):
            continue
        new = line.text[:unit] + "N*m/rad" + line.text[unit + len("kg*m^2"):]
        return _v(model, "inertia-unit-wrong-dimension", line, new, use_line.number, use_col,
                  f"'J' of inertia '{node['name']}' must be")
    return None


@variant("unit-Nm")
def _unit_nm(model: Model) -> Variant | None:
    for line, _ in model.params:
        pos = line.code.find("N*m")
        if pos >= 0:
            new = line.text[:pos] + "Nm" + line.text[pos + 3:]
            return _v(model, "unit-Nm", line, new, line.number, pos + 1,
                      "unknown unit 'Nm'; write 'N*m'")
    return None


@variant("unit-caret-deleted")
def _unit_caret(model: Model) -> Variant | None:
    for line, _ in model.params:
        pos = line.code.find("m^2")
        if pos >= 0:
            new = _delete(line.text, pos + 1)
            return _v(model, "unit-caret-deleted", line, new, line.number, pos + 1,
                      "unknown unit 'm2'")
    return None


@variant("attr-equals-deleted")
def _attr_equals(model: Model) -> Variant | None:
    for line, m in model.elements:
        eq = line.code.find("=", m.end("b"))
        if eq >= 0:
            new = _delete(line.text, eq)
            return _v(model, "attr-equals-deleted", line, new, line.number,
                      _next_token_col(new, eq), "expected '='")
    return None


@variant("param-name-shortened")
def _param_name(model: Model) -> Variant | None:
    """Delete the last letter of a parameter's name: its first use no longer resolves."""
    for line, m in model.params:
        name = m["name"]
        use = model.first_use(name, line.index)
        if not model.fresh(name[:-1]) or use is None:
            continue
        new = _delete(line.text, m.end("name") - 1)
        return _v(model, "param-name-shortened", line, new, use[0].number, use[1],
                  f"unknown name '{name}'")
    return None


@variant("node-name-shortened")
def _node_name(model: Model) -> Variant | None:
    """Delete the first letter of a node's name: the first element using it fails."""
    for line, m in model.inertias:
        name = m["name"]
        use = model.first_use(name, line.index)
        if not model.fresh(name[1:]) or use is None:
            continue
        new = _delete(line.text, m.start("name"))
        return _v(model, "node-name-shortened", line, new, use[0].number, use[1],
                  f"unknown node '{name}'")
    return None


@variant("closing-quote-deleted")
def _closing_quote(model: Model) -> Variant | None:
    for line, _ in model.params:
        if line.strings:
            start, end = line.strings[-1]
            new = _delete(line.text, end - 1)
            return _v(model, "closing-quote-deleted", line, new, line.number, start + 1,
                      "unterminated string")
    return None


@variant("param-keyword-letter-deleted")
def _param_keyword(model: Model) -> Variant | None:
    for line, m in model.params[:1]:
        new = _delete(line.text, 0)
        return _v(model, "param-keyword-letter-deleted", line, new, line.number,
                  m.start("eq"), "'aram' is not a keyword; did you mean 'param'?")
    return None


@variant("inertia-keyword-letter-deleted")
def _inertia_keyword(model: Model) -> Variant | None:
    for line, _ in model.inertias[:1]:
        return _v(model, "inertia-keyword-letter-deleted", line, _delete(line.text, 0),
                  line.number)
    return None


@variant("attr-comma-deleted")
def _attr_comma(model: Model) -> Variant | None:
    for line, m in model.elements:
        comma = line.code.find(",", m.end("b"))
        if comma >= 0:
            new = _delete(line.text, comma)
            return _v(model, "attr-comma-deleted", line, new, line.number,
                      _next_token_col(new, comma))
    return None


@variant("state-colon-deleted")
def _state_colon(model: Model) -> Variant | None:
    for line, m in model.states[:1]:
        new = _delete(line.text, m.start("colon"))
        return _v(model, "state-colon-deleted", line, new, line.number,
                  _next_token_col(new, m.start("colon")), "expected ':'")
    return None


@variant("open-paren-deleted")
def _open_paren(model: Model) -> Variant | None:
    for line, _ in model.params:
        pos = line.code.find("(")
        if pos >= 0:
            new = _delete(line.text, pos)
            close = new.index(")", pos)
            return _v(model, "open-paren-deleted", line, new, line.number, close + 1,
                      "unexpected ')'")
    return None


def _variants() -> Iterator[Variant]:
    for path in MODELS:
        model = Model(path)
        for build in BUILDERS.values():
            if (v := build(model)) is not None:
                assert v.text != model.text
                yield v


VARIANTS = list(_variants())


def _cli_sample() -> list[Variant]:
    """One variant per kind of mutation, taken from a different model each time."""
    sample = []
    stems = [p.stem for p in MODELS]
    for k, kind in enumerate(BUILDERS):
        of_kind = [v for v in VARIANTS if v.kind == kind]
        preferred = [v for v in of_kind if v.model == stems[k % len(stems)]]
        sample.append((preferred or of_kind)[0])
    return sample


CLI_SAMPLE = _cli_sample()


# --- tests -------------------------------------------------------------------------------


def test_there_are_stdlib_models():
    assert len(MODELS) >= 4


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_unmodified_model_is_accepted(path):
    """The variants are only meaningful if the originals compile."""
    ptmc.load(str(path))


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_every_model_yields_many_variants(path):
    kinds = {v.kind for v in VARIANTS if v.model == path.stem}
    assert len(kinds) >= 10, sorted(set(BUILDERS) - kinds)


@pytest.mark.parametrize("variant", VARIANTS, ids=[v.id for v in VARIANTS])
def test_variant_through_api(variant, write_model):
    path = write_model(variant.text, name=f"{variant.model}.ptm")
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(path))
    first = info.value.diagnostics[0]
    assert first.span is not None, first.message
    assert first.span.source.name == str(path)
    assert first.span.line == variant.line, info.value.render()
    if variant.col is not None:
        assert first.span.col == variant.col, info.value.render()
    fragments = (variant.message,) if isinstance(variant.message, str) else variant.message
    for fragment in fragments:
        assert fragment in first.message
    head = info.value.render().splitlines()[0]
    assert re.match(rf"^{re.escape(str(path))}:{variant.line}:\d+: error: ", head)


@pytest.mark.parametrize("variant", CLI_SAMPLE, ids=[v.id for v in CLI_SAMPLE])
def test_variant_through_cli(variant, write_model):
    path = write_model(variant.text, name=f"{variant.model}.ptm")
    result = run_ptmc("check", path)
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stdout == ""
    head = result.stderr.splitlines()[0]
    m = re.match(rf"^{re.escape(str(path))}:(\d+):(\d+): error: ", head)
    assert m, head
    assert int(m[1]) == variant.line, result.stderr
    if variant.col is not None:
        assert int(m[2]) == variant.col, result.stderr
    # The source line and a caret follow the header.
    lines = result.stderr.splitlines()
    assert lines[1].strip() == variant.text.split("\n")[variant.line - 1].strip()
    assert lines[2].strip().startswith("^")
