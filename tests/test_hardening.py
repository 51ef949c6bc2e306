"""Hardening: no silent wrong physics from the generated code, the integrators or the values.

Each test here failed on the code before the hardening work: a parameter named like a code
generator temporary, huge integers in the numpy module, negative physical constants,
divergent or non-finite simulations, an RK4 step that was silently capped, integration
failures that said neither when nor where.
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

HAVE_CC = shutil.which(compiler_command()[0]) is not None
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(not HAVE_CC,
                                                                 reason="no C compiler"))]

# Names that the generators use for their own locals, arguments, helpers and metadata, and
# C keywords and macros: none of them may change what a model means.
RESERVED_LIKE = ["_x0", "_x1", "x0", "x1", "p", "q", "w", "out", "batch", "numpy", "mode",
                 "lam", "k", "fixed", "derive", "ptmc_model_", "cse", "int", "double",
                 "NAN", "HUGE_VAL", "_interp1", "MODEL", "N", "main", "result", "status"]

TEMPLATE = """\
model names
param {P0} = 2 kg*m^2
param {P1} = 3 N*m
param {P2} = 1 kg*m^2
param {P3} = 100 N*m/rad
param {P4} = 0.5 N*m*s/rad
param {P5} = 1 Hz
inertia {N0} J = {P0}
inertia {N1} J = {P2} * {P6} * {P7}
param {P6} = 1
param {P7} = 2
shaft {E0} {N0} -- {N1} k = {P3}, c = {P4}
torque {E1} at {N0} = {P1} * sin(2*pi*{P5} * t) + {P1} * cos(2*pi*{P5} * t)^2
probe {E2} = {N0}.w * {P6} - {N1}.phi * 1 rad/s
"""
SLOTS = ["P0", "P1", "P2", "P3", "P4", "P5", "P6", "P7", "N0", "N1", "E0", "E1", "E2"]


def _names_model(write_model, names: list[str], file: str):
    text = TEMPLATE.format(**dict(zip(SLOTS, names, strict=True)))
    # the later parameters are declared after their use: move them up
    lines = text.splitlines()
    order = lines[:7] + lines[9:11] + lines[7:9] + lines[11:]
    return ptmc.load(str(write_model("\n".join(order) + "\n", file)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("shift", range(0, len(RESERVED_LIKE), 5))
def test_generated_names_never_collide_with_model_names(write_model, backend, shift):
    """A parameter called ``_x0`` once made the numpy module read a CSE temporary where the
    parameter was meant (and the C build fail): every generator-like name gives the same
    results as innocuous names."""
    names = [RESERVED_LIKE[(shift + i) % len(RESERVED_LIKE)] for i in range(len(SLOTS))]
    plain = [f"name{i}" for i in range(len(SLOTS))]
    odd = _names_model(write_model, names, "odd.ptm").simulate(1.0, backend=backend)
    ref = _names_model(write_model, plain, "plain.ptm").simulate(1.0, backend=backend)
    columns = [c for c in ref.columns]
    renamed = [c for c in odd.columns]
    assert len(columns) == len(renamed)
    for a, b in zip(renamed, columns, strict=True):
        np.testing.assert_allclose(odd[a], ref[b], rtol=1e-12, atol=1e-12, err_msg=a)
    # and the physics is real: the shaft passes torque (the motion is not identically 0)
    assert np.max(np.abs(ref[columns[1]])) > 0.1


@pytest.mark.parametrize("backend", BACKENDS)
def test_integers_beyond_int64_in_generated_code(write_model, backend):
    """1e19 N*m is an exact integer in SymPy; the numpy module overflowed on it."""
    model = ptmc.load(str(write_model("inertia a J = 1 kg*m^2\n"
                                      "torque d at a = 1e19 N*m * step(0.01 s)\n")))
    r = model.simulate(0.1, backend=backend, dt_out=0.05)
    assert r["a.w"][-1] == pytest.approx(1e19 * 0.09, rel=1e-12)


NODES = "inertia a J = 1 kg*m^2\ninertia b J = 2 kg*m^2\ninertia c J = 1 kg*m^2\n"


@pytest.mark.parametrize(("line", "attribute", "message"), [
    ("shaft s a -- b k = -1500 N*m/rad", "k =",
     "shaft 's': the torsional stiffness 'k' must not be negative (it is -1500 N*m/rad)"),
    ("shaft s a -- b k = 1500 N*m/rad, c = -5 N*m*s/rad", "c =",
     "shaft 's': the torsional damping 'c' must not be negative (it is -5 N*m*s/rad)"),
    ("spring s a -- ground k = -1 N*m/deg", "k =", "must not be negative (it is -57.2958 N*m/rad)"),
    ("damper d a -- b c = -0.1 N*m*s/rad", "c =", "the torsional damping 'c' must not be negative"),
    ("inertia d J = 1 kg*m^2, c = -2 N*m*s/rad", "c =",
     "inertia 'd': the torsional damping 'c' must not be negative (it is -2 N*m*s/rad)"),
    ("inertia d J = -1 kg*m^2", "J =", "inertia 'd': the inertia 'J' must not be negative"),
    ("gear g a -- b ratio = 2, Jb = -1 kg*m^2", "Jb", "the inertia 'Jb' must not be negative"),
    ("mesh m a -- b ra = 30 mm, rb = 0 mm, k = 1e8 N/m", "rb",
     "mesh 'm': the base radius 'rb' must be positive (it is 0 m)"),
    ("mesh m a -- b ra = 30 mm, rb = 60 mm, k = -1e8 N/m", "k =",
     "the mesh stiffness 'k' must not be negative"),
    ("planetary p a -- b -- c zs = 0, zr = 60", "zs", "the tooth count 'zs' must be positive"),
    ("clutch cl a -- b capacity = -3 N*m", "capacity",
     "clutch 'cl': the friction capacity 'capacity' must not be negative (it is -3 N*m)"),
    ("brake br a -- ground mu = 0.3, cgeo = 1 m, fn = -100 N", "fn",
     "brake 'br': the normal force 'fn' must not be negative"),
    ("table mu_t = [0 rad/s, 0.3; 1 rad/s, -0.1]\nclutch cl a -- b mu = mu_t, cgeo = 1 m, "
     "fn = 1 N", "mu_t,", "the friction coefficient 'mu' must not be negative, but table "
     "'mu_t' holds -0.1"),
    ("param k1 = 1 N*m/rad\nparam k2 = 3 N*m/rad\nshaft s a -- b k = k1 - k2", "k =",
     "must not be negative (it is -2 N*m/rad at the parameter values)"),
], ids=lambda v: v.split("\n")[-1][:24] if isinstance(v, str) and " -- " in v else None)
def test_impossible_physical_values_are_located_errors(write_model, line, attribute, message):
    """A negative stiffness once ran to 1e68 with exit 0: constants and expressions of
    parameters outside their physical range are errors at the attribute."""
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(write_model(NODES + line + "\n")))
    first = info.value.diagnostics[0]
    assert first.span is not None and first.span.line == line.count("\n") + 4
    assert first.span.col == line.split("\n")[-1].index(attribute) + 1, info.value.render()
    assert message in first.message, info.value.render()


def test_negative_value_from_an_override_is_a_located_error(write_model):
    path = write_model(NODES + "param k = 100 N*m/rad\nshaft s a -- b k = k\n")
    with pytest.raises(ptmc.ModelError, match="must not be negative .it is -5 N.m/rad at the "
                                              "parameter values"):
        ptmc.load(str(path), {"k": "-5 N*m/rad"})
    result = run_ptmc("modes", path, "-p", "k=-5")
    assert result.returncode == 1 and "model.ptm:5:16: error: shaft 's'" in result.stderr


# --- divergence, non-finite equations, options ---------------------------------------------

FEEDBACK = """\
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
shaft s a -- b k = 100 N*m/rad, c = 1 N*m*s/rad
torque push at a = 5 N*m*s/rad * a.w
initial a w = 1 rad/s
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_diverging_solution_is_an_error_that_keeps_its_rows(write_model, backend):
    """A torque that feeds the speed back grows without bound: once the run wrote values
    near 1e68 with exit status 0."""
    model = ptmc.load(str(write_model(FEEDBACK)))
    with pytest.raises(ptmc.IntegrationError) as info:
        model.simulate(60.0, backend=backend, dt_out=0.5)
    err = info.value
    assert err.reason == "diverged" and err.component in ("a.phi", "b.phi", "a.w", "b.w")
    assert 5 < err.time < 60 and f"at t = {err.time:.9g} s" in str(err)
    assert "likely cause: an unstable element" in str(err)
    rows = err.results
    assert rows is not None and 0 < len(rows.time) < 121 and rows.time[-1] <= err.time
    assert np.all(np.isfinite(rows["a.w"])) and np.max(np.abs(rows["a.w"])) > 1e3


