"""The variator (issue 9, item 1), in both backends: a constant ratio against the elastic
mesh it equals, the approach to the rigid time-varying gear as the film stiffens, the power
balance while the ratio varies, its frozen matrices (seed 003, eq. 1) and located errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import sympy as sp

import ptmc
from ptmc.core.errors import ModelError, UsageError
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

R, K, C, RB = 0.6, 3000.0, 1.5, 0.05  # ratio ω_b/ω_a, film k [N·m/rad], c, a base radius [m]

DRIVE = """\
model cvt
inertia a J = 0.2 kg*m^2
inertia b J = 0.5 kg*m^2
{element}
torque T at a = 20 N*m * sine(3 Hz) + 5 N*m
damper d b -- ground c = 0.4 N*m*s/rad
initial a w = 10 rad/s
initial b w = 6 rad/s
"""
VARIATOR = f"variator cvu a -- b ratio = {R}, k = {K} N*m/rad, c = {C} N*m*s/rad"
# the same film as a mesh: δ = ra·θ_a − rb·θ_b with ra/rb = R, k_mesh·rb² = k
MESH = (f"mesh cvu a -- b ra = {R * RB} m, rb = {RB} m, k = {K / RB**2} N/m, "
        f"c = {C / RB**2} N*s/m")


@pytest.mark.parametrize("backend", BACKENDS)
def test_constant_ratio_equals_an_elastic_mesh(write_model, backend):
    """R = ra/rb, k = k_mesh·rb²: φ = R·θ_a − θ_b = δ/rb, so the two are one system."""
    runs = [ptmc.load(str(write_model(DRIVE.format(element=e), f"{n}.ptm")))
            .simulate(1.0, backend=backend, dt_out=1e-3, rtol=1e-13, atol=1e-15)
            for n, e in (("variator", VARIATOR), ("mesh", MESH))]
    v, m = runs  # (the two integrate different states: their difference is the tolerance's)
    for column in ("a.w", "b.w", "cvu.tau"):
        scale = np.max(np.abs(m[column]))
        assert np.max(np.abs(v[column] - m[column])) <= 1e-10 * scale, column
    # its state is the film twist, the mesh deflection over rb
    delta = R * RB * m["a.phi"] - RB * m["b.phi"]
    assert np.max(np.abs(v["cvu.phi"] - delta / RB)) <= 1e-10
    assert v.units["cvu.phi"] == "rad"


def test_constant_ratio_matrices_equal_the_mesh(write_model):
    v, m = (ptmc.load(str(write_model(DRIVE.format(element=e), f"{n}.ptm"))).matrices()
            for n, e in (("variator", VARIATOR), ("mesh", MESH)))
    for a, b in ((v.K, m.K), (v.C, m.C), (v.M, m.M)):
        np.testing.assert_allclose(np.array(a.evalf(), dtype=float),
                                   np.array(b.evalf(), dtype=float), rtol=1e-13, atol=1e-12)


VARYING = """\
model cvt_ramp
table r_of_t = [0 s, 0.5; 1 s, 2; 2 s, 1]
inertia a J = 0.2 kg*m^2
inertia b J = 1 kg*m^2
{element}
torque T at a = 5 N*m
damper d b -- ground c = 0.3 N*m*s/rad
initial a w = 20 rad/s
initial b w = 10 rad/s
"""


def rigid(write_model):
    gear = "gear g a -- b ratio = 1 / r_of_t(t)"
    return ptmc.load(str(write_model(VARYING.format(element=gear), "gear.ptm"))).simulate(
        2.0, backend="python", dt_out=1e-3, **TIGHT)


def test_a_stiff_film_approaches_the_rigid_time_varying_gear(write_model):
    """The film's deviation from the rigid ratio is φ̇ with φ ≈ τ/k: once the start-up
    transient of the film has died away, and away from the table's kinks (where the rigid
    gear's ṅ term jumps), the speed and torque errors fall like 1/k (the damping kept at
    one damping ratio, c ∝ √k)."""
    reference = rigid(write_model)
    t = reference.time
    settled = ((t > 0.1) & (t < 0.95)) | ((t > 1.1) & (t < 1.99))
    errors = []
    for k in (1e4, 1e5):
        c = 2 * np.sqrt(k * 0.2)  # about critical for the film on a
        text = VARYING.format(element=f"variator cvu a -- b ratio = r_of_t(t), "
                                      f"k = {k} N*m/rad, c = {c} N*m*s/rad")
        r = ptmc.load(str(write_model(text, f"k{k:g}.ptm"))).simulate(
            2.0, backend="python", dt_out=1e-3, rtol=1e-10, atol=1e-12)
        errors.append(np.max(np.abs(r["b.w"] - reference["b.w"])[settled]))
        assert np.max(np.abs(r["cvu.tau"] - reference["g.tau"])[settled]) <= 1e3 / k
    assert errors[1] <= 1e-4 * np.max(reference["b.w"])
    assert 8 <= errors[0] / errors[1] <= 12  # first order in 1/k


@pytest.fixture(params=BACKENDS)
def ramp(request, write_model):
    text = VARYING.format(element="variator cvu a -- b ratio = r_of_t(t), k = 2000 N*m/rad, "
                                  "c = 2 N*m*s/rad, phi0 = 0.01 rad")
    return ptmc.load(str(write_model(text))).simulate(2.0, backend=request.param,
                                                      dt_out=1e-3, **TIGHT)


def test_power_balance_while_the_ratio_varies(ramp):
    """The source's work is the kinetic energy, ½kφ² and the losses (the damper's and the
    film's c·φ̇²): the variator itself does no work, even with Ṙ ≠ 0."""
    e, r = ramp.energies, ramp
    balance = e["input"] - (e["kinetic"] - e["kinetic"][0]) - (e["potential"]
                                                                - e["potential"][0]) \
        - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-8 * e["input"][-1]
    np.testing.assert_allclose(e["potential"], 1000 * r["cvu.phi"] ** 2, rtol=1e-12,
                               atol=1e-15)
    assert e["potential"][0] == pytest.approx(0.5 * 2000 * 0.01**2, rel=1e-14)
    # the losses: the damper's 0.3·ω_b² and the film's c·φ̇², φ̇ = R·ω_a − ω_b
    ratio = np.interp(r.time, [0, 1, 2], [0.5, 2, 1])
    slip = ratio * r["a.w"] - r["b.w"]
    loss = 0.3 * r["b.w"] ** 2 + 2 * slip**2
    integral = np.sum(np.diff(r.time) * (loss[1:] + loss[:-1]) / 2)
    assert e["dissipated"][-1] == pytest.approx(integral, rel=1e-5)
    assert np.sum(np.diff(r.time) * 2 * (slip[1:] ** 2 + slip[:-1] ** 2) / 2) > 1e-4
    # the torques on the nodes, −R·τ on a and τ on b, deliver −τ·φ̇
    power = -ratio * r["cvu.tau"] * r["a.w"] + r["cvu.tau"] * r["b.w"]
    np.testing.assert_allclose(power, -r["cvu.tau"] * slip, rtol=1e-12, atol=1e-9)


