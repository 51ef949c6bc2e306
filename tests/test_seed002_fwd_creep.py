"""Seed 002's front-wheel-drive creeping driveline (stdlib seed002_fwd_creep, two-stage
clutch damper, and seed002_fwd_creep_3stage): what the seed's §4 and §5 report, asserted on
the steady state of a C run — engine speed and its fluctuation (figures 23, 33), the
creeping speed (figure 22), the damper's working angle (figures 26, 36), the spectra at
the engine orders (figures 27, 28, 37, 38) and the rattle forces of the unloaded pairs
(figures 30, 40) — and a short window in both backends."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

HAS_CC = shutil.which(compiler_command()[0]) is not None
pytestmark = pytest.mark.skipif(not HAS_CC, reason="no C compiler")

T_END, T_FROM = 2.0, 1.0  # s: the start-up transient is gone by T_FROM; 1 s analysed
MODELS = {"two": "seed002_fwd_creep", "three": "seed002_fwd_creep_3stage"}
PAIRS = ("Fm2", "Fm3", "Fm4", "Fm5")


@pytest.fixture(scope="module")
def runs():
    return {key: ptmc.load(f"stdlib:{name}").simulate(T_END, backend="c", dt_out=2e-4)
            for key, name in MODELS.items()}


def window(r, column: str) -> np.ndarray:
    """The column on the output grid from T_FROM on, without the event rows (the two rows
    of each event, thousands of them bunched at the impacts, would bias a mean)."""
    _, where, count = np.unique(r.time, return_inverse=True, return_counts=True)
    return r[column][(count[where] == 1) & (r.time >= T_FROM)]


def first_order_hz(r) -> float:
    """The engine's rotation frequency [Hz] from its mean speed over the window."""
    return float(np.mean(window(r, "engine_rpm"))) / 60.0


def peaks(r, column: str):
    return r.spectrum(column, t_from=T_FROM, t_to=T_END, window="hann", peaks=12).peaks


def peak_near(found, frequency: float):
    return min(found, key=lambda p: abs(p.x - frequency))


@pytest.mark.parametrize("key", MODELS)
def test_engine_at_about_800_rpm_with_about_80_rpm_fluctuation(runs, key):
    engine = window(runs[key], "engine_rpm")
    assert 790 < engine.mean() < 820          # seed: about 800 rpm (13.43 Hz: 806 rpm)
    assert 65 < np.ptp(engine) < 95           # seed: nearly 80 rpm, with either damper


@pytest.mark.parametrize("key", MODELS)
def test_creeping_speed(runs, key):
    v = window(runs[key], "car.v")
    assert 1.8 <= v.min() and v.max() <= 1.815  # seed, figure 22: 1.8 to 1.815 m/s


def test_two_stage_damper_jumps_between_its_first_and_second_stage(runs):
    twist = window(runs["two"], "twist_deg")
    assert twist.min() < 8.0 < twist.max()  # phi_p1 = 8 deg lies inside the working range
    assert 4.0 < twist.min() and twist.max() < 9.5  # seed, figure 26: 5.7 to 8.6 deg


def test_three_stage_damper_stays_in_its_added_stage(runs):
    twist = window(runs["three"], "twist_deg")
    assert 3.0 < twist.min() and twist.max() < 14.0  # phi_p0 .. phi_p1: no jumping
    assert 4.5 < twist.min() and twist.max() < 8.5   # seed, figure 36: 5 to 8 deg


def test_three_stage_damper_calms_the_hub(runs):
    engine, hub = (np.ptp(window(runs["two"], c)) for c in ("engine_rpm", "hub_rpm"))
    hub3 = np.ptp(window(runs["three"], "hub_rpm"))
    assert hub < 0.6 * engine      # the damper attenuates the engine's fluctuation
    assert hub3 < 0.5 * hub        # seed: below 10 rpm, from about 10 rpm
    assert hub3 < 20.0