@pytest.mark.parametrize("backend", BACKENDS)
def test_non_finite_equations_fail_at_once_and_say_where(write_model, backend):
    """A NaN source once made the adaptive integrator reject steps until 'more than
    10000000 steps'; now the first evaluation names the coordinate."""
    model = ptmc.load(str(write_model("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
                                      "spring s a -- b k = 1 N*m/rad\n"
                                      "torque d at b = 1 N*m * sqrt(-1 - t * 1 Hz)\n")))
    with pytest.raises(ptmc.IntegrationError) as info:
        model.simulate(1.0, backend=backend)
    assert info.value.reason == "equations not finite" and info.value.time == 0.0
    assert str(info.value).startswith("the equations are not finite at t = 0 s: the rate of "
                                      "b.w is nan; likely cause: an expression")


@pytest.mark.parametrize("backend", BACKENDS)
def test_rk4_takes_exactly_the_step_it_is_given(write_model, backend):
    """--dt 0.01 was silently capped at the output interval: it is honoured now, rows
    between steps come from the step's interpolant, and the step is in the metadata."""
    model = ptmc.load(str(write_model(FEEDBACK.replace("5 N*m*s/rad", "-5 N*m*s/rad"))))
    fine = model.simulate(1.0, backend=backend, method="rk4", dt=0.01, dt_out=0.001)
    coarse = model.simulate(1.0, backend=backend, method="rk4", dt=0.01, dt_out=0.01)
    assert fine.metadata["steps"] == coarse.metadata["steps"] == 100
    assert fine.metadata["dt"] == 0.01 and "rtol" not in fine.metadata
    np.testing.assert_allclose(fine["a.w"][::10], coarse["a.w"], rtol=1e-12, atol=1e-15)
    # in between: the cubic Hermite interpolant, within RK4's own error of a tight run
    tight = model.simulate(1.0, backend=backend, dt_out=0.001, rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(fine["a.w"] - tight["a.w"])) < 1e-5


