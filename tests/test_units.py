"""Units: SI conversion, dimensions, printing, and their use in models."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
import sympy as sp

import ptmc
from ptmc.core.diagnostics import SourceFile, Span
from ptmc.core.errors import ModelError
from ptmc.core.units import INERTIA, TORSIONAL_DAMPING, TORSIONAL_STIFFNESS, UNITS, Dim, parse_unit

SPAN = Span(SourceFile("<test>", "x"), 1, 1, 1, 2)


@pytest.mark.parametrize(("text", "factor", "si"), [
    ("kg*m^2", 1, "kg*m^2"),
    ("N*m/rad", 1, "N*m/rad"),
    ("N*m/deg", 180 / math.pi, "N*m/rad"),
    ("N*m*s/rad", 1, "N*m*s/rad"),
    ("N*m/(rev/min)", 60 / (2 * math.pi), "N*m*s/rad"),
    ("rpm", 2 * math.pi / 60, "rad/s"),
    ("rad/s", 1, "rad/s"),
    ("deg", math.pi / 180, "rad"),
    ("mm", 1e-3, "m"),
    ("um", 1e-6, "m"),
    ("N/m", 1, "N/m"),
    ("N*s/m", 1, "N*s/m"),
    ("N", 1, "N"),
    ("kg", 1, "kg"),
    ("s", 1, "s"),
    ("ms", 1e-3, "s"),
    ("Hz", 1, "1/s"),
    ("km/h", 1 / 3.6, "m/s"),
    ("m/s^2", 1, "m/s^2"),
    ("g*cm^2", 1e-7, "kg*m^2"),
])
def test_unit_factors_and_si_names(text, factor, si):
    unit = parse_unit(text, SPAN)
    assert float(unit.factor) == pytest.approx(factor, rel=1e-15)
    assert unit.dim.si_unit() == si


def test_factors_are_exact():
    assert parse_unit("deg", SPAN).factor == sp.pi / 180
    assert parse_unit("rpm", SPAN).factor == sp.pi / 30
    assert parse_unit("mm", SPAN).factor == sp.Rational(1, 1000)


def test_radian_is_dimensionless_for_checking():
    assert TORSIONAL_STIFFNESS.compatible(parse_unit("N*m", SPAN).dim)
    assert not TORSIONAL_STIFFNESS.compatible(INERTIA)
    assert not TORSIONAL_DAMPING.compatible(TORSIONAL_STIFFNESS)
    assert (parse_unit("N/m", SPAN).dim * parse_unit("m^2", SPAN).dim).compatible(
        TORSIONAL_STIFFNESS)


def test_dim_arithmetic():
    assert Dim(M=1) * Dim(L=2) == INERTIA
    assert (INERTIA ** 2) ** Fraction(1, 2) == INERTIA
    assert Dim().si_unit() == "1"


@pytest.mark.parametrize(("text", "offset", "fragment"), [
    ("N*m/foo", 4, "unknown unit 'foo'"),
    ("Nm", 0, "write 'N*m'"),
    ("N*m/(rad", 4, "unclosed '('"),
    ("m^x", 1, "integer"),
    ("kgg", 0, "did you mean 'kg'"),
])
def test_unit_errors_are_located_inside_the_unit(text, offset, fragment):
    span = Span(SourceFile("<test>", "1 " + text), 1, 3, 1, 3 + len(text))
    with pytest.raises(ModelError) as err:
        parse_unit(text, span)
    d = err.value.first
    assert fragment in d.message
    assert d.span.col == 3 + offset


def test_every_unit_of_the_design_is_known():
    for name in ("kg", "m", "N", "rad", "deg", "rev", "min", "rpm", "s", "mm", "Hz"):
        assert name in UNITS


def test_model_values_are_converted_to_si(write_model):
    text = ("param a = 3000 rpm\nparam b = 45 deg\nparam c = 2 N*m/deg\n"
            "param d = 5 mm\nparam e = sqrt(4 kg*m^2 * 9 N*m/rad)\nparam f = 2 * a\n")
    p = ptmc.load(str(write_model(text))).parameters
    assert p["a"] == (pytest.approx(100 * math.pi, rel=1e-15), "rad/s")
    assert p["b"] == (pytest.approx(math.pi / 4, rel=1e-15), "rad")
    assert p["c"] == (pytest.approx(360 / math.pi, rel=1e-15), "N*m/rad")
    assert p["d"] == (pytest.approx(0.005, rel=1e-15), "m")
    assert p["e"][0] == pytest.approx(6.0, rel=1e-15)
    assert p["f"][0] == pytest.approx(200 * math.pi, rel=1e-15)


def test_override_with_unit_and_dependent_parameters(write_model):
    path = write_model("param k = 100 N*m/rad\nparam k2 = 2*k\n")
    p = ptmc.load(str(path), {"k": "1 N*m/deg"}).parameters
    assert p["k"][0] == pytest.approx(180 / math.pi, rel=1e-15)
    assert p["k2"][0] == pytest.approx(360 / math.pi, rel=1e-15)
    assert ptmc.load(str(path), {"k": 50}).parameters["k2"][0] == 100.0
    with pytest.raises(ptmc.UsageError, match="kg"):
        ptmc.load(str(path), {"k": "3 kg"})
