"""The multi-stage clutch damper of seed 002 (eqs. 6–10): its stages, its hysteresis loop
and loss, sticking below the friction level, both backends, and its free vibration."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

DEG = math.pi / 180
TIGHT = {"rtol": 1e-10, "atol": 1e-12}
HAS_CC = shutil.which(compiler_command()[0]) is not None
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(not HAS_CC,
                                                                 reason="no C compiler"))]

K12, K11, K21, K22, K10 = 1.5 / DEG, 12 / DEG, 4 / DEG, 20 / DEG, 6 / DEG  # N·m/rad
P1, P2, P3, P0 = 2 * DEG, -1 * DEG, -4 * DEG, 1 * DEG
H1, H2, H3, H4, H0 = 15.0, 1.0, 10.0, 20.0, 6.0
TWO_STAGE = ("k12 = 1.5 N*m/deg, k11 = 12 N*m/deg, k21 = 4 N*m/deg, k22 = 20 N*m/deg, "
             "phi_p1 = 2 deg, phi_p2 = -1 deg, phi_p3 = -4 deg, "
             "H1 = 15 N*m, H2 = 1 N*m, H3 = 10 N*m, H4 = 20 N*m")
THREE_STAGE = TWO_STAGE + ", k10 = 6 N*m/deg, phi_p0 = 1 deg, H0 = 6 N*m"


def elastic(x: np.ndarray, three: bool) -> np.ndarray:
    """T_S of seed 002, eq. 7 (two-stage) or eq. 9 (three-stage), written out."""
    if three:
        return np.select(
            [x > P1, x > P0, x >= P2, x >= P3],
            [K11 * (x - P1) + K10 * (P1 - P0) + K12 * P0, K10 * (x - P0) + K12 * P0,
             K12 * x, K21 * (x - P2) + K12 * P2],
            K22 * (x - P3) + K21 * (P3 - P2) + K12 * P2)
    return np.select([x > P1, x >= P2, x >= P3],
                     [K11 * (x - P1) + K12 * P1, K12 * x, K21 * (x - P2) + K12 * P2],
                     K22 * (x - P3) + K21 * (P3 - P2) + K12 * P2)


def level(x: np.ndarray, opening: np.ndarray, three: bool) -> np.ndarray:
    """The sliding level of eqs. 8 and 10 for θ̇r > 0 (``opening``) and θ̇r < 0."""
    drive = np.where(x > P1, H1 - H2 / 2,
                     np.where((x > P0) & three, H0 - H2 / 2, H2 / 2))
    coast = np.where(x < P3, H4 - H2 / 2, np.where(x < P2, H3 - H2 / 2, H2 / 2))
    return np.where(opening, drive, coast)


def triangle_model(attrs: str, amplitude_deg: float = 6.0) -> str:
    a = f"{amplitude_deg} deg"
    return f"""\
model damper_loop
inertia a J = 0.01 kg*m^2
clutch_damper cd a -- ground {attrs}
angle twist at a = {a} * ramp(0 s, 1 s) - 2 * {a} * ramp(1 s, 3 s) + {a} * ramp(3 s, 4 s)
"""


@pytest.fixture(params=[(b, three) for b in BACKENDS for three in (False, True)],
                ids=lambda p: f"{getattr(p[0], 'values', [p[0]])[0]}-"
                              f"{'three' if p[1] else 'two'}-stage")
def loop(request, write_model):
    backend, three = request.param
    if hasattr(backend, "values"):
        if not HAS_CC:
            pytest.skip("no C compiler")
        backend = backend.values[0]
    text = triangle_model(THREE_STAGE if three else TWO_STAGE)
    r = ptmc.load(str(write_model(text))).simulate(4.0, backend=backend, dt_out=1e-3, **TIGHT)
    return r, three


def test_quasi_static_twist_traces_the_loop_exactly(loop):
    r, three = loop
    x, rate = r["a.phi"], r["a.w"]
    moving = np.abs(rate) > 0
    # rows at the turning points (events) carry the mode after the change: skip them
    rows = moving & ~np.isin(r.time, [e[0] for e in r.events])
    expected = elastic(x, three) + np.where(rate > 0, 1, -1) * level(x, rate > 0, three)
    assert np.max(np.abs(r["cd.tau"][rows] - expected[rows])) <= 1e-9 * H4
    # it visited every stage on the way
    stages = {e[3] for e in r.events}
    assert {"sliding+ (drive stage 2)", "sliding- (coast stage 3)"} <= stages
    if three:
        assert "sliding+ (drive stage 3)" in stages


def test_loss_per_cycle_is_the_loop_area(loop):
    """∮ T_H dθr over 0 → A → −A → 0, from the levels of eqs. 8 and 10."""
    r, three = loop
    A = 6 * DEG
    opening_up = (H2 / 2 * P0 + (H0 - H2 / 2) * (P1 - P0)) if three else H2 / 2 * P1
    area = (opening_up + (H1 - H2 / 2) * (A - P1)               # 0 → A, θ̇r > 0
            + H2 / 2 * (A - P2) + (H3 - H2 / 2) * (P2 - P3)      # A → −A, θ̇r < 0
            + (H4 - H2 / 2) * (P3 + A)
            + H2 / 2 * A)                                        # −A → 0, θ̇r > 0
    assert r.energies["dissipated.cd"][-1] == pytest.approx(area, rel=1e-9)
    # and the spring gives back all it stored: the work in is the loss
    assert r.energies["potential"][-1] == pytest.approx(0.0, abs=1e-9 * area)


STICK = """\
model damper_stick
inertia a J = 0.1 kg*m^2
inertia b J = 0.05 kg*m^2
clutch_damper cd a -- b {attrs}
spring s b -- ground k = 100 N*m/rad
torque T at a = {torque} * step(0.1 s)
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_torque_below_the_level_holds_it_stuck(write_model, backend):
    """0.3 N·m through a damper whose first-stage level is H2/2 = 0.5 N·m: the twist stays
    0 and the damper passes the whole torque by friction (the two nodes move as one)."""
    text = STICK.format(attrs=TWO_STAGE, torque="0.3 N*m")
    r = ptmc.load(str(write_model(text))).simulate(1.0, backend=backend, **TIGHT)
    assert np.max(np.abs(r["a.phi"] - r["b.phi"])) <= 1e-12
    assert np.max(np.abs(r["b.phi"])) > 1e-4  # it does move
    assert not any(e[3].startswith("sliding") for e in r.events)
    # stuck, the two move as one: (Ja + Jb)θ̈ + kθ = T from t = 0.1 s, and the damper
    # passes what b needs to follow, Jb·θ̈ + kθ
    w = math.sqrt(100 / 0.15)
    s = np.clip(r.time - 0.1, 0, None)
    theta = 0.3 / 100 * (1 - np.cos(w * s))
    alpha = np.where(r.time >= 0.1, 0.3 / 0.15 * np.cos(w * s), 0.0)
    assert np.max(np.abs(r["b.phi"] - theta)) <= 1e-9
    late = r.time > 0.1
    np.testing.assert_allclose(r["cd.tau"][late], (0.05 * alpha + 100 * theta)[late],
                               rtol=0, atol=1e-8)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_torque_above_the_level_slides_it(write_model, backend):
    text = STICK.format(attrs=TWO_STAGE, torque="5 N*m")
    r = ptmc.load(str(write_model(text))).simulate(1.0, backend=backend, **TIGHT)
    assert np.max(np.abs(r["a.phi"] - r["b.phi"])) > 1e-3
    assert any(e[3].startswith("sliding+") for e in r.events)


