"""Hardening of the front end: hostile or mutated model text gives located errors, fast.

Each case was found by fuzzing (tests/test_fuzz.py, bench/fuzz_models.py): a traceback, a
hang or a diagnostic that pointed at the wrong place. Every case checks the message and the
``line:col`` of the first diagnostic.
"""

from __future__ import annotations

import os
import re
import shutil
import time

import fuzzing
import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

needs_cc = pytest.mark.skipif(shutil.which(compiler_command()[0]) is None,
                              reason="no C compiler (set CC)")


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
    with pytest.raises(ptmc.UsageError, match=re.escape("params['a']")):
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


# --- files: only regular files, of bounded size, that are model (or CSV) text ----------------

def _fuzz_run(text: str, timeout: float = 10.0):
    """Compile ``text`` in a worker process of the fuzzer, next to its prepared files (a FIFO,
    a directory, binary data, …), under a time limit: a hang fails instead of blocking."""
    (outcome,) = fuzzing.run_cases([("case", text)], workers=1, timeout=timeout)
    return outcome


@pytest.mark.parametrize("line, fragment", [
    ('include "fifo.ptm"', "case.ptm:1:9: error: cannot include 'fifo.ptm': not a regular file"),
    ('table q = csv("fifo.csv")', "case.ptm:1:15: error: cannot read table file 'fifo.csv': "
                                  "not a regular file"),
    ('include "/dev/zero"', "case.ptm:1:9: error: cannot include '/dev/zero': not a regular "
                            "file"),
    ('table q = csv("/dev/zero")', "case.ptm:1:15: error: cannot read table file '/dev/zero': "
                                   "not a regular file"),
])
def test_fifo_and_device_are_refused_without_blocking(line, fragment):
    outcome = _fuzz_run(line + "\n")
    assert outcome.kind == fuzzing.LOCATED and fragment in outcome.detail, fuzzing.describe(outcome)
    assert outcome.seconds < 1.0


def test_include_of_the_process_environment_shows_none_of_it(write_model, tmp_path):
    err = model_error(write_model, 'include "/proc/self/environ"\n')
    assert_first(err, 1, 9, "cannot include '/proc/self/environ': not a ptm model file "
                            "(an included file's name ends in .ptm)")
    (tmp_path / "environ.ptm").symlink_to("/proc/self/environ")
    err = model_error(write_model, 'include "environ.ptm"\n')
    assert_first(err, 1, 9, "cannot include 'environ.ptm': not a regular file")
    assert "PATH=" not in err.render() and len(err.render().splitlines()) == 3


@pytest.mark.parametrize("data, fragment", [
    (bytes(range(256)), "not a ptm model file (not UTF-8 text)"),
    (b"param a = 1\x00\n", "not a ptm model file (it holds NUL bytes)"),
    (b"param a = 1 \x1b[31m\n", "not a ptm model file (it holds control characters)"),
], ids=["binary", "nul", "escape"])
def test_included_file_that_is_no_model_text_is_not_quoted(write_model, tmp_path, data,
                                                           fragment):
    (tmp_path / "other.ptm").write_bytes(data)
    err = model_error(write_model, 'param x = 1\ninclude "other.ptm"\n')
    assert_first(err, 2, 9, f"cannot include 'other.ptm': {fragment}")
    assert len(err.render().splitlines()) == 3  # the include line and its caret, no more


def test_included_file_must_end_in_ptm(write_model, tmp_path):
    (tmp_path / "other.txt").write_text("param y = 1\n")
    err = model_error(write_model, 'include "other.txt"\n')
    assert_first(err, 1, 9, "cannot include 'other.txt': not a ptm model file (an included "
                            "file's name ends in .ptm)")


def test_included_file_size_is_capped(write_model, tmp_path):
    with open(tmp_path / "big.ptm", "wb") as f:
        f.truncate(16 * 2**20 + 1)  # sparse: no disk space used
    err = model_error(write_model, 'include "big.ptm"\n')
    assert_first(err, 1, 9, "cannot include 'big.ptm': larger than 16 MiB")


@pytest.mark.parametrize("reference", ["stdlib:../stdlib_models/modelica_first",
                                       "stdlib:../dsl/grammar.lark", "stdlib:sub/x.ptm",
                                       "stdlib:..", "stdlib:/etc/hostname"])