def test_rk4_beyond_its_stability_limit_says_so(write_model):
    model = ptmc.load(str(write_model(FEEDBACK.replace("torque push at a = 5 N*m*s/rad * a.w\n",
                                                       "").replace("100 N*m/rad", "1e6 N*m/rad"))))
    with pytest.raises(ptmc.IntegrationError) as info:
        model.simulate(1.0, backend="python", method="rk4", dt=0.01, dt_out=0.05)
    message = str(info.value)
    assert info.value.reason == "diverged"
    assert re.search(r"likely cause: a step too large for RK4: the fastest mode of state "
                     r"'default' is at 225\.079 Hz, for which RK4 needs dt < 0\.002 s "
                     r"\(dt is 0\.01 s\)", message), message


@pytest.mark.parametrize(("options", "message"), [
    (["--rtol", "0"], "--rtol must be at least 1e-14 and below 1"),
    (["--rtol", "-1"], "--rtol must be at least 1e-14"),
    (["--rtol", "10"], "(a relative tolerance), not 10"),
    (["--rtol", "nan"], "not nan"),
    (["--atol", "0"], "--atol must be a positive, finite tolerance, not 0"),
    (["--atol=-1e-9"], "--atol must be a positive"),
    (["--t-end", "inf"], "--t-end must be a positive, finite time [s], not inf"),
    (["--t-end", "-1"], "--t-end must be a positive"),
    (["--dt-out", "nan"], "--dt-out must be a positive, finite interval [s], not nan"),
    (["--method", "rk4"], "the rk4 method takes a fixed step: give --dt"),
    (["--method", "rk4", "--dt", "nan"], "--dt must be a positive, finite step [s], not nan"),
    (["--method", "rk4", "--dt", "5"], "--dt (5 s) is longer than the whole run (--t-end 1 s)"),
    (["--dt", "0.01"], "--dt is the fixed step of the rk4 method"),
    (["-p", "k=1", "-p", "k=2"], "-p k is given twice (k=1 and k=2)"),
])
def test_options_that_cannot_be_honoured_are_usage_errors(write_model, options, message):
    path = write_model("param k = 100 N*m/rad\n" + FEEDBACK.replace("k = 100 N*m/rad", "k = k"))
    result = run_ptmc("simulate", path, "--t-end", "1", *options)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.startswith("ptmc: error: ") and message in result.stderr, result.stderr


def test_the_cli_writes_the_rows_computed_before_a_failure(write_model, tmp_path):
    path = write_model(FEEDBACK)
    out = tmp_path / "out.csv"
    result = run_ptmc("simulate", path, "--t-end", "60", "--dt-out", "0.5", "-o", out,
                      "--backend", "python")
    assert result.returncode == 1
    lines = result.stderr.splitlines()
    assert lines[0].startswith("ptmc: error: simulation failed: the solution diverges: ")
    rows = out.read_text().splitlines()
    assert rows[0].startswith("time,a.phi,a.w") and len(rows) > 10
    assert lines[-1] == (f"ptmc: note: the {len(rows) - 1} rows computed up to t = "
                         f"{float(rows[-1].split(',')[0]):.9g} s were written to {out}")


