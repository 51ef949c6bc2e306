"""Wording of syntax errors: what was expected, in words, and hints for common mistakes.

lark reports the offending token and the terminals the parser would have accepted; this
module turns that into one located message. Hints cover the mistakes people make: ``-`` for
``--``, a missing comma or ``=``, ``==``, ``;`` between statements, a misspelled keyword.
"""

from __future__ import annotations

import re

from lark import Lark, Token
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from ..core.diagnostics import SourceFile, Span, did_you_mean
from ..core.errors import ModelError

KEYWORDS = ("model", "include", "param", "inertia", "state", "keep", "torque", "speed", "angle",
            "initial", "probe", "table", "map", "at")

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_VALUE_START = {"NUMBER", "LPAR", "MINUS", "PLUS"}  # tokens that can only start a value
_KEYWORD_TERMINALS = {k.upper() for k in KEYWORDS} | {"LOCK", "OPEN", "ENGAGE", "DISENGAGE",
                                                     "MASS", "FORCE", "PERIODIC",
                                                     "FREE"}
_TERMINAL_WORDS = {
    "NAME": "a name",
    "NUMBER": "a number",
    "UNIT": "a unit",
    "STRING": "a quoted string",
    "_NL": "the end of the line",
    "$END": "the end of the file",
}


def syntax_error(source: SourceFile, err: UnexpectedInput, parser: Lark) -> ModelError:
    """The located ModelError for a lark parse error."""
    if isinstance(err, UnexpectedCharacters):
        line, col = err.line, err.column
        return ModelError.at(Span(source, line, col, line, col + 1),
                             _unexpected_character(source.line(line), col))
    if isinstance(err, UnexpectedEOF) or (isinstance(err, UnexpectedToken)
                                          and (err.token.type == "$END" or not err.token.line)):
        lines = source.lines or ("",)
        line, col = len(lines), len(lines[-1]) + 1
        tok = Token("$END", "", line=line, column=col)
    else:
        assert isinstance(err, UnexpectedToken)
        tok = err.token
        line, col = tok.line, tok.column
        if tok.type == "_NL":  # a line break token may start with a trailing comment
            col += len(tok.value.split("\n", 1)[0].split("\r", 1)[0])
    width = 1 if tok.type in ("_NL", "$END") else max(1, (tok.end_column or col + 1) - col)
    message = _unexpected_token(source, tok, _accepted(err), parser)
    return ModelError.at(Span(source, line, col, line, col + width), message)


def _accepted(err: UnexpectedInput) -> set[str]:
    """The terminals the parser really accepts at the error. lark's ``expected`` also lists
    the line break that the bracket post-lexer asks every state to accept."""
    interactive = getattr(err, "interactive_parser", None)
    if interactive is not None:
        try:
            return set(interactive.accepts())
        except Exception:  # pragma: no cover - lark internals; fall back to its list
            pass
    return set(getattr(err, "expected", None) or ())


def _unexpected_character(text: str, col: int) -> str:
    ch = text[col - 1] if col - 1 < len(text) else ""
    if ch == '"':
        return "unterminated string: a string must close with '\"' on the same line"
    if ch in "{}[]":
        return f"unexpected '{ch}': group expressions with '(' and ')'"
    if ch.isprintable() and ch:
        return f"unexpected character '{ch}'"
    return f"unexpected character {ch!r}"


def _unexpected_token(source: SourceFile, tok: Token, expected: set[str], parser: Lark) -> str:
    kind = tok.type
    if kind == "UNIT" and _NAME.match(tok):
        kind = "NAME"  # a name where none fits, lexed by lark's fallback lexer as a unit
    text = source.line(tok.line)
    before = text[: tok.column - 1].split()
    first = text.split()[0] if text.split() else ""
    ended = kind in ("_NL", "$END")
    got = _describe(tok, kind)

    hint = _misspelled_keyword(first)
    if hint:
        return f"'{first}' is not a keyword{hint}"
    if not before and not ended and kind not in _KEYWORD_TERMINALS:
        return (f"unexpected {got} at the start of a statement; a statement starts with a "
                f"keyword ({', '.join(KEYWORDS)}) or an element kind, as in "
                f"'shaft NAME a -- b k = …'")
    if tok == "=" and before and before[-1].endswith("="):
        return "'==' is not an operator here; write a single '=' to give a value"
    if tok == ";" and first != "state":
        return ("unexpected ';': statements end at the end of the line "
                "(';' only separates the clauses of a state)")
    if expected in ({"DASHES"}, {"DASHES", "EQUAL"}):  # after 'KIND NAME a': a -- b, or a = x
        joined = " (the two ends of an element are joined with '--')" if tok == "-" else ""
        return f"expected '--' between the two ends of the element, got {got}{joined}"
    if ended:
        return _ended(expected, before, first, parser)
    if kind == "NAME" and expected == {"EQUAL"}:
        return f"expected '=' after '{before[-1] if before else 'the name'}', got {got}"
    if kind == "NAME" and "COMMA" in expected and "EQUAL" not in expected:
        return (f"unexpected {got}; separate attributes with ',' "
                f"(e.g. 'k = 1e4 N*m/rad, c = 2 N*m*s/rad')")
    return f"unexpected {got}; expected {_words(expected, parser)}"


def _ended(expected: set[str], before: list[str], first: str, parser: Lark) -> str:
    """The line ended too early."""
    if expected & _VALUE_START:
        return "expected a value, but the line ended"
    if "NAME" in expected:
        last = before[-1] if before else ""
        if last == "--":
            return "expected a node name after '--', but the line ended"
        if last in ("lock", "open") or (first == "state" and last.endswith(",")):
            return f"expected a coupling name after '{last[-1] if last.endswith(',') else last}'"\
                   ", but the line ended"
        if last.endswith(","):
            return "expected an attribute name after ',', but the line ended"
        return "expected a name, but the line ended"
    return f"the line ended too early; expected {_words(expected, parser)}"


def _misspelled_keyword(first: str) -> str:
    """A did-you-mean hint when the line starts with a near-miss of a keyword."""
    from ..elements import element_kinds  # the kinds a line may also start with

    if not _NAME.match(first) or first in KEYWORDS or first in element_kinds():
        return ""
    return did_you_mean(first, KEYWORDS)


def _describe(tok: Token, kind: str) -> str:
    if kind == "_NL":
        return "the end of the line"
    if kind == "$END":
        return "the end of the file"
    if kind == "NAME":
        return f"keyword '{tok}'" if tok in (*KEYWORDS, "lock", "open", "at") else f"name '{tok}'"
    if kind == "NUMBER":
        return f"number '{tok}'"
    if kind == "STRING":
        return f"string {tok}"
    if kind in _KEYWORD_TERMINALS:
        return f"keyword '{tok}'"
    return f"'{tok}'"


def _words(expected: set[str], parser: Lark) -> str:
    words = set()
    for name in expected:
        if name in _TERMINAL_WORDS:
            words.add(_TERMINAL_WORDS[name])
            continue
        try:
            pattern = parser.get_terminal(name).pattern
        except KeyError:
            continue
        words.add(f"'{pattern.value}'" if pattern.type == "str" else name.lower())
    ordered = sorted(words)
    if not ordered:
        return "something else"
    return ordered[0] if len(ordered) == 1 else ", ".join(ordered[:-1]) + " or " + ordered[-1]