def test_film_twist_follows_its_rate(ramp):
    """φ(t) = φ0 + ∫(R·ω_a − ω_b) dt, and τ = kφ + cφ̇."""
    r = ramp
    ratio = np.interp(r.time, [0, 1, 2], [0.5, 2, 1])
    slip = ratio * r["a.w"] - r["b.w"]
    np.testing.assert_allclose(r["cvu.tau"], 2000 * r["cvu.phi"] + 2 * slip, rtol=1e-11,
                               atol=1e-9)
    integral = np.concatenate([[0], np.cumsum(np.diff(r.time) * (slip[1:] + slip[:-1]) / 2)])
    np.testing.assert_allclose(r["cvu.phi"], 0.01 + integral, rtol=0, atol=1e-5)  # trapezoid


@pytest.mark.skipif(shutil.which(compiler_command()[0]) is None, reason="no C compiler")
def test_backends_agree(write_model):
    text = VARYING.format(element="variator cvu a -- b ratio = r_of_t(t), k = 2000 N*m/rad, "
                                  "c = 2 N*m*s/rad")
    model = ptmc.load(str(write_model(text)))
    py, c = (model.simulate(2.0, backend=b, dt_out=1e-2, **TIGHT) for b in ("python", "c"))
    for column in ("a.w", "b.w", "cvu.phi", "cvu.tau"):
        np.testing.assert_allclose(py[column], c[column], rtol=0,
                                   atol=1e-9 * np.max(np.abs(py[column])))