@pytest.mark.parametrize("backend", BACKENDS)
def test_parameter_sets_given_at_run_time_are_checked_too(write_model, backend):
    path = write_model("param k = 100 N*m/rad\nparam J = 1 kg*m^2\n"
                       "inertia a J = J\ninertia b J = 2 * J\nshaft s a -- b k = k\n")
    model = ptmc.load(str(path))
    with pytest.raises(ptmc.UsageError, match=r"^parameter set 1: the torsional stiffness 'k' "
                                              r"of shaft 's' must not be negative \(it is -5 "
                                              r"N\*m/rad\)$"):
        model.simulate(0.1, backend=backend, params={"k": np.array([5.0, -5.0])})
    with pytest.raises(ptmc.UsageError, match=r"^the inertia 'J' of inertia 'a' must not be "
                                              r"negative \(it is -1 kg\*m\^2\)$"):
        model.simulate(0.1, backend=backend, params={"J": -1.0})


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_time_varying_normal_force_below_zero_frees_the_element(write_model, backend):
    """Constant negative capacities are errors; one that varies in time may pass through
    zero, and then the element is free (as Modelica's clutches with fn <= 0): never a
    torque that pushes the wrong way."""
    model = ptmc.load(str(write_model(
        "inertia a J = 1 kg*m^2\ninitial a w = 10 rad/s\n"
        "brake b a -- ground mu = 0.3, cgeo = 0.1 m, fn = 100 N * cos(2*pi*1 Hz * t)\n")))
    r = model.simulate(0.7, backend=backend, dt_out=0.01)
    negative = (r.time > 0.26) & (r.time < 0.74)
    assert np.all(r["b.tau"][negative] == 0.0)
    assert [e[1:] for e in r.events] == [("b", "backward", "free")]
    assert r.events[0][0] == pytest.approx(0.25, abs=1e-9)
    assert r["a.w"][-1] == pytest.approx(r["a.w"][np.searchsorted(r.time, 0.3)], rel=1e-12)


# --- hybrid behaviour that silently did the wrong thing ------------------------------------

SYNC_BY_STATE = """\
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
dog D a -- b  sync = 1
torque brake_b at b = 2 N*m
initial a w = 1 rad/s
state apart: open D
state joined: lock D
at 0.1 s: state joined
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_state_schedule_engages_a_synchronising_dog_at_equal_speeds(write_model, backend):
    """'at T: state S' once engaged a sync dog impulsively (as a plain coupling)."""
    r = ptmc.load(str(write_model(SYNC_BY_STATE))).simulate(1.0, backend=backend,
                                                             dt_out=0.05)
    assert [e[1:] for e in r.events] == [("D", "disengaged", "armed"),
                                          ("D", "armed", "engaged")]
    assert r.events[0][0] == 0.1 and r.events[1][0] == pytest.approx(0.5, rel=1e-9)
    assert abs(r.energies["dissipated.D"][-1]) <= 1e-9  # no impulsive loss


TIE_UP = """\
model tieup
inertia engine J = 0.2 kg*m^2
inertia input J = 0.01 kg*m^2
inertia out1 J = 0.01 kg*m^2
inertia out2 J = 0.01 kg*m^2
inertia output J = 1 kg*m^2
shaft clutch engine -- input k = 1000 N*m/rad
gear g1 input -- out1 ratio = 3
gear g2 input -- out2 ratio = 2
coupling s1 out1 -- output
coupling s2 out2 -- output
torque drive at engine = 10 N*m
state first: lock s1
at 0.5 s: engage s2
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_tie_up_through_a_schedule_stops_at_the_schedule_line(write_model, backend):
    """Engaging a second gear through a schedule once ran on with the nodes held still
    (wrong physics, exit 0)."""
    path = write_model(TIE_UP)
    with pytest.raises(ptmc.ConstraintError) as info:
        ptmc.load(str(path)).simulate(1.0, backend=backend)
    err = info.value
    assert err.schedule == 0 and err.time == 0.5
    assert str(err) == ("at t = 0.5 s the scheduled 'engage s2' makes a tie-up: the rigid "
                        "constraints of g1, g2, s1, s2 conflict and hold input, out1, out2, "
                        "output still")
    assert err.results is not None and err.results.time[-1] == pytest.approx(0.498)
    result = run_ptmc("simulate", path, "--t-end", "1", "--backend", backend, "-o",
                      path.parent / "out.csv")
    assert result.returncode == 1
    assert result.stderr.startswith(f"{path}:14:1: error: simulation failed: at t = 0.5 s the "
                                    "scheduled 'engage s2' makes a tie-up")


def test_a_declared_tie_up_names_its_state(write_model):
    path = write_model(TIE_UP + "state both: lock s1, s2\n")
    with pytest.raises(ptmc.ModelError) as info:
        ptmc.load(str(path))
    assert "in state 'both'" in str(info.value)
