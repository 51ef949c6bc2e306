"""The lossy gear (issue 9, item 5: `gear … eta_ab = …, eta_ba = …, bearing = …`), in both
backends: driving and driven accelerations against the closed forms of a two-inertia pair,
the stuck band at standstill (its edges from the efficiencies and the bearing friction),
mode changes under an alternating drive, the energy balance (loss = booked dissipation),
the ideal limit η = 1 equal to the plain gear, free vibration with the ideal gear, and
located errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

TIGHT = {"rtol": 1e-10, "atol": 1e-12}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

JA, JB, N, ETA_AB, ETA_BA = 0.1, 0.4, 2.0, 0.9, 0.8

PAIR = """\
model lossy_pair
inertia a J = 0.1 kg*m^2   "motor"
inertia b J = 0.4 kg*m^2   "load"
gear g a -- b ratio = 2, eta_ab = 0.9, eta_ba = 0.8{extra}
torque drive at a = {drive}
torque load at b = {load}
"""


def pair(tmp_path, drive="10 N*m", load="-5 N*m", extra="", name="pair.ptm") -> ptmc.Model:
    path = tmp_path / name
    path.write_text(PAIR.format(drive=drive, load=load, extra=extra))
    return ptmc.load(str(path))


def acceleration_of_b(tau_a: float, tau_b: float, g: float) -> float:
    """(J_b + g·n²·J_a)·ω̇_b = τ_b + g·n·τ_a: the pair with the torque on b scaled by g."""
    return (tau_b + g * N * tau_a) / (JB + g * N**2 * JA)


@pytest.mark.parametrize("backend", BACKENDS)
def test_driving_and_driven_accelerations_match_the_closed_forms(tmp_path, backend):
    # a drives b forward: g = eta_ab
    r = pair(tmp_path).simulate(1.0, backend=backend, **TIGHT)
    expected = acceleration_of_b(10.0, -5.0, ETA_AB)
    assert r["b.w"][-1] == pytest.approx(expected, rel=1e-9)
    assert r["a.w"][-1] == pytest.approx(N * expected, rel=1e-9)
    # the torque on b: J_b·ω̇_b − τ_b
    assert r["g.tau"][-1] == pytest.approx(JB * expected + 5.0, rel=1e-9)
    # the load drives a backward against 10 N·m: g = 1/eta_ba
    r = pair(tmp_path, load="-30 N*m").simulate(1.0, backend=backend, **TIGHT)
    expected = acceleration_of_b(10.0, -30.0, 1 / ETA_BA)
    assert expected < 0
    assert r["b.w"][-1] == pytest.approx(expected, rel=1e-9)
    # the same drive through an ideal gear accelerates differently (the test can fail)
    assert abs(acceleration_of_b(10.0, -5.0, 1.0) - acceleration_of_b(10.0, -5.0, ETA_AB)) > 1


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("bearing", [0.0, 0.5])
def test_the_gear_sticks_inside_the_band_the_losses_hold(tmp_path, backend, bearing):
    # stuck while -n·(τ_a + τ_f)/η_ba ≤ τ_b ≤ -n·η_ab·(τ_a − τ_f) (module docstring of
    # elements/lossy_gear.py): with τ_a = 10 N·m and no bearing friction, -25 … -18 N·m
    upper = -N * ETA_AB * (10.0 - bearing)
    lower = -N * (10.0 + bearing) / ETA_BA
    extra = f", bearing = {bearing} N*m" if bearing else ""
    for load, moves in ((upper + 0.5, 1), (upper - 0.5, 0), (lower + 0.5, 0), (lower - 0.5, -1)):
        r = pair(tmp_path, load=f"{load} N*m", extra=extra).simulate(0.5, backend=backend,
                                                                    **TIGHT)
        w = r["b.w"][-1]
        if moves == 0:
            assert w == 0.0 and np.all(r["a.w"] == 0.0), load
        else:
            assert np.sign(w) == moves and abs(w) > 1e-3, load


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_alternating_drive_passes_every_mode_and_books_its_loss(tmp_path, backend):
    model = pair(tmp_path, drive="10 N*m * sin(2*pi*t/1 s)", load="-3 N*m",
                 extra=", bearing = 0.5 N*m")
    r = model.simulate(2.0, backend=backend, **TIGHT)
    modes = {e[3] for e in r.events} | {e[2] for e in r.events}
    assert modes == {"forward driving", "forward driven", "backward driving",
                     "backward driven", "stuck"}
    e = {k: np.asarray(v) for k, v in r.energies.items()}
    balance = e["input"] - e["kinetic"] - e["potential"] - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-6 * np.max(e["input"])
    # the gear is the only element that dissipates: all of it is booked to it, and it
    # only grows
    assert np.allclose(e["dissipated.g"], e["dissipated"], rtol=0, atol=1e-12)
    assert e["dissipated.g"][-1] > 1.0 and np.all(np.diff(e["dissipated.g"]) >= -1e-9)


def test_both_backends_give_the_same_mode_changes(tmp_path):
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler")
    model = pair(tmp_path, drive="10 N*m * sin(2*pi*t/1 s)", load="-3 N*m",
                 extra=", bearing = 0.5 N*m")
    py, c = (model.simulate(2.0, backend=b, **TIGHT) for b in ("python", "c"))
    assert [e[1:] for e in py.events] == [e[1:] for e in c.events]
    assert np.allclose([e[0] for e in py.events], [e[0] for e in c.events], atol=1e-9)
    assert np.allclose(py["b.w"], c["b.w"], atol=1e-8)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_efficiency_of_one_is_the_ideal_gear(tmp_path, backend):
    lossless = pair(tmp_path, load="-3 N*m", name="lossless.ptm",
                    drive="10 N*m * sin(2*pi*t/1 s)")
    text = (tmp_path / "lossless.ptm").read_text()
    (tmp_path / "ideal.ptm").write_text(text.replace(", eta_ab = 0.9, eta_ba = 0.8", ""))
    (tmp_path / "lossless.ptm").write_text(text.replace("eta_ab = 0.9, eta_ba = 0.8",
                                                        "eta_ab = 1"))
    lossless = ptmc.load(str(tmp_path / "lossless.ptm"))
    ideal = ptmc.load(str(tmp_path / "ideal.ptm"))
    a, b = (m.simulate(1.5, backend=backend, **TIGHT) for m in (lossless, ideal))
    # the lossless gear still changes mode (it has event rows): compare on b's rows
    for column in ("b.w", "g.tau"):
        assert np.allclose(np.interp(b.time, a.time, a[column]), b[column], rtol=1e-8,
                           atol=1e-8), column


def test_free_vibration_takes_the_ideal_gear(tmp_path):
    text = """\
