"""Hardening of the front end: hostile or mutated model text gives located errors, fast.

Each case was found by fuzzing (tests/test_fuzz.py, bench/fuzz_models.py): a traceback, a
hang or a diagnostic that pointed at the wrong place. Every case checks the message and the
``line:col`` of the first diagnostic.
"""

from __future__ import annotations

import pytest

import ptmc

from support import run_ptmc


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


# --- constants: finite, real, within the range of a double, computed with bounded work -----

def test_nan_from_atan2_is_located(write_model):
    err = model_error(write_model, "inertia j J=(min((3g*m^2)*atan2(0,0),(9g*m^2)/2))\n")
    assert_first(err, 1, 27, "'atan2(0,0)' is not a finite number")


def test_complex_table_entry_is_located_at_the_entry(write_model):
    err = model_error(write_model, "table w=[0rad/s,1;9rad/s,(-1)^.5]\n")
    assert_first(err, 1, 26, "'(-1)^.5' is not a real number")


@pytest.mark.parametrize("value, col, fragment", [
    ("1e99999999", 11, "the number '1e99999999' is too large"),
    ("1e-99999999", 11, "the number '1e-99999999' is too small"),
    ("2e308", 11, "the number '2e308' is too large"),
    ("1e-400", 11, "the number '1e-400' is too small"),
    ("10^10^10", 11, "'10^10^10' is too large (about 1e+10000000000"),
    ("1 mm^99999999", 16, "a unit power is at most 12 in magnitude, not 99999999"),
    ("1 g*m^(1e20)", 11, "the unit of '1 g*m^(1e20)' has kg to the power 1e+20"),
    ("2^-2000", 11, "'2^-2000' is too small"),
    ("1e200 * 1e200", 11, "'1e200 * 1e200' is too large"),
    ("(1 m)^(10^30)", 11, "has m to the power 1e+30"),
    ("exp(1000)", 11, "'exp(1000)' is too large"),
    ("sin(exp(exp(10)))", 15, "'exp(exp(10))' is too large"),
    ("0^-1", 11, "'0^-1' is division by zero"),
    ("tan(pi/2)", 11, "'tan(pi/2)' is not a finite number"),
    ("sqrt(-1)", 11, "'sqrt(-1)' is not a real number"),
    ("1" * 5000, 11, "is longer than 100 significant digits (it has 5000)"),
])
def test_out_of_range_constants_are_located(write_model, value, col, fragment):
    err = model_error(write_model, f"param a = {value}\n")
    assert_first(err, 1, col, fragment)


def test_inertia_of_a_huge_power_is_refused_quickly(write_model):
    err = model_error(write_model, "inertia j J=((6^(2^24))/1)*6\n")
    assert_first(err, 1, 15, "'6^(2^24)' is too large (about 1e+13055212")


@pytest.mark.parametrize("value", [
    "0." + "0" * 300 + "25", "1" + "0" * 300, "0" * 5000 + "1", "1.5e300 * 1e8",
    "(1 + 1e-90)^100000", "0.5^1000", "sqrt(2)^1000 / 2^500", "30 deg", "2^0.5",
])
def test_large_but_representable_constants_still_work(write_model, value):
    model = ptmc.load(str(write_model(f"param a = {value}\n")))
    assert model.parameters["a"][0] > 0


def test_exact_values_stay_exact(write_model):
    path = write_model("param a = 1\ninertia x J = 0.25 kg*m^2 * 3^40 * (1/3)^40\n"
                       "inertia y J = 1 kg*m^2\nshaft s x -- y k = 30 deg/rad * 1 N*m/rad\n")
    matrices = ptmc.load(str(path)).matrices()
    assert str(matrices.M[0, 0]) == "1/4" and str(matrices.K[0, 0]) == "pi/6"


def test_exponent_of_an_expression_in_parameters_is_bounded(write_model):
    err = model_error(write_model, "param a = 2\nparam b = (a + 1)^99999999\n")
    assert_first(err, 2, 19, "an exponent of an expression in parameters is at most 64")