FREE = """\
model cvt_modes
table r_of_t = [0 s, 0.5; 1 s, 2]
inertia a J = 0.2 kg*m^2
inertia b J = 1 kg*m^2
variator cvu a -- b ratio = r_of_t(t), k = 2000 N*m/rad, c = 2 N*m*s/rad
free a
"""


def test_frozen_matrices_are_seed_003_eq_1(write_model):
    """K = k[[R², −R], [−R, 1]], C = c[[R², −R], [−R, 1]] at R(T); the elastic mode of the
    free pair is ω² = k(R²/J_a + 1/J_b) (seed 003, eq. 1)."""
    path = str(write_model(FREE))
    model = ptmc.load(path)
    with pytest.raises(UsageError, match="varies in time .*variator 'cvu'.*--at T"):
        model.matrices()
    for t in (0.0, 0.5, 1.0):
        ratio = 0.5 + 1.5 * t
        m = model.matrices(at=t)
        shape = np.array([[ratio**2, -ratio], [-ratio, 1]])
        np.testing.assert_allclose(np.array(m.K.evalf(), dtype=float), 2000 * shape,
                                   rtol=1e-14)
        np.testing.assert_allclose(np.array(m.C.evalf(), dtype=float), 2 * shape,
                                   rtol=1e-14)
        elastic = model.modes(at=t)[1]
        w = np.sqrt(2000 * (ratio**2 / 0.2 + 1 / 1.0))
        assert elastic.natural_frequency_hz == pytest.approx(w / (2 * np.pi), rel=1e-12)
        # the rigid-body mode turns the nodes at the ratio: ω_b/ω_a = R
        rigid_mode = model.modes(at=t)[0].shape
        assert rigid_mode["b"] / rigid_mode["a"] == pytest.approx(ratio, rel=1e-12)
    constant = ptmc.load(str(write_model(FREE.replace("r_of_t(t)", "1.5"), "c.ptm")))
    assert sp.simplify(constant.matrices().K[0, 0] - 2000 * 1.5**2) == 0
    result = run_ptmc("matrices", path, "--at", "0.5")
    assert result.returncode == 0, result.stderr
    assert "3125" in result.stdout
    result = run_ptmc("modes", path)
    assert result.returncode != 0 and "--at T" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("attrs, where, message", [
    ("ratio = 0, k = 1 N*m/rad", "ratio = 0", "speed ratio 'ratio' must be positive"),
    ("ratio = -2, k = 1 N*m/rad", "ratio = -2", "speed ratio 'ratio' must be positive"),
    ("ratio = 2, k = 0 N*m/rad", "k = 0", "film stiffness 'k' must be positive"),
    ("ratio = 2, k = 1 N*m", None, None),
    ("ratio = 2 m, k = 1 N*m/rad", "2 m", "'ratio' of variator 'cvu' must be"),
    ("ratio = 2", "cvu", "needs 'k'"),
])
def test_bad_values_are_located_errors(write_model, attrs, where, message):
    text = f"model bad\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n" \
           f"variator cvu a -- b {attrs}\nfree a\n"
    if message is None:  # N*m is a torsional stiffness (the radian is dimensionless)
        ptmc.load(str(write_model(text)))
        return
    with pytest.raises(ModelError, match=message) as err:
        ptmc.load(str(write_model(text)))
    span = err.value.first.span
    assert span.line == 4
    assert span.col == text.splitlines()[3].index(where) + 1 if where != "cvu" \
        else span.col > 1


def test_a_variator_does_not_join_ground(write_model):
    text = "model bad\ninertia a J = 1 kg*m^2\nvariator cvu a -- ground ratio = 2, " \
           "k = 1 N*m/rad\n"
    with pytest.raises(ModelError, match="cannot connect to ground"):
        ptmc.load(str(write_model(text)))