model geared
inertia a J = 0.1 kg*m^2
inertia b J = 0.4 kg*m^2
inertia c J = 1 kg*m^2
gear g a -- b ratio = 2{eff}
shaft s b -- c k = 1000 N*m/rad
free a
"""
    (tmp_path / "lossy.ptm").write_text(text.format(eff=", eta_ab = 0.9"))
    (tmp_path / "ideal.ptm").write_text(text.format(eff=""))
    lossy, ideal = (ptmc.load(str(tmp_path / f"{n}.ptm")) for n in ("lossy", "ideal"))
    f_lossy = [m.frequency_hz for m in lossy.modes()]
    f_ideal = [m.frequency_hz for m in ideal.modes()]
    assert f_lossy == pytest.approx(f_ideal, rel=1e-12)
    assert f_ideal[1] > 1.0


@pytest.mark.parametrize("attrs, message", [
    ("eta_ab = 1.5", "must lie in (0, 1]"),
    ("eta_ab = 0", "eta_ab"),
    ("eta_ba = 0.8", "give 'eta_ab'"),
    ("eta_ab = 0.9, bearing = -1 N*m", "bearing"),
])
def test_bad_efficiencies_are_located_errors(tmp_path, attrs, message):
    path = tmp_path / "bad.ptm"
    path.write_text("model bad\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
                    f"gear g a -- b ratio = 2, {attrs}\nfree a\n")
    with pytest.raises(ModelError) as err:
        ptmc.load(str(path))
    assert message in str(err.value)
    assert "bad.ptm:4:" in str(err.value)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_efficiency_table_of_speed_is_followed(tmp_path, backend):
    path = tmp_path / "table.ptm"
    path.write_text(PAIR.format(drive="10 N*m", load="-3 N*m", extra="").replace(
        "eta_ab = 0.9, eta_ba = 0.8", "eta_ab = eff").replace(
        "model lossy_pair\n", "model lossy_pair\ntable eff = [0 rad/s, 0.5; 40 rad/s, 0.9]\n"))
    r = ptmc.load(str(path)).simulate(1.0, backend=backend, **TIGHT)
    g = np.interp(np.abs(r["a.w"]), [0.0, 40.0], [0.5, 0.9])
    expected = acceleration_of_b(10.0, -3.0, g)
    measured = np.gradient(r["b.w"], r.time)
    assert np.max(np.abs(measured - expected)[5:-5]) < 1e-5
    assert r["a.w"][-1] > 20  # the efficiency rose from 0.5 to past 0.7 on the way


MESH = """\
model lossy_mesh
inertia a J = 0.1 kg*m^2
inertia b J = 0.4 kg*m^2
mesh m a -- b ra = 25 mm, rb = 50 mm, k = 1e8 N/m, c = 1e5 N*s/m, eta_ab = 0.9, eta_ba = 0.8
torque drive at a = 10 N*m
torque load at b = {load}
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_lossy_mesh_approaches_the_lossy_rigid_gear_and_books_its_loss(tmp_path, backend):
    for load, g in (("-5 N*m", ETA_AB), ("-30 N*m", 1 / ETA_BA)):
        path = tmp_path / "mesh.ptm"
        path.write_text(MESH.format(load=load))
        r = ptmc.load(str(path)).simulate(0.5, backend=backend, **TIGHT)
        tail = r.time > 0.25  # the mesh's oscillation has died out (zeta ≈ 0.5)
        measured = np.polyfit(r.time[tail], r["b.w"][tail], 1)[0]
        assert measured == pytest.approx(acceleration_of_b(10.0, float(load.split()[0]), g),
                                         rel=1e-6)
        e = {k: np.asarray(v) for k, v in r.energies.items()}
        balance = e["input"] - e["kinetic"] - e["potential"] - e["dissipated"]
        assert np.max(np.abs(balance)) <= 1e-6 * np.max(np.abs(e["input"]))
        assert e["dissipated"][-1] > 0.05 * abs(e["input"][-1])
