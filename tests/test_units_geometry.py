"""Units engineers use (GPa, kN*m, imperial, r/min), shafts from geometry, gears from tooth
counts or radii, named ports, NAME.phi_rel / NAME.w_rel, the periodic pulse, and -o to the
null device or standard output: each against its closed form."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import ptmc
from ptmc.core.diagnostics import SourceFile, Span
from ptmc.core.errors import ModelError
from ptmc.core.units import parse_unit

from support import run_ptmc

SPAN = Span(SourceFile("<test>", "x"), 1, 1, 1, 2)
INCH, POUND, G0 = 0.0254, 0.45359237, 9.80665
LBF = POUND * G0


@pytest.mark.parametrize(("text", "factor", "si"), [
    ("GPa", 1e9, "Pa"),
    ("MPa", 1e6, "Pa"),
    ("kN*m", 1e3, "N*m"),
    ("in", INCH, "m"),
    ("ft", 12 * INCH, "m"),
    ("lb", POUND, "kg"),
    ("lbf", LBF, "N"),
    ("lbf*ft", LBF * 12 * INCH, "N*m"),
    ("lbf*in*s^2", LBF * INCH, "kg*m^2"),
    ("hp", 550 * LBF * 12 * INCH, "N*m/s"),
    ("psi", LBF / INCH**2, "Pa"),
    ("r/min", 2 * math.pi / 60, "rad/s"),
    ("r/s", 2 * math.pi, "rad/s"),
    ("N*m/(r/min)", 60 / (2 * math.pi), "N*m*s/rad"),
])
def test_engineering_and_imperial_units(text, factor, si):
    unit = parse_unit(text, SPAN)
    assert float(unit.factor) == pytest.approx(factor, rel=1e-15)
    assert unit.dim.si_unit() == si


def test_horsepower_and_pound_force_foot_values():
    # the mechanical horsepower is 745.69987158227022 W, 1 lbf*ft is 1.3558179483314004 N*m
    assert float(parse_unit("hp", SPAN).factor) == pytest.approx(745.69987158227022, rel=1e-15)
    assert float(parse_unit("lbf*ft", SPAN).factor) == pytest.approx(1.3558179483314004,
                                                                    rel=1e-15)


def _unit_error(text: str) -> str:
    with pytest.raises(ModelError) as info:
        parse_unit(text, SPAN)
    return str(info.value)


@pytest.mark.parametrize("text", ["TPa", "GN", "mN", "Tm", "mpa", "kKg", "GW"])
def test_no_suggestion_changes_the_magnitude(text):
    message = _unit_error(text)
    assert "did you mean" not in message, message


@pytest.mark.parametrize(("text", "suggestion"), [
    ("Gpa", "'GPa'"), ("GPA", "'GPa'"), ("Mpa", "'MPa'"), ("KN", "'kN'"),
    ("kNm", "'kN*m'"), ("lbs", "'lb'"), ("inch", "'in'"), ("psii", "'psi'"),
])
def test_suggestions_keep_the_magnitude(text, suggestion):
    assert suggestion in _unit_error(text)


def test_a_prefix_that_ptmc_does_not_list_is_named():
    assert "no 'N' with the prefix 'm'" in _unit_error("mN")


def test_a_lone_r_is_no_unit():
    assert "only in 'r/min'" in _unit_error("r")


def test_derived_parameter_shows_as_the_quantity_it_is(write_model):
    model = ptmc.load(str(write_model(
        "param G = 80 GPa\nparam D = 40 mm\nparam L = 0.5 m\n"
        "param k = G*pi*D^4/(32*L)\ninertia a J = 1 kg*m^2\nshaft s a -- ground k = k\n")))
    units = {name: unit for name, (_, unit) in model.parameters.items()}
    assert units == {"G": "Pa", "D": "m", "L": "m", "k": "N*m/rad"}
    assert model.parameters["k"][0] == pytest.approx(80e9 * math.pi * 0.04**4 / 16)


# --- shafts from geometry ------------------------------------------------------------------

G, D, DI, L, RHO = 79.3e9, 0.05, 0.03, 0.8, 7850.0
K_GEO = G * math.pi * (D**4 - DI**4) / (32 * L)
J_GEO = RHO * math.pi * (D**4 - DI**4) * L / 32

SHAFT = """\
inertia a J = 2 kg*m^2
inertia b J = 3 kg*m^2
shaft s a -- b G = 79.3 GPa, D = 50 mm, Di = 30 mm, L = 800 mm, rho = 7850 kg/m^3{extra}
"""


def test_shaft_stiffness_and_lumped_inertia_from_geometry(write_model):
    M, _, K = ptmc.load(str(write_model(SHAFT.format(extra="")))).numeric_matrices()
    np.testing.assert_allclose(K, K_GEO * np.array([[1, -1], [-1, 1]]), rtol=1e-13)
    np.testing.assert_allclose(M, np.diag([2 + J_GEO / 2, 3 + J_GEO / 2]), rtol=1e-13)


def test_shaft_consistent_mass(write_model):
    model = ptmc.load(str(write_model(SHAFT.format(extra=", mass = consistent"))))
    M, _, K = model.numeric_matrices()
    expected = np.diag([2.0, 3.0]) + J_GEO / 6 * np.array([[2, 1], [1, 2]])
    np.testing.assert_allclose(M, expected, rtol=1e-13)
    np.testing.assert_allclose(K, K_GEO * np.array([[1, -1], [-1, 1]]), rtol=1e-13)


def test_solid_shaft_to_ground_frequency(write_model):
    # a solid steel shaft holding a disc: f = sqrt(k/(J + J_shaft/3))/(2 pi) with the
    # consistent mass, sqrt(k/(J + J_shaft/2))/(2 pi) lumped
    text = ("inertia disc J = 0.5 kg*m^2\nshaft s disc -- ground G = 80 GPa, D = 1.5 in, "
            "L = 2 ft, rho = 7850 kg/m^3{extra}\n")
    k = 80e9 * math.pi * (1.5 * INCH) ** 4 / (32 * 24 * INCH)
    j = 7850 * math.pi * (1.5 * INCH) ** 4 * 24 * INCH / 32
    for extra, share in (("", 1 / 2), (", mass = lumped", 1 / 2), (", mass = consistent", 1 / 3)):
        model = ptmc.load(str(write_model(text.format(extra=extra))))
        f = model.modes()[0].frequency_hz
        assert f == pytest.approx(math.sqrt(k / (0.5 + share * j)) / (2 * math.pi), rel=1e-12)


def test_shaft_geometry_for_stiffness_only_keeps_the_given_inertia(write_model):
    model = ptmc.load(str(write_model(
        "inertia a J = 1 kg*m^2\nshaft s a -- ground G = 80 GPa, D = 20 mm, L = 1 m, "
        "J = 0.2 kg*m^2\n")))
    M, _, K = model.numeric_matrices()
    assert K[0, 0] == pytest.approx(80e9 * math.pi * 0.02**4 / 32, rel=1e-13)
    assert M[0, 0] == pytest.approx(1.1, rel=1e-13)


@pytest.mark.parametrize(("attrs", "fragment"), [
    ("k = 1 N*m/rad, G = 80 GPa, D = 20 mm, L = 1 m", "not both"),
    ("J = 1 kg*m^2, k = 1 N*m/rad, rho = 7850 kg/m^3, D = 20 mm, L = 1 m", "not both"),
    ("G = 80 GPa, L = 1 m", "needs 'D'"),
    ("G = 80 GPa, D = 20 mm", "needs 'L'"),
    ("k = 1 N*m/rad, D = 20 mm", "serves 'G'"),
    ("G = 80 GPa, D = 20 mm, Di = 20 mm, L = 1 m", "smaller than the outer diameter"),
    ("G = 80 N*m, D = 20 mm, L = 1 m", "shear modulus"),
    ("k = 1 N*m/rad, J = 1 kg*m^2, mass = heavy", "'lumped' or 'consistent'"),
])
def test_shaft_geometry_errors_are_located(write_model, attrs, fragment):
    path = write_model(f"inertia a J = 1 kg*m^2\nshaft s a -- ground {attrs}\n")
    result = run_ptmc("check", path)
    assert result.returncode == 1
    assert "model.ptm:2:" in result.stderr and fragment in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


# --- gears by tooth counts or radii --------------------------------------------------------

GEARS = "inertia a J = 2 kg*m^2\ninertia b J = 5 kg*m^2\ngear g a -- b {attrs}\n"


@pytest.mark.parametrize("attrs", ["ratio = 2.5", "za = 20, zb = 50", "ra = 30 mm, rb = 75 mm"])
def test_gear_ratio_from_teeth_or_radii(write_model, attrs):
    M, _, _ = ptmc.load(str(write_model(GEARS.format(attrs=attrs)))).numeric_matrices()
    # b is eliminated: theta_b = theta_a / n, n = 2.5
    assert M[0, 0] == pytest.approx(2 + 5 / 2.5**2, rel=1e-14)


@pytest.mark.parametrize(("attrs", "fragment"), [
    ("ratio = 2, za = 20, zb = 40", "give one of"),
    ("za = 20", "needs 'zb'"),
    ("ra = 30 mm", "needs 'rb'"),
    ("za = 0, zb = 40", "must be positive"),
])
def test_gear_ratio_errors(write_model, attrs, fragment):
    result = run_ptmc("check", write_model(GEARS.format(attrs=attrs)))
    assert result.returncode == 1 and "model.ptm:3:" in result.stderr
    assert fragment in result.stderr, result.stderr


def test_mesh_from_tooth_counts_and_module(write_model):
    model = ptmc.load(str(write_model(
        "inertia a J = 0.01 kg*m^2\ninertia b J = 0.04 kg*m^2\n"
        "mesh m a -- b za = 17, zb = 43, module = 2.5 mm, k = 4e8 N/m\n")))
    ra = 2.5e-3 * 17 * math.cos(math.radians(20)) / 2
    rb = 2.5e-3 * 43 * math.cos(math.radians(20)) / 2
    _, _, K = model.numeric_matrices()
    np.testing.assert_allclose(K, 4e8 * np.array([[ra * ra, -ra * rb], [-ra * rb, rb * rb]]),
                               rtol=1e-13)
    model = ptmc.load(str(write_model(
        "inertia a J = 0.01 kg*m^2\ninertia b J = 0.04 kg*m^2\n"
        "mesh m a -- b za = 17, zb = 43, module = 2.5 mm, pressure = 25 deg, k = 4e8 N/m\n")))
    assert model.numeric_matrices()[2][0, 0] == pytest.approx(
        4e8 * (2.5e-3 * 17 * math.cos(math.radians(25)) / 2) ** 2, rel=1e-13)


def test_mesh_radii_and_teeth_together_is_an_error(write_model):
    result = run_ptmc("check", write_model(
        "inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
        "mesh m a -- b ra = 1 cm, rb = 2 cm, za = 10, zb = 20, module = 2 mm, k = 1e8 N/m\n"))
    assert result.returncode == 1 and "not both" in result.stderr


# --- named ports ---------------------------------------------------------------------------

PLANETARY = """\
inertia s J = 0.01 kg*m^2
inertia c J = 0.3 kg*m^2
inertia r J = 0.1 kg*m^2
spring hold r -- ground k = 1e4 N*m/rad
spring out c -- ground k = 3e4 N*m/rad
planetary P {ports}
"""


@pytest.mark.parametrize("ports", ["sun = s, carrier = c, ring = r, zs = 30, zr = 70",
                                   "ring = r, sun = s, carrier = c, zs = 30, zr = 70",
                                   "carrier = c, zs = 30, sun = s, zr = 70, ring = r"])
def test_named_ports_equal_ordered_ports(write_model, ports):
    ordered = ptmc.load(str(write_model(PLANETARY.format(ports="s -- c -- r zs = 30, zr = 70"),
                                        "a.ptm")))
    named = ptmc.load(str(write_model(PLANETARY.format(ports=ports), "b.ptm")))
    for x, y in zip(ordered.numeric_matrices(), named.numeric_matrices(), strict=True):
        np.testing.assert_array_equal(x, y)
    assert named.coordinates() == ordered.coordinates()


def test_named_ports_of_a_two_port_element(write_model):
    model = ptmc.load(str(write_model(
        "inertia x J = 1 kg*m^2\nspring sp b = x, a = ground, k = 100 N*m/rad\n")))
    assert model.numeric_matrices()[2][0, 0] == 100
    assert model.system.element("sp").ports == (None, "x")


@pytest.mark.parametrize(("ports", "fragment"), [
    ("sun = s, carrier = c, zs = 30, zr = 70", "needs its port ring = NODE"),
    ("sun = s, sun = s, carrier = c, ring = r, zs = 30, zr = 70", "given twice"),
    ("sun = s, carrier = c, ring = 2, zs = 30, zr = 70", "names a node"),
    ("sun = s, carrier = c, ring = q, zs = 30, zr = 70", "unknown node 'q'"),
    ("s -- c -- r sun = s, zs = 30, zr = 70", "lists its ports with '--'"),
    ("sun = s, carrier = c, rng = r, zs = 30, zr = 70",
     "has no attribute or port 'rng'; did you mean 'ring'?"),
])
def test_named_port_errors(write_model, ports, fragment):
    result = run_ptmc("check", write_model(PLANETARY.format(ports=ports)))
    assert result.returncode == 1 and "model.ptm:6:" in result.stderr, result.stderr
    assert fragment in result.stderr, result.stderr


# --- relative angle and speed, periodic pulse, and -o ------------------------------------

RELATIVE = """\
inertia a J = 1 kg*m^2
inertia b J = 2 kg*m^2
initial a w = 10 rad/s
spring sp a -- b k = 400 N*m/rad
torque push at a = 5 N*m * pulse(0.1 s, 0.02 s, 0.05 s)
probe twist = sp.phi_rel
probe slip = sp.w_rel
probe grounded = push.w_rel
"""


@pytest.mark.parametrize("backend", ["python", "c"])
def test_relative_outputs(write_model, backend):
    results = ptmc.load(str(write_model(RELATIVE))).simulate(0.3, backend=backend)
    np.testing.assert_allclose(results.probe("twist"),
                               results.angle("b") - results.angle("a"), atol=1e-12)
    np.testing.assert_allclose(results.probe("slip"),
                               results.speed("b") - results.speed("a"), atol=1e-12)
    np.testing.assert_allclose(results.probe("grounded"), results.speed("a"), atol=1e-12)


PULSE = """\
inertia a J = 2 kg*m^2
torque push at a = 4 N*m * pulse(0.1 s, 0.02 s, 0.05 s)
probe on = pulse(0.1 s, 0.02 s, 0.05 s)
"""


def _pulse_speed(t: np.ndarray) -> np.ndarray:
    """w(t) of 2 kg*m^2 driven by 4 N*m during the first 0.02 s of every 0.05 s after 0.1 s."""
    x = np.maximum(t - 0.1, 0.0)
    whole = np.floor(x / 0.05 + 1e-9)
    part = x - whole * 0.05
    return 2.0 * (whole * 0.02 + np.minimum(part, 0.02))


@pytest.mark.parametrize(("backend", "method"), [("python", "dopri5"), ("c", "dopri5"),
                                                 ("c", "rk4")])
def test_periodic_pulse_against_its_integral(write_model, backend, method):
    options = {"dt": 1e-3} if method == "rk4" else {}
    results = ptmc.load(str(write_model(PULSE))).simulate(
        0.5, backend=backend, method=method, dt_out=0.005, **options)
    t = results.time
    np.testing.assert_allclose(results.speed("a"), _pulse_speed(t), atol=1e-9)
    # the probe on the output grid, away from the edges (on them, within rounding of t)
    phase = np.mod(t - 0.1, 0.05)
    clear = (np.abs(phase - 0.02) > 1e-9) & (np.abs(phase) > 1e-9) & (
        np.abs(phase - 0.05) > 1e-9)
    expected_on = ((t > 0.1) & (phase < 0.02)).astype(float)
    np.testing.assert_array_equal(results.probe("on")[clear], expected_on[clear])
    assert clear.sum() >= 80


@pytest.mark.parametrize(("args", "fragment"), [
    ("0.1 s, 0.05 s, 0.05 s", "width of pulse"),
    ("0.1 s, 0 s, 0.05 s", "width of pulse"),
    ("0.1 s, 0.01 s, -1 s", "period of pulse"),
    ("0.1 s, 0.01 s, 2 N*m", "must be a quantity in s"),
])
def test_periodic_pulse_errors(write_model, args, fragment):
    result = run_ptmc("check", write_model(f"inertia a J = 1 kg*m^2\n"
                                           f"torque p at a = 1 N*m * pulse({args})\n"))
    assert result.returncode == 1 and "model.ptm:2:" in result.stderr, result.stderr
    assert fragment in result.stderr, result.stderr


def test_output_to_the_null_device_and_to_stdout(write_model, tmp_path):
    path = write_model(PULSE)
    null = run_ptmc("simulate", path, "--t-end", "0.2", "-o", os.devnull)
    assert null.returncode == 0, null.stderr
    assert null.stdout == ""
    dash = run_ptmc("simulate", path, "--t-end", "0.2", "-o", "-")
    plain = run_ptmc("simulate", path, "--t-end", "0.2")
    assert dash.returncode == 0 and dash.stdout == plain.stdout
    assert dash.stdout.startswith("time,")
    bad = run_ptmc("simulate", path, "--t-end", "0.2", "-o", str(tmp_path / "r.txt"))
    assert bad.returncode == 2 and "'-' for standard output" in bad.stderr
