"""A Pygments lexer for the .ptm language (``pygmentize -l ptm model.ptm``, or
``PtmLexer`` in Sphinx and MkDocs), registered as the ``pygments.lexers`` entry point
``ptm``. It needs Pygments (the ``docs`` extra); nothing else in ptmc imports this module.

It follows dsl/grammar.lark: statement keywords and element kinds where a statement
starts, a unit right after a number (``0.25 kg*m^2``, ``0.1 N*m/(rev/min)``), ``NAME.w``
style members, strings (documentation), ``#`` comments and ``\\`` line continuations.
editors/ptm.tmLanguage.json is the same for TextMate-grammar editors (VS Code and others).
"""

from __future__ import annotations

from pygments.lexer import RegexLexer, bygroups, words
from pygments.token import (
    Comment,
    Keyword,
    Name,
    Number,
    Operator,
    Punctuation,
    String,
    Text,
    Whitespace,
)

__all__ = ["PtmLexer"]

STATEMENTS = ("model", "include", "param", "inertia", "state", "keep", "free", "torque",
              "speed", "angle", "initial", "probe", "table", "map", "at", "input", "mass", "force")
# An element kind is any other word that starts a statement and is followed by its name
# (``shaft clutch …``), as in dsl/grammar.lark: the grammar and this lexer list no kinds,
# so a new element kind needs neither.
ELEMENT_KIND = r"(?m)^([ \t]*)([A-Za-z_][A-Za-z0-9_]*)(?=[ \t]+[A-Za-z_])"
CLAUSES = ("lock", "open", "engage", "disengage")
FUNCTIONS = ("sqrt", "exp", "sin", "cos", "tan", "atan2", "abs", "min", "max", "sign", "mod",
             "step", "ramp", "pulse", "sine", "csv")
CONSTANTS = ("ground", "pi", "t", "phase")
MEMBERS = ("phi_rel", "w_rel", "phi", "w", "tau", "engaged")

NUMBER = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_UNIT_NAME = r"[A-Za-z_][A-Za-z0-9_]*(?:\^-?\d+)?"
UNIT = (_UNIT_NAME + r"(?:[*/](?:" + _UNIT_NAME + r"|\([^()\s]*\)(?:\^-?\d+)?))*")


class PtmLexer(RegexLexer):
    """Lexer for ptmc's .ptm powertrain models."""

    name = "ptm"
    aliases = ["ptm", "ptmc"]
    filenames = ["*.ptm"]
    mimetypes = ["text/x-ptm"]
    url = "https://example.invalid/ptmc"  # no public home yet

    tokens = {
        "root": [
            (r"[ \t]+", Whitespace),
            (r"\r?\n", Whitespace),
            (r"#.*?$", Comment.Single),
            (r"\\[ \t]*\r?\n", Text),  # line continuation
            (r'"(?:[^"\\\n]|\\.)*"', String.Doc),
            # a statement keyword or an element kind where a statement starts
            (words(STATEMENTS, prefix=r"(?m)^([ \t]*)", suffix=r"\b"),
             bygroups(Whitespace, Keyword.Declaration)),
            (ELEMENT_KIND, bygroups(Whitespace, Keyword.Type)),
            (words(CLAUSES + ("state",), suffix=r"\b"), Keyword),
            (r"(" + NUMBER + r")([ \t]*)(" + UNIT + r")",
             bygroups(Number.Float, Whitespace, Name.Constant)),
            (NUMBER, Number.Float),
            (r"([A-Za-z_][A-Za-z0-9_]*)(\.)(" + "|".join(MEMBERS) + r")\b",
             bygroups(Name.Variable, Punctuation, Name.Attribute)),
            (words(FUNCTIONS, suffix=r"(?=[ \t]*\()"), Name.Builtin),
            (words(CONSTANTS, suffix=r"\b"), Name.Builtin.Pseudo),
            (r"([A-Za-z_][A-Za-z0-9_]*)([ \t]*)(=)(?!=)",
             bygroups(Name.Attribute, Whitespace, Operator)),
            (r"[A-Za-z_][A-Za-z0-9_]*", Name),
            (r"--", Operator),
            (r"[=+\-*/^]", Operator),
            (r"[(),;:\[\].]", Punctuation),
        ],
    }