def test_stdlib_include_cannot_leave_the_bundled_library(write_model, reference):
    err = model_error(write_model, f'include "{reference}"\n')
    assert_first(err, 1, 9, f"cannot include '{reference}': no such model in the bundled "
                            "library (available: ")


def test_includes_nest_at_most_32_deep(write_model, tmp_path):
    for i in range(1000):
        (tmp_path / f"d{i}.ptm").write_text(f'include "d{i + 1}.ptm"\n')
    err = model_error(write_model, 'include "d0.ptm"\n')
    assert_first(err, 1, 9, "includes nested too deeply: more than 32 files")
    assert err.diagnostics[0].span.source.name.endswith("d31.ptm")


def test_includes_32_deep_work(write_model, tmp_path):
    for i in range(31):
        (tmp_path / f"d{i}.ptm").write_text(f'include "d{i + 1}.ptm"\n')
    (tmp_path / "d31.ptm").write_text("param deepest = 1\n")
    assert "deepest" in ptmc.load(str(write_model('include "d0.ptm"\n'))).parameters


@pytest.mark.parametrize("setup, fragment", [
    ("fifo", "cannot read model '{path}': not a regular file"),
    ("device", "cannot read model '/dev/zero': not a regular file"),
    ("binary", "cannot read model '{path}': not a ptm model file (not UTF-8 text)"),
    ("environ", "cannot read model '{path}': not a regular file"),
])
def test_main_model_file_gets_the_same_checks(tmp_path, setup, fragment):
    path = tmp_path / "main.ptm"
    if setup == "fifo":
        os.mkfifo(path)
    elif setup == "device":
        path = "/dev/zero"
    elif setup == "binary":
        path.write_bytes(bytes(range(256)))
    else:
        path.symlink_to("/proc/self/environ")
    result = run_ptmc("check", path)
    assert result.returncode == 2, result.stderr
    assert f"ptmc: error: {fragment.format(path=path)}" in result.stderr
    assert "PATH=" not in result.stderr


# --- CSV tables ------------------------------------------------------------------------------

def test_csv_table_and_map_are_read(write_model, tmp_path):
    (tmp_path / "load.csv").write_text("# time, torque\ntime,torque\n0, 0\n0.5, 10\n1, 12\n")
    (tmp_path / "eng.csv").write_text("_, 0, 1\n1000, -10, 110\n6000, -25, 150\n")
    path = write_model('table load = csv("load.csv", "s", "N*m")\n'
                       'map eng = csv("eng.csv", "rpm", "1", "N*m")\n')
    load, eng = ptmc.load(str(path)).system.tables
    assert load.x == (0, 0.5, 1) and load.y == (0, 10, 12)
    assert eng.y == (0, 1) and eng.z == ((-10, 110), (-25, 150))


@pytest.mark.parametrize("data, fragment", [
    (b"0, 1\n1, \x002\n", "cannot read table file 't.csv': not a CSV text file (it holds NUL "
                          "bytes)"),
    (bytes(range(256)), "cannot read table file 't.csv': not a CSV text file (not UTF-8 text)"),
    (b"0, 1\n1, inf\n", "t.csv: line 2: 'inf' is not a finite number"),
    (b"0, 1\n1, 1e308\n", "t.csv: line 2: '1e308' is not a finite number (in SI units)"),
    (b"0, 1\n1, " + b"1" * 200_000 + b"\n", "t.csv: line 2: field larger than field limit"),
    (b"0, 1\n1, abc" + b"x" * 1000 + b"\n", "t.csv: line 2: 'abcxxxxxxxxxxxxxxxxx…' is not a "
                                            "number"),
], ids=["nul", "binary", "inf", "overflow", "huge-field", "not-a-number"])
def test_csv_problems_are_located_at_the_file_name(write_model, tmp_path, data, fragment):
    (tmp_path / "t.csv").write_bytes(data)
    err = model_error(write_model, 'param a = 1\ntable q = csv("t.csv", "s", "kN")\n')
    assert_first(err, 2, 15, fragment)


