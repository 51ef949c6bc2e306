"""Text → AST. lark (LALR, contextual lexer) with the grammar in ``grammar.lark``.

Parse errors become :class:`~ptmc.dsl.diagnostics.ModelError` with the location of the
offending token and a message that names what was expected in words, plus hints for the
mistakes people actually make (``Nm`` for ``N*m``, ``-`` for ``--``, a missing comma).
"""

from __future__ import annotations

from functools import cache
from importlib import resources

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from . import ast
from .diagnostics import ModelError, SourceFile, Span, did_you_mean

KEYWORDS = ("model", "include", "param", "inertia", "state", "keep")

_EXPRESSION_START = {"NUMBER", "NAME", "LPAR", "MINUS", "PLUS"}

# How each terminal is named in messages.
_TERMINAL_WORDS = {
    "NAME": "a name",
    "NUMBER": "a number",
    "UNIT": "a unit",
    "STRING": "a quoted string",
    "_NL": "the end of the line",
    "$END": "the end of the file",
    "STATE_ACTION": "'lock' or 'open'",
}


@cache
def _parser() -> Lark:
    grammar = resources.files(__package__).joinpath("grammar.lark").read_text()
    return Lark(grammar, parser="lalr", lexer="contextual", propagate_positions=True,
                maybe_placeholders=False)


def parse(source: SourceFile) -> ast.Module:
    """Parse one file. Raises ModelError on a syntax error."""
    try:
        tree = _parser().parse(source.text)
    except UnexpectedInput as err:
        raise _syntax_error(source, err) from None
    statements = _Builder(source).transform(tree)
    return ast.Module(source, tuple(statements))


def parse_expression(text: str, source_name: str = "<parameter override>") -> ast.Expr:
    """Parse a lone expression (e.g. the VALUE of ``-p NAME=VALUE``)."""
    source = SourceFile(source_name, f"param _override = {text}")
    module = parse(source)
    if len(module.statements) != 1 or not isinstance(module.statements[0], ast.ParamDecl):
        raise ModelError.at(None, f"'{text}' is not a single value")
    return module.statements[0].value


# --- tree → AST ---------------------------------------------------------------------------


