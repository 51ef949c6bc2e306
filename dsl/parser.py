"""Text → AST. lark (LALR, contextual lexer) with the grammar in ``grammar.lark``.

Parse errors become located :class:`~ptmc.core.errors.ModelError` objects worded by
:mod:`ptmc.dsl.syntax_errors`. The parse tree is walked without recursion, and an expression
may nest at most :data:`~ptmc.core.limits.MAX_NESTING` levels deep (powers
:data:`~ptmc.core.limits.MAX_POWER_NESTING`) and hold at most
:data:`~ptmc.core.limits.MAX_EXPRESSION_NODES` nodes, so that no later stage recurses deeper
than the Python stack allows.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import sys
from importlib import resources

import lark
from lark import Lark, Token, Tree, v_args
from lark.exceptions import UnexpectedInput, VisitError
from lark.lark import PostLex
from lark.visitors import Transformer_NonRecursive

from ..core.diagnostics import SourceFile, Span
from ..core.errors import ModelError
from ..core.limits import MAX_EXPRESSION_NODES, MAX_NESTING, MAX_POWER_NESTING
from . import ast
from .syntax_errors import syntax_error


class _BracketNewlines(PostLex):
    """Drops line breaks inside ( ) and [ ], so tables and long expressions may span lines."""

    always_accept = ("_NL",)
    _open = {"LPAR", "LSQB"}
    _close = {"RPAR", "RSQB"}

    def process(self, stream):
        depth = 0
        for tok in stream:
            if tok.type in self._open:
                depth += 1
            elif tok.type in self._close:
                depth = max(0, depth - 1)
            elif tok.type == "_NL" and depth:
                continue
            yield tok


# The LALR tables take ~80 ms to build and ~6 ms to load: the facade keeps them in its cache
# folder (serialized_parser / install_parser) so that a command does not rebuild them.
_PARSER: Lark | None = None
# Options lark lets a saved parser be given again when it is loaded (lark's own cache does
# the same); everything else is part of the saved tables.
_LOAD_OPTIONS = frozenset({"postlex", "transformer", "lexer_callbacks", "use_bytes", "debug",
                           "g_regex_flags", "regex", "propagate_positions", "tree_class",
                           "_plugins"})


def _grammar() -> str:
    return resources.files(__package__).joinpath("grammar.lark").read_text()


def _parser() -> Lark:
    global _PARSER
    if _PARSER is None:
        _PARSER = Lark(_grammar(), parser="lalr", lexer="contextual", propagate_positions=True,
                       maybe_placeholders=False, postlex=_BracketNewlines())
    return _PARSER


def parser_key() -> str:
    """What a saved parser depends on: the grammar, lark's and Python's versions (hex)."""
    text = f"{_grammar()}\0{lark.__version__}\0{sys.version}"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def serialized_parser() -> bytes:
    """The parser's tables (lark's ``save``), built if need be, for :func:`install_parser`."""
    buffer = io.BytesIO()
    _parser().save(buffer, _LOAD_OPTIONS)
    return buffer.getvalue()


def install_parser(data: bytes) -> bool:
    """Use the tables ``data`` written by :func:`serialized_parser` (for the same
    :func:`parser_key`) instead of building them; False, and nothing changed, if they do not
    load. The caller vouches for the bytes (they are unpickled): the facade reads them only
    from its own cache folder, after checking their SHA-256."""
    global _PARSER
    try:
        loaded = Lark.__new__(Lark)._load(io.BytesIO(data), postlex=_BracketNewlines(),
                                          propagate_positions=True)
    except Exception:  # damaged or from another lark: build the parser instead
        return False
    _PARSER = loaded
    return True


def parser_ready() -> bool:
    """Whether the parser is built or installed in this process."""
    return _PARSER is not None


def parse(source: SourceFile) -> ast.Module:
    """Parse one file. Raises ModelError on a syntax error."""
    try:
        tree = _parser().parse(source.text)
    except UnexpectedInput as err:
        raise syntax_error(source, err, _parser()) from None
    _check_expressions(tree, source)
    try:
        statements = _Builder(source).transform(tree)
    except VisitError as err:  # pragma: no cover - the builder raises nothing of its own
        raise err.orig_exc from None
    return ast.Module(source, tuple(statements))


# Rules of the parse tree that are expressions, and those among them that nest: the operand
# of a sign or of '^', an argument, a parenthesized expression. Chains of + - * / do not
# count: they are built as one sum or product.
_EXPRESSION_RULES = frozenset({"binary", "unary", "number", "name", "member", "call", "paren"})
_NESTING_RULES = frozenset({"unary", "call", "paren"})


def _check_expressions(tree: Tree, source: SourceFile) -> None:
    """Enforce MAX_NESTING and MAX_EXPRESSION_NODES on every expression (top-down, without
    recursion); the error is located where the limit is passed."""
    sizes: dict[int, int] = {}
    stack: list[tuple[Tree, int, int, Tree | None]] = [(tree, 0, 0, None)]
    while stack:
        node, depth, powers, root = stack.pop()
        if node.data in _EXPRESSION_RULES:
            root = root or node
            sizes[id(root)] = size = sizes.get(id(root), 0) + 1
            if size > MAX_EXPRESSION_NODES:
                raise ModelError.at(_start(root, source, whole=True), f"expression too long: "
                                    f"more than {MAX_EXPRESSION_NODES} numbers, names and "
                                    "operators")
            power = node.data == "binary" and node.children[1] == "^"
            if node.data in _NESTING_RULES or power:
                depth += 1
                if depth > MAX_NESTING:
                    raise ModelError.at(_start(node, source), f"expression nested too deeply: "
                                        f"more than {MAX_NESTING} levels of parentheses, "
                                        "calls, signs and '^'")
            if power:
                powers += 1
                if powers > MAX_POWER_NESTING:
                    raise ModelError.at(_start(node, source), f"powers nested too deeply: "
                                        f"more than {MAX_POWER_NESTING} '^' within one another")
        else:
            root = None
        stack.extend((c, depth, powers, root) for c in reversed(node.children)
                     if isinstance(c, Tree))


def _start(node: Tree, source: SourceFile, whole: bool = False) -> Span:
    """Where ``node`` starts: one character, or (``whole``) up to the end of its first line."""
    meta = node.meta
    end = meta.end_column if whole and meta.end_line == meta.line else meta.column + 1
    if whole and meta.end_line != meta.line:
        end = len(source.line(meta.line)) + 1
    return Span(source, meta.line, meta.column, meta.line, end)


def parse_expression(text: str, source_name: str = "<parameter override>") -> ast.Expr:
    """Parse a lone expression (e.g. the VALUE of ``-p NAME=VALUE``)."""
    source = SourceFile(source_name, f"param _override = {text}")
    module = parse(source)
    if len(module.statements) != 1 or not isinstance(module.statements[0], ast.ParamDecl):
        raise ModelError.at(None, f"'{text}' is not a single value")
    return module.statements[0].value


# --- tree → AST ---------------------------------------------------------------------------


class _Builder(Transformer_NonRecursive):
    """Builds frozen AST dataclasses with spans from lark's parse tree (without recursion,
    so that a long chain such as a sum of thousands of terms is fine)."""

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
        kind, name, *ports = [t for t in rest if t.type == "NAME"]
        at = any(t.type == "AT" for t in rest)
        return ast.ElementDecl(self._ident(kind), self._ident(name),
                               tuple(map(self._ident, ports)), attrs, doc, self._span(meta), at)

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

    @v_args(meta=True)
    def free_decl(self, meta, children):
        names = [c for c in children if isinstance(c, Token) and c.type == "NAME"]
        return ast.FreeDecl(tuple(map(self._ident, names)), self._span(meta))

    @v_args(meta=True)
    def source_decl(self, meta, children):
        rest, _, doc = self._split(children)
        names = [c for c in rest if isinstance(c, Token) and c.type == "NAME"]
        value = next(c for c in rest if not isinstance(c, Token))
        return ast.SourceDecl(self._ident(rest[0]), self._ident(names[0]),
                              tuple(map(self._ident, names[1:])), value, doc, self._span(meta))

    @v_args(meta=True)
    def input_decl(self, meta, children):
        source = next(c for c in children if isinstance(c, ast.SourceDecl))
        return dataclasses.replace(source, input=True, span=self._span(meta))

    @v_args(meta=True)
    def initial_decl(self, meta, children):
        rest, attrs, doc = self._split(children)
        return ast.InitialDecl(self._ident(rest[1]), attrs, doc, self._span(meta))

    @v_args(meta=True)
    def probe_decl(self, meta, children):
        rest, _, doc = self._split(children)
        return ast.ProbeDecl(self._ident(rest[1]), rest[3], doc, self._span(meta))

    @v_args(meta=True)
    def table_decl(self, meta, children):
        rest, _, doc = self._split(children)
        body = rest[3]
        rows = body if isinstance(body, tuple) else None
        file = body if isinstance(body, ast.TableFile) else None
        periodic = next((self._tok(c) for c in rest[4:]
                         if isinstance(c, Token) and c.type == "PERIODIC"), None)
        return ast.TableDecl(self._ident(rest[0]), self._ident(rest[1]), rows, file, doc,
                             self._span(meta), periodic)

    @v_args(meta=True)
    def schedule_decl(self, meta, children):
        rest, _, doc = self._split(children)
        time = next(c for c in rest if not isinstance(c, Token))
        action, target = [c for c in rest if isinstance(c, Token)][-2:]
        return ast.ScheduleDecl(time, self._ident(action), self._ident(target), doc,
                                self._span(meta))

    def inline_table(self, children):
        return tuple(c for c in children if isinstance(c, tuple))

    def table_row(self, children):
        return tuple(c for c in children if not isinstance(c, Token))

    @v_args(meta=True)
    def file_table(self, meta, children):
        strings = tuple((_unquote(c), self._tok(c)) for c in children
                        if isinstance(c, Token) and c.type == "STRING")
        return ast.TableFile(self._ident(children[0]), strings, self._span(meta))

    def attrs(self, children):
        return _Attrs(tuple(c for c in children if isinstance(c, ast.Attr)))

    @v_args(meta=True)
    def attr(self, meta, children):
        return ast.Attr(self._ident(children[0]), children[2], self._span(meta))

    @v_args(meta=True)
    def list_value(self, meta, children):
        items = tuple(c for c in children if not isinstance(c, Token))
        unit = next((ast.UnitText(str(c), self._tok(c)) for c in children
                     if isinstance(c, Token) and c.type == "UNIT"), None)
        return ast.ListValue(items, unit, self._span(meta))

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