def test_csv_of_a_bundled_model_stays_in_the_library(write_model):
    from ptmc.core.diagnostics import SourceFile, Span
    from ptmc.dsl import ast
    from ptmc.dsl.tables import _read_csv

    source = SourceFile("stdlib:x.ptm", 'table q = csv("../dsl/grammar.lark")\n')
    span = Span(source, 1, 15, 1, 36)
    decl = ast.TableDecl(ast.Ident("table", span), ast.Ident("q", span), None, None, None, span)
    with pytest.raises(ptmc.ModelError, match="no such file in the bundled library"):
        _read_csv(decl, "../dsl/grammar.lark", span)


# --- the zero test of constraint elimination: relative to the terms that formed a coefficient

GEAR_PAIR = """\
inertia c J = 1 kg*m^2
inertia b J = 1 kg*m^2
inertia a
gear g a -- b ratio = {ratio}
shaft s b -- c k = 100 N*m/rad
initial c w = 1 rad/s
"""


@pytest.mark.parametrize("ratio", ["1e12", "1e15", "1e-9"])
def test_huge_gear_ratio_is_no_loop(write_model, ratio):
    path = write_model(f"inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
                       f"gear g a -- b ratio = {ratio}\n")
    assert ptmc.load(str(path)).reduced().coordinates == ("a",)


@pytest.mark.parametrize("backend", ["python", pytest.param("c", marks=needs_cc)])
def test_huge_gear_ratio_simulates(write_model, backend):
    model = ptmc.load(str(write_model(GEAR_PAIR.format(ratio="1e12"))))
    assert model.reduced().coordinates == ("c", "b")  # the massless end 'a' is eliminated
    results = model.simulate(0.1, backend=backend)
    assert results.columns["a.w"][-1] == pytest.approx(1e12 * results.columns["b.w"][-1])


def test_numeric_elimination_keeps_the_small_coefficient():
    from ptmc.runtime.constraints import eliminate

    G = np.array([[[1.0, -1e12, 0.0]]])
    elimination = eliminate(G, priority=[0, 1, 2])  # eliminate column 0 first
    assert list(elimination.survivors) == [1, 2]
    assert elimination.T[0, 0, 0] == 1e12


def test_loop_of_huge_ratios_is_consistent_or_a_jam(write_model):
    loop = ("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ninertia c J = 1 kg*m^2\n"
            "gear g1 a -- b ratio = 1e6\ngear g2 b -- c ratio = 1e6\n"
            "gear g3 a -- c ratio = {}\n")
    assert ptmc.load(str(write_model(loop.format("1e12")))).reduced().coordinates == ("a",)
    err = model_error(write_model, loop.format("1.1e12"))
    assert_first(err, 6, 1, "(conflicting ratios around a loop)")


def test_loop_consistent_up_to_rounding_is_redundant(write_model):
    path = write_model("param r1 = 0.1\nparam r2 = 3\nparam r3 = 0.3\n"
                       "inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ninertia c J = 1 kg*m^2\n"
                       "gear g1 a -- b ratio = r1\ngear g2 b -- c ratio = r2\n"
                       "gear g3 a -- c ratio = r3\n")
    assert len(ptmc.load(str(path)).reduced().coordinates) == 1


def test_unknown_long_name_is_reported_quickly(write_model):
    long = "x" * 3000
    start = time.perf_counter()
    err = model_error(write_model, f"param {long}y = 1\nparam b = {long}\n")
    assert time.perf_counter() - start < 2.0  # the edit distance to a long name is skipped
    assert_first(err, 2, 11, f"unknown name '{long}'")
    assert "did you mean" not in err.diagnostics[0].message


def test_a_long_doc_string_costs_about_its_own_size(write_model):
    """A 2 MB doc string is lexed without per-character regex state (the unrolled STRING
    terminal): the parse allocates a small multiple of the text, not hundreds of bytes per
    character, and the doc arrives whole."""
    import tracemalloc

    from ptmc.dsl.includes import load_program

    doc = "x" * 2_000_000
    path = write_model(f'model d\ninertia a J = 1 kg*m^2 "{doc}"\n'
                       'spring s a -- ground k = 1 N*m/rad\n')
    load_program(str(path))  # the parser itself, once
    tracemalloc.start()
    try:
        program = load_program(str(path))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 25 * len(doc)  # the old terminal kept ~150 bytes per character
    node = next(s for s in program.statements if getattr(s, "doc", None))
    assert len(node.doc) >= len(doc)
