"""Hardening of the front end: hostile or mutated model text gives located errors, fast.

Each case was found by fuzzing (tests/test_fuzz.py, bench/fuzz_models.py): a traceback, a
hang or a diagnostic that pointed at the wrong place. Every case checks the message and the
``line:col`` of the first diagnostic.
"""

from __future__ import annotations

import pytest

import ptmc


def model_error(write_model, text: str, name: str = "model.ptm") -> ptmc.ModelError:
    path = write_model(text, name=name)
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(path))
    return info.value


def assert_first(err: ptmc.ModelError, line: int, col: int, fragment: str) -> None:
    first = err.diagnostics[0]
    assert first.span is not None, err.render()
    assert (first.span.line, first.span.col) == (line, col), err.render()
    assert fragment in first.message, err.render()


# --- line table: only '\n' ends a line, as for lark -----------------------------------------

def test_form_feed_in_a_comment_does_not_shift_the_quoted_line(write_model):
    err = model_error(write_model, "# a\x0c comment\nparam a = 1 +\n")
    assert_first(err, 2, 14, "expected a value, but the line ended")
    assert err.render().splitlines()[1] == "    param a = 1 +"


@pytest.mark.parametrize("separator", ["\u2028", "\u2029", "\x85", "\x0b"])
def test_line_separator_in_a_doc_string_does_not_shift_the_quoted_line(write_model, separator):
    err = model_error(write_model, f'param a = 1 "one{separator}two"\nparam b = 2 $\n')
    assert_first(err, 2, 13, "unexpected character '$'")
    lines = err.render().split("\n")
    assert lines[1] == "    param b = 2 $"
    assert lines[2] == "                ^"


def test_crlf_line_endings_quote_the_line_without_the_carriage_return(write_model):
    path = write_model("")
    path.write_bytes(b"param a = 1\r\nparam b = 2 $\r\n")
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(path))
    assert_first(info.value, 2, 13, "unexpected character '$'")
    assert info.value.render().split("\n")[1] == "    param b = 2 $"


def test_quoted_line_shows_a_separator_inside_it_as_a_space(write_model):
    err = model_error(write_model, 'param a = 1 "x\u2028y" $\n')
    assert_first(err, 1, 19, "unexpected character '$'")
    assert err.render().split("\n")[1] == '    param a = 1 "x y" $'