def test_exponent_that_overflows_with_a_parameter_value_is_not_finite(write_model):
    err = model_error(write_model, "param a = 1000\nparam b = sin(exp(exp(a)))\n")
    assert_first(err, 2, 11, "the value of 'b' is not a finite number")


def test_unit_powers_are_bounded(write_model):
    err = model_error(write_model, "param a = 1 m^13\n")
    assert_first(err, 1, 15, "a unit power is at most 12 in magnitude, not 13")
    assert ptmc.load(str(write_model("param a = 1 m^12 * 1 s^-12\n"))).parameters["a"][1] \
        == "m^12/s^12"


def test_long_unit_is_bounded(write_model):
    err = model_error(write_model, "param a = 1 " + "*".join(["m"] * 100) + "\n")
    assert_first(err, 1, 13, "has m to the power 65")


@pytest.mark.parametrize("value, fragment", [
    ("10^10^10", "'10^10^10' is too large"),
    ("1e99999999", "the number '1e99999999' is too large"),
    ("1 mm^99999999", "a unit power is at most 12"),
    ("(" * 500 + "1" + ")" * 500, "expression nested too deeply"),
])
def test_override_on_the_command_line_is_a_bounded_usage_error(write_model, value, fragment):
    path = write_model("param a = 1\ninertia x J = a * 1 kg*m^2\n")
    result = run_ptmc("check", path, "-p", f"a={value}")
    assert result.returncode == 2, result.stderr
    assert f"ptmc: error: -p a={value}: " in result.stderr and fragment in result.stderr


@pytest.mark.parametrize("value", ["1e99999999", "10^10^10", 10**400, None, float("inf")])
def test_override_through_the_api_is_a_usage_error(write_model, value):
    path = write_model("param a = 1\ninertia x J = a * 1 kg*m^2\n")
    with pytest.raises(ptmc.UsageError, match="-p a="):
        ptmc.load(str(path), params={"a": value})


# --- nesting and size: a located error at a documented limit, never a RecursionError ------

def test_deep_parentheses_are_refused_at_the_nesting_limit(write_model):
    err = model_error(write_model, "param a = " + "(" * 500 + "1" + ")" * 500 + "\n")
    assert_first(err, 1, 111, "expression nested too deeply: more than 100 levels")


def test_nesting_up_to_the_limit_works(write_model):
    path = write_model("param k = 2\nparam a = " + "abs(" * 99 + "k" + ")" * 99 + "\n")
    assert ptmc.load(str(path)).parameters["a"][0] == 2


def test_chain_of_powers_is_refused_at_the_power_limit(write_model):
    err = model_error(write_model, "param a = " + "^".join(["1"] * 500) + "\n")
    assert_first(err, 1, 75, "powers nested too deeply: more than 32 '^'")


def test_run_of_signs_is_refused_at_the_nesting_limit(write_model):
    err = model_error(write_model, "param a = " + "-" * 500 + "1\n")
    assert_first(err, 1, 111, "expression nested too deeply")


def test_long_chains_of_operators_work(write_model):
    path = write_model("param k = 1\n"
                       "param a = " + "+".join(["1"] * 500) + "\n"
                       "param b = " + " + ".join(["k"] * 200) + "\n"
                       "param c = " + " * ".join(["k"] * 1000) + " / k - k\n")
    parameters = ptmc.load(str(path)).parameters
    assert (parameters["a"][0], parameters["b"][0], parameters["c"][0]) == (500, 200, 0)


def test_expression_size_is_limited(write_model):
    err = model_error(write_model, "param k = 1\nparam a = " + "+".join(["k"] * 6000) + "\n")
    assert_first(err, 2, 11, "expression too long: more than 10000 numbers, names and operators")


def test_table_with_ten_thousand_rows_works(write_model):
    rows = ";\n".join(f"{i} s, {i % 7} N*m" for i in range(10_000))
    path = write_model(f"table load = [{rows}]\n")
    table = ptmc.load(str(path)).system.tables[0]
    assert len(table.x) == 10_000 and table.y[9_999] == 9_999 % 7