SINE = """\
model damper_sine
inertia a J = 0.1 kg*m^2
inertia b J = 0.05 kg*m^2
clutch_damper cd a -- b {attrs}
spring s b -- ground k = 100 N*m/rad
torque T at a = 30 N*m * sine(2 Hz)
"""


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
@pytest.mark.parametrize("attrs", [TWO_STAGE, THREE_STAGE], ids=["two", "three"])
def test_backends_agree_and_energy_balances(write_model, attrs):
    model = ptmc.load(str(write_model(SINE.format(attrs=attrs))))
    py, c = (model.simulate(1.0, backend=b, dt_out=1e-3, **TIGHT) for b in ("python", "c"))
    assert [e[1:] for e in py.events] == [e[1:] for e in c.events]
    assert len(py.events) > 20
    np.testing.assert_allclose([e[0] for e in py.events], [e[0] for e in c.events],
                               rtol=0, atol=1e-8)
    assert np.max(np.abs(py["cd.tau"] - c["cd.tau"])) <= 1e-6 * H4
    e = py.energies
    balance = e["input"] - e["kinetic"] - e["potential"] - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-8 * e["input"].max()
    assert e["dissipated.cd"][-1] == pytest.approx(e["dissipated"][-1], rel=1e-12)


@pytest.mark.parametrize("twist, stage, k", [
    ("0.5 deg", "stage 1", K12), ("3 deg", "drive stage 2", K11),
    ("-2 deg", "coast stage 2", K21), ("-5 deg", "coast stage 3", K22)])
def test_modes_use_the_stage_stiffness_at_the_initial_twist(write_model, twist, stage, k):
    text = SINE.format(attrs=TWO_STAGE) + f"initial a phi = {twist}\n"
    model = ptmc.load(str(write_model(text)))
    assert model.regimes() == {"cd": stage}
    K = np.array(model.matrices().K.evalf(), dtype=float)
    np.testing.assert_allclose(K, [[k, -k], [-k, k + 100]], rtol=1e-14)
    result = run_ptmc("modes", str(write_model(text)))
    assert result.returncode == 0, result.stderr
    assert f"cd: {stage} at the initial angles" in result.stdout


@pytest.mark.parametrize("attrs, where, message", [
    (TWO_STAGE + ", k10 = 6 N*m/deg", "k10", "a three-stage damper also needs 'phi_p0', 'H0'"),
    (TWO_STAGE.replace("phi_p3 = -4 deg", "phi_p3 = -0.5 deg"), "phi_p2",
     "the transition angles must increase"),
    (TWO_STAGE.replace("H3 = 10 N*m", "H3 = 0.2 N*m"), "H3", "must be at least H2/2"),
    (TWO_STAGE.replace("phi_p2 = -1 deg", "phi_p2 = 1 deg").replace("phi_p1 = 2 deg",
                                                                      "phi_p1 = 3 deg"),
     "phi_p2", "must not be positive"),
])
def test_bad_parameters_are_located_errors(write_model, attrs, where, message):
    text = SINE.format(attrs=attrs)
    with pytest.raises(ModelError, match=message) as err:
        ptmc.load(str(write_model(text)))
    line = text.splitlines()[3]
    assert err.value.first.span.line == 4
    assert err.value.first.span.col == line.index(where) + 1
