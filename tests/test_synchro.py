"""The synchroniser (issue 9, item 6), in both backends: the synchronising time J_eff·Δω/T_c
and loss ½·J_eff·Δω² (closed forms), a shift force that varies in time, engaging in step,
disengaging, the warning for a shift that never completes, the 1→2 shift of the stdlib
manual gearbox, and located errors."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.core.errors import ModelError
from ptmc.runtime.cbackend import compiler_command

from support import STDLIB

TIGHT = {"rtol": 1e-11, "atol": 1e-13}
BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

JA, JB, WA, WB = 0.02, 0.5, 300.0, 200.0
MU, RC, CONE, F = 0.1, 0.04, 7 * math.pi / 180, 600.0
T_C = MU * F * RC / math.sin(CONE)  # the cone torque μ·F·r_c/sin α [N·m]
J_EFF = JA * JB / (JA + JB)

PAIR = """\
model synchro_pair
inertia a J = 0.02 kg*m^2  "idler gear"
inertia b J = 0.5 kg*m^2   "shaft"
synchro S a -- b  mu = 0.1, rc = 40 mm, cone = 7 deg, force = {force}
free a
initial a w = 300 rad/s
initial b w = {wb} rad/s
at 0.1 s: engage S
{extra}"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_synchronising_time_and_loss(write_model, backend):
    """Two free sides: ω_rel = ω_b − ω_a = −100 rad/s falls to 0 at T_c/J_eff, in
    J_eff·|Δω|/T_c, dissipating ½·J_eff·Δω² in the cone; then the dog holds them together
    at the momentum-weighted speed."""
    text = PAIR.format(force="600 N", wb=WB, extra="")
    r = ptmc.load(str(write_model(text))).simulate(0.5, backend=backend, dt_out=1e-3, **TIGHT)
    assert [e[1:] for e in r.events] == [("S", "disengaged", "armed"), ("S", "armed", "engaged")]
    start, done = (e[0] for e in r.events)
    assert start == pytest.approx(0.1, abs=1e-12)
    assert done - start == pytest.approx(J_EFF * (WA - WB) / T_C, rel=1e-9)
    loss = 0.5 * J_EFF * (WA - WB) ** 2
    assert r.energies["dissipated.S"][-1] == pytest.approx(loss, rel=1e-9)
    assert r.energies["dissipated"][-1] == pytest.approx(loss, rel=1e-9)
    common = (JA * WA + JB * WB) / (JA + JB)
    after = r.time > done
    np.testing.assert_allclose(r["a.w"][after], common, rtol=1e-9)
    np.testing.assert_allclose(r["b.w"][after], common, rtol=1e-9)
    # while it synchronises the cone passes +T_c to the slower b, −T_c to a
    during = (r.time > start) & (r.time < done)
    np.testing.assert_allclose(r["S.tau"][during], T_C, rtol=1e-12)
    np.testing.assert_allclose(r["b.w"][during], WB + T_C / JB * (r.time[during] - 0.1),
                               rtol=1e-10)
    np.testing.assert_allclose(r["S.tau"][after], 0, atol=1e-9)  # nothing left to pass
    e = r.energies
    np.testing.assert_allclose(e["kinetic"] + e["dissipated"], e["kinetic"][0], rtol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_shift_force_that_varies_in_time(write_model, backend):
    """F = 600 N·ramp(0.1 s, 0.2 s): the cone's angular impulse ∫T_c dt reaches
    J_eff·|Δω| at t = 0.2 + (J_eff·|Δω| − 0.05·T_c)/T_c (past the ramp); slower b first."""
    text = PAIR.format(force="600 N * ramp(0.1 s, 0.2 s)", wb=400, extra="")
    r = ptmc.load(str(write_model(text))).simulate(0.5, backend=backend, dt_out=1e-3, **TIGHT)
    assert [e[1:] for e in r.events] == [("S", "disengaged", "armed"), ("S", "armed", "engaged")]
    impulse = J_EFF * (400 - WA)
    assert impulse > 0.05 * T_C
    assert r.events[1][0] == pytest.approx(0.2 + (impulse - 0.05 * T_C) / T_C, rel=1e-9)
    assert r.energies["dissipated.S"][-1] == pytest.approx(0.5 * J_EFF * 100**2, rel=1e-9)


def test_engaging_in_step_locks_at_once_and_disengage_opens(write_model):
    text = PAIR.format(force="600 N", wb=WA, extra="at 0.3 s: disengage S\n"
                                                 "torque T at b = 10 N*m * step(0.3 s)\n")
    r = ptmc.load(str(write_model(text))).simulate(0.5, backend="python", dt_out=1e-3,
                                                   **TIGHT)
    assert [e[1:] for e in r.events] == [("S", "disengaged", "engaged"),
                                         ("S", "engaged", "disengaged")]
    assert r.energies["dissipated.S"][-1] == pytest.approx(0.0, abs=1e-9)
    late = r.time > 0.3
    np.testing.assert_allclose(r["a.w"][late], WA, rtol=1e-12)  # open: a is left alone
    np.testing.assert_allclose(r["b.w"][late], WA + 10 / JB * (r.time[late] - 0.3), rtol=1e-10)


def test_a_shift_that_never_completes_is_a_warning(write_model):
    """A torque that keeps a ahead of b faster than the cone can slow it."""
    text = PAIR.format(force="60 N", wb=WB, extra="torque T at a = 50 N*m\n")
    r = ptmc.load(str(write_model(text))).simulate(0.5, backend="python", **TIGHT)
    assert [e[1:] for e in r.events] == [("S", "disengaged", "armed")]
    (warning,) = r.warnings
    assert "the command to engage 'S' at t = 0.1 s never completed" in warning.message
    assert warning.span.line == 8  # the schedule line


GEARBOX = str(STDLIB / "manual_gearbox_synchro.ptm")


@pytest.mark.parametrize("backend", BACKENDS)
def test_one_two_shift_of_the_stdlib_manual_gearbox(backend):
    """Clutch open, gear state 'second' at 1.05 s: S1 opens, S2's cone brings the input
    side (J = J_input + J_gear1/3.5² + J_gear2/2², free) down at T_c/(2·J) on the input
    shaft until gear 2 turns with the output; then the input turns at 2× the output."""
    r = ptmc.load("stdlib:manual_gearbox_synchro").simulate(3.0, backend=backend,
                                                            dt_out=1e-3, rtol=1e-10,
                                                            atol=1e-12)
    shift = [e[1:] for e in r.events if e[1] in ("S1", "S2")]
    assert shift == [("S1", "engaged", "disengaged"), ("S2", "disengaged", "armed"),
                     ("S2", "armed", "engaged")]
    start, done = (e[0] for e in r.events if e[1] == "S2")
    assert start == pytest.approx(1.05, abs=1e-12)
    before = r.time < 0.9
    np.testing.assert_allclose(r["input.w"][before] / r["output.w"][before], 3.5, rtol=1e-12)
    after = r.time > done
    np.testing.assert_allclose(r["input.w"][after] / r["output.w"][after], 2.0, rtol=1e-12)
    j_input = 0.01 + 0.004 / 3.5**2 + 0.003 / 2.0**2
    during = (r.time > start + 1e-3) & (r.time < done)
    w0 = np.interp(start, r.time, r["input.w"])
    np.testing.assert_allclose(r["input.w"][during],
                               w0 - T_C / (2 * j_input) * (r.time[during] - start), rtol=1e-9)
    # its loss is the cone's T_c·|ω_rel| over the synchronisation; the energy balances
    e = r.energies
    slip = np.abs(r["output.w"] - r["input.w"] / 2)
    window = (r.time >= start) & (r.time <= done)
    t, power = r.time[window], T_C * slip[window]
    # (ω_rel falls to 0 at the event after the last row: the last triangle)
    cone = np.trapezoid(power, t) + power[-1] * (done - t[-1]) / 2
    assert e["dissipated.S2"][-1] == pytest.approx(cone, rel=1e-4)
    balance = e["input"] - (e["kinetic"] - e["kinetic"][0]) - e["potential"] - e["dissipated"]
    assert np.max(np.abs(balance)) <= 1e-9 * e["input"][-1]


def test_the_stdlib_gearbox_states_lock_one_synchro_each():
    model = ptmc.load("stdlib:manual_gearbox_synchro")
    assert model.states == ("first", "second", "neutral")
    for state, ratio in (("first", 3.5), ("second", 2.0)):
        T = model.reduced(state).T
        (survivor,) = [q for q in model.reduced(state).coordinates if q in T["input"]]
        assert T["input"][survivor] / T["output"][survivor] == pytest.approx(ratio, rel=1e-14)


@pytest.mark.parametrize("attrs, where, message", [
    ("mu = 0.1, rc = 40 mm, cone = 90 deg, force = 1 N", "cone", "less than 90 deg"),
    ("mu = 0.1, rc = 0 mm, cone = 7 deg, force = 1 N", "rc", "cone radius 'rc' must be "
                                                            "positive"),
    ("mu = 0.1, rc = 40 mm, cone = 7 deg, force = -1 N", "force", "shift force 'force' must "
                                                                "not be negative"),
    ("mu = 0.1, rc = 40 mm, cone = 7 deg, force = 1 N*m", "1 N*m", "'force' of synchro 'S' "
                                                                 "must be a force"),
    ("rc = 40 mm, cone = 7 deg, force = 1 N", "S a", "needs 'mu'"),
])
def test_bad_values_are_located_errors(write_model, attrs, where, message):
    text = f"model bad\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\nsynchro S a -- b {attrs}" \
           "\nfree a\n"
    with pytest.raises(ModelError, match=message) as err:
        ptmc.load(str(write_model(text)))
    span = err.value.first.span
    assert (span.line, span.col) == (4, text.splitlines()[3].index(where) + 1)