@pytest.mark.parametrize("key", MODELS)
def test_engine_spectrum_peaks_at_the_2nd_and_4th_orders(runs, key):
    r = runs[key]
    f1 = first_order_hz(r)
    found = sorted(peaks(r, "engine_rpm"), key=lambda p: p.amplitude, reverse=True)
    second, fourth = found[:2]
    resolution = 1.0 / (T_END - T_FROM)
    assert abs(second.x - 2 * f1) <= resolution and abs(fourth.x - 4 * f1) <= resolution
    assert second.x == pytest.approx(26.86, rel=0.02)  # seed, figures 27 and 37
    assert fourth.x == pytest.approx(53.1, rel=0.02)
    assert 25 < second.amplitude < 45   # seed: 32.91 rpm (two-stage), 32.15 (three)
    assert 3 < fourth.amplitude < 12    # seed: 5.62 rpm, 6.06


def test_hub_spectrum_8th_and_12th_orders_and_their_drop_with_three_stages(runs):
    f1 = first_order_hz(runs["two"])
    two, three = peaks(runs["two"], "hub_rpm"), peaks(runs["three"], "hub_rpm")
    for order, seed_hz in ((8, 106.2), (12, 159.3)):
        line = peak_near(two, order * f1)
        assert abs(line.x - order * f1) <= 1.0
        assert line.x == pytest.approx(seed_hz, rel=0.02)  # seed, figure 28
        spectrum3 = runs["three"].spectrum("hub_rpm", t_from=T_FROM, t_to=T_END)
        k = int(np.argmin(np.abs(np.asarray(spectrum3.x) - line.x)))
        assert spectrum3.amplitude[k] < line.amplitude / 3  # seed, figure 38: much lower
    assert max(p.amplitude for p in three) < max(p.amplitude for p in two) / 2


def impacts(force: np.ndarray, threshold: float = 5.0) -> tuple[int, int]:
    """How many times the force rises above +threshold [N] (an impact on the drive flank)
    and falls below -threshold (on the back flank)."""
    drive = np.sum((force[1:] > threshold) & (force[:-1] <= threshold))
    back = np.sum((force[1:] < -threshold) & (force[:-1] >= -threshold))
    return int(drive), int(back)


def test_rattle_forces_two_sided_then_weaker_and_one_sided(runs):
    for pair in PAIRS:  # every row, the events' too: the maxima of short impacts
        force, force3 = (r[pair][r.time >= T_FROM] for r in (runs["two"], runs["three"]))
        assert 100 < np.max(np.abs(force)) < 5000  # seed: about 500 to 2000 N
        assert np.max(np.abs(force3)) < 0.5 * np.max(np.abs(force))  # seed §5.2
        drive, back = impacts(force)
        assert min(drive, back) > 0.3 * max(drive, back) > 50  # two-sided (seed §4.2)
        if pair != "Fm2":  # the loose driving gears of the 3rd to 5th pairs
            drive, back = impacts(force3)
            assert min(drive, back) < 0.1 * max(drive, back)  # one-sided dominant (§5.2)


def test_backends_agree_over_the_first_rattle_impacts():
    model = ptmc.load("stdlib:seed002_fwd_creep")
    tight = {"rtol": 1e-9, "atol": 1e-11, "dt_out": 2e-4}
    py = model.simulate(0.004, backend="python", **tight)
    c = model.simulate(0.004, backend="c", **tight)
    assert [e[1:] for e in py.events] == [e[1:] for e in c.events]
    assert any(e[1] == "m3" for e in c.events) and any(e[1] == "CD" for e in c.events)
    for e_py, e_c in zip(py.events, c.events, strict=True):
        assert abs(e_py[0] - e_c[0]) <= 1e-9
    for column in ("f.w", "C.w", "G2.w", "P3.w", "car.v"):
        np.testing.assert_allclose(py[column], c[column], rtol=1e-7, atol=1e-7)
    assert math.isclose(py["engine_rpm"][-1], c["engine_rpm"][-1], rel_tol=1e-9)