class _Builder(Transformer):
    """Builds frozen AST dataclasses with spans from lark's parse tree."""

    def __init__(self, source: SourceFile):
        super().__init__()
        self.source = source

    def _span(self, meta) -> Span:
        return Span(self.source, meta.line, meta.column, meta.end_line, meta.end_column)

    def _tok(self, tok: Token) -> Span:
        return Span(self.source, tok.line, tok.column, tok.end_line, tok.end_column)

    def _ident(self, tok: Token) -> ast.Ident:
        return ast.Ident(str(tok), self._tok(tok))

    @staticmethod
    def _split(children):
        """Separate the trailing optional parts (attrs list, doc string) from the rest."""
        attrs: tuple = ()
        doc = None
        rest = list(children)
        if rest and isinstance(rest[-1], _Doc):
            doc = rest.pop().text
        if rest and isinstance(rest[-1], _Attrs):
            attrs = rest.pop().items
        return rest, attrs, doc

    def start(self, children):
        return [c for c in children if not isinstance(c, Token)]

    @v_args(meta=True)
    def model_decl(self, meta, children):
        rest, _, doc = self._split(children)
        return ast.ModelDecl(self._ident(rest[1]), doc, self._span(meta))

    @v_args(meta=True)
    def include_decl(self, meta, children):
        tok = children[1]
        return ast.IncludeDecl(_unquote(tok), self._tok(tok), self._span(meta))

    @v_args(meta=True)
    def param_decl(self, meta, children):
        rest, _, doc = self._split(children)
        return ast.ParamDecl(self._ident(rest[1]), rest[3], doc, self._span(meta))

    @v_args(meta=True)
    def node_decl(self, meta, children):
        rest, attrs, doc = self._split(children)
        return ast.NodeDecl(self._ident(rest[0]), self._ident(rest[1]), attrs, doc,
                            self._span(meta))

    @v_args(meta=True)
    def element_decl(self, meta, children):
        rest, attrs, doc = self._split(children)
        kind, name, a, _dashes, b = rest
        return ast.ElementDecl(self._ident(kind), self._ident(name),
                               (self._ident(a), self._ident(b)), attrs, doc, self._span(meta))

    @v_args(meta=True)
    def state_decl(self, meta, children):
        rest, _, doc = self._split(children)
        clauses = tuple(c for c in rest if isinstance(c, ast.StateClause))
        return ast.StateDecl(self._ident(rest[1]), clauses, doc, self._span(meta))

    @v_args(meta=True)
    def state_clause(self, meta, children):
        names = [c for c in children if isinstance(c, Token) and c.type == "NAME"]
        return ast.StateClause(self._ident(children[0]), tuple(map(self._ident, names)),
                               self._span(meta))

    @v_args(meta=True)
    def keep_decl(self, meta, children):
        names = [c for c in children if isinstance(c, Token) and c.type == "NAME"]
        return ast.KeepDecl(tuple(map(self._ident, names)), self._span(meta))

    def attrs(self, children):
        return _Attrs(tuple(c for c in children if isinstance(c, ast.Attr)))

    @v_args(meta=True)
    def attr(self, meta, children):
        return ast.Attr(self._ident(children[0]), children[2], self._span(meta))

    def doc(self, children):
        return _Doc(_unquote(children[0]))

    # expressions
    @v_args(meta=True)
    def number(self, meta, children):
        unit = None
        if len(children) == 2:
            unit = ast.UnitText(str(children[1]), self._tok(children[1]))
        return ast.Number(str(children[0]), unit, self._span(meta))

    @v_args(meta=True)
    def name(self, meta, children):
        return ast.Name(str(children[0]), self._span(meta))

    @v_args(meta=True)
    def member(self, meta, children):
        return ast.Member(self._ident(children[0]), self._ident(children[2]), self._span(meta))

    @v_args(meta=True)
    def call(self, meta, children):
        args = tuple(c for c in children[1:] if not isinstance(c, Token))
        return ast.Call(self._ident(children[0]), args, self._span(meta))

    def paren(self, children):
        return children[1]

    @v_args(meta=True)
    def binary(self, meta, children):
        left, op, right = children
        return ast.Binary(str(op), left, right, self._span(meta))

    @v_args(meta=True)
    def unary(self, meta, children):
        op, operand = children
        return ast.Unary(str(op), operand, self._span(meta))


class _Attrs:
    def __init__(self, items):
        self.items = items


class _Doc:
    def __init__(self, text):
        self.text = text


def _unquote(tok: Token) -> str:
    body = str(tok)[1:-1]
    return body.replace('\\"', '"').replace("\\\\", "\\")


# --- syntax errors ------------------------------------------------------------------------


def _syntax_error(source: SourceFile, err: UnexpectedInput) -> ModelError:
    line = getattr(err, "line", None) or 1
    col = getattr(err, "column", None) or 1
    if isinstance(err, UnexpectedCharacters):
        return ModelError.at(Span(source, line, col, line, col + 1),
                             _unexpected_character(source, line, col))
    if isinstance(err, UnexpectedEOF):
        lines = source.text.splitlines() or [""]
        last = len(lines)
        span = Span(source, last, len(lines[-1]) + 1, last, len(lines[-1]) + 2)
        return ModelError.at(span, "unexpected end of file; expected "
                             + _expected_words(set(err.expected)))
    assert isinstance(err, UnexpectedToken)
    tok = err.token
    if tok.type == "$END" or tok.line is None:
        lines = source.text.splitlines() or [""]
        span = Span(source, len(lines), len(lines[-1]) + 1, len(lines), len(lines[-1]) + 2)
    elif tok.type == "_NL":
        span = Span(source, tok.line, tok.column, tok.line, tok.column + 1)
    else:
        span = Span(source, tok.line, tok.column, tok.end_line or tok.line,
                    tok.end_column or tok.column + len(tok))
    return ModelError.at(span, _unexpected_token_message(source, tok, set(err.expected)))


