"""Editor support: the Pygments lexer (ptmc/highlight.py) and the TextMate grammar
(editors/ptm.tmLanguage.json) cover every bundled model, every model in the tests and every
```ptm block of the docs with no error token, and know the language's words."""

from __future__ import annotations

import json
import re

import pytest

from ptmc.dsl.expressions import FUNCTIONS, TIME_HELPERS
from ptmc.dsl.syntax_errors import KEYWORDS
from ptmc.elements import element_kinds

from support import REPO, STDLIB

pygments = pytest.importorskip("pygments")
from pygments.token import Error, Keyword, Name, Number  # noqa: E402

from ptmc import highlight  # noqa: E402

GRAMMAR = REPO / "editors" / "ptm.tmLanguage.json"
BUNDLED = sorted(STDLIB.glob("*.ptm"))
MODELS = sorted({*BUNDLED, *(REPO / "tests").rglob("*.ptm")})
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def _doc_blocks() -> list[tuple[str, str]]:
    blocks = []
    for path in DOCS:
        for k, match in enumerate(re.finditer(r"```ptm\n(.*?)```", path.read_text(), re.S)):
            blocks.append((f"{path.name}#{k}", match.group(1)))
    return blocks


SOURCES = [(str(p.relative_to(REPO)), p.read_text()) for p in MODELS] + _doc_blocks()


def test_there_is_something_to_lex():
    assert len(BUNDLED) >= 7 and len(_doc_blocks()) >= 3


@pytest.mark.parametrize(("name", "text"), SOURCES, ids=[n for n, _ in SOURCES])
def test_the_lexer_finds_no_error_token(name, text):
    tokens = list(highlight.PtmLexer().get_tokens(text))
    errors = [value for kind, value in tokens if kind in Error]
    assert errors == [], f"{name}: {errors[:5]}"
    assert "".join(v for _, v in tokens).strip("\n") == text.strip("\n")


def test_the_lexer_knows_the_language():
    """Every registered element kind (the lexer lists none) starts a declaration as a type;
    the statement keywords stay keywords."""
    for kind in element_kinds():
        tokens = [t for t in highlight.PtmLexer().get_tokens(f"{kind} e a -- b\n")
                  if t[1].strip()]
        expected = Keyword.Declaration if kind in highlight.STATEMENTS else Keyword.Type
        assert tokens[0] == (expected, kind)
    assert set(highlight.STATEMENTS) >= set(KEYWORDS)
    assert set(highlight.FUNCTIONS) >= set(FUNCTIONS) | set(TIME_HELPERS) | {"csv"}


def test_tokens_of_a_line():
    line = "shaft clutch engine -- gearbox k = 1.5 N*m/(rev/min), J = J1 \"doc\"  # note\n"
    tokens = [(k, v) for k, v in highlight.PtmLexer().get_tokens(line) if v.strip()]
    assert tokens[0] == (Keyword.Type, "shaft")
    assert (Number.Float, "1.5") in tokens and (Name.Constant, "N*m/(rev/min)") in tokens
    assert (Name.Attribute, "k") in tokens
    member = [(k, v) for k, v in highlight.PtmLexer().get_tokens("probe d = a.w_rel\n")]
    assert (Name.Attribute, "w_rel") in member and member[0] == (Keyword.Declaration, "probe")


def test_pygments_finds_the_lexer_by_its_alias_when_installed():
    from pygments.lexers import get_lexer_by_name
    from pygments.util import ClassNotFound
    try:
        lexer = get_lexer_by_name("ptm")
    except ClassNotFound:
        pytest.skip("ptmc installed without its pygments entry point (reinstall)")
    assert type(lexer).__name__ == "PtmLexer"


# --- the TextMate grammar ------------------------------------------------------------

def _textmate() -> tuple[dict, list[re.Pattern]]:
    grammar = json.loads(GRAMMAR.read_text())
    order = [p["include"].lstrip("#") for p in grammar["patterns"]]
    return grammar, [re.compile(grammar["repository"][k]["match"], re.M) for k in order]


def test_the_textmate_grammar_is_complete_and_compiles():
    grammar, patterns = _textmate()
    assert grammar["scopeName"] == "source.ptm" and grammar["fileTypes"] == ["ptm"]
    assert set(grammar["repository"]) == {p["include"].lstrip("#")
                                          for p in grammar["patterns"]}
    for rule in grammar["repository"].values():
        assert "name" in rule or "captures" in rule
    kind = re.compile(grammar["repository"]["kind"]["match"])
    assert all(kind.match(f"{k} e a -- b") for k in element_kinds())
    assert len(patterns) == len(grammar["patterns"])


@pytest.mark.parametrize(("name", "text"), SOURCES, ids=[n for n, _ in SOURCES])
def test_the_textmate_grammar_scopes_every_character(name, text):
    """Scanned as an editor does (at each place the first rule that matches, else one
    character on), every character but white space falls inside a scoped match."""
    _, patterns = _textmate()
    pos, unscoped = 0, []
    while pos < len(text):
        match = next((m for p in patterns if (m := p.match(text, pos)) and m.end() > pos),
                     None)
        if match is None:
            if not text[pos].isspace():
                unscoped.append((text.count("\n", 0, pos) + 1, text[pos]))
            pos += 1
        else:
            pos = match.end()
    assert unscoped == [], f"{name}: {unscoped[:5]}"