def _unexpected_character(source: SourceFile, line: int, col: int) -> str:
    text = source.line(line)
    ch = text[col - 1] if col - 1 < len(text) else ""
    if ch == '"':
        return "unterminated string: a string must close with '\"' on the same line"
    if ch == ";":
        return "unexpected ';': statements end at the end of the line"
    if ch in "{}[]":
        return f"unexpected '{ch}': group expressions with '(' and ')'"
    if ch == "=" and text[col - 2: col] == "==":
        return "unexpected '=': write a single '=' to give a value"
    if ch.isprintable() and ch:
        return f"unexpected character '{ch}'"
    return f"unexpected character {ch!r}"


def _unexpected_token_message(source: SourceFile, tok: Token, expected: set[str]) -> str:
    got = _describe_token(tok)
    line_text = source.line(tok.line) if tok.line else ""
    first_word = line_text.split()[0] if line_text.split() else ""
    statement_start = expected >= {"MODEL", "PARAM", "INERTIA"}

    if expected == {"DASHES"}:
        hint = " (the two ends of an element are joined with '--')" if tok == "-" else ""
        return f"expected '--' between the two ends of the element, got {got}{hint}"
    if statement_start:
        return f"unexpected {got} at the start of a statement; expected a keyword " \
               f"({', '.join(KEYWORDS)}) or an element 'KIND NAME a -- b …'"
    if tok.type in ("_NL", "$END") and expected & _EXPRESSION_START:
        return "expected a value, but the line ended"
    if tok.type == "UNIT" and expected & {"COMMA", "_NL"}:
        return f"unexpected {got} after a unit; units are written without spaces, e.g. N*m/rad"
    if tok.type == "NAME" and "COMMA" in expected and "EQUAL" not in expected:
        if "_NL" in expected or "$END" in expected:
            return (f"unexpected {got}; separate attributes with ',' "
                    f"(e.g. 'k = 1e4 N*m/rad, c = 2 N*m*s/rad')")
    if tok.type == "NAME" and expected == {"EQUAL"}:
        return f"expected '=' after '{_prev_name(line_text, tok)}', got {got}"
    if first_word and first_word not in KEYWORDS and expected == {"NAME"}:
        hint = did_you_mean(first_word, KEYWORDS)
        if hint:
            return f"unexpected {got}; '{first_word}' is not a keyword{hint}"
    return f"unexpected {got}; expected {_expected_words(expected)}"


def _prev_name(line_text: str, tok: Token) -> str:
    before = line_text[: tok.column - 1].split()
    return before[-1] if before else "the name"


def _describe_token(tok: Token) -> str:
    if tok.type == "_NL":
        return "the end of the line"
    if tok.type == "$END":
        return "the end of the file"
    if tok.type == "NAME":
        return f"name '{tok}'"
    if tok.type == "NUMBER":
        return f"number '{tok}'"
    if tok.type == "STRING":
        return f"string {tok}"
    if tok.type in KEYWORD_TERMINALS:
        return f"keyword '{tok}'"
    return f"'{tok}'"


KEYWORD_TERMINALS = {k.upper() for k in KEYWORDS} | {"STATE_ACTION"}


def _expected_words(expected: set[str]) -> str:
    words = []
    for name in sorted(expected):
        if name in _TERMINAL_WORDS:
            words.append(_TERMINAL_WORDS[name])
            continue
        try:
            pattern = _parser().get_terminal(name).pattern
        except KeyError:
            continue
        if pattern.type == "str":
            words.append(f"'{pattern.value}'")
        else:
            words.append(name.lower())
    words = sorted(set(words))
    if not words:
        return "something else"
    if len(words) == 1:
        return words[0]
    return ", ".join(words[:-1]) + " or " + words[-1]
