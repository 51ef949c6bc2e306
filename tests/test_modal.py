"""Modal analysis against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ptmc
from ptmc.runtime.modal import modal_analysis


def test_two_inertia_spring_closed_form(write_model):
    J1, J2, k = 0.3, 0.7, 2500.0
    text = (f"inertia a J = {J1} kg*m^2\ninertia b J = {J2} kg*m^2\n"
            f"spring s a -- b k = {k} N*m/rad\n")
    rigid, elastic = ptmc.load(str(write_model(text))).modes()
    assert rigid.frequency_hz == 0.0 and rigid.damping_ratio is None
    assert rigid.shape == pytest.approx({"a": 1.0, "b": 1.0})
    f = math.sqrt(k * (J1 + J2) / (J1 * J2)) / (2 * math.pi)
    assert elastic.frequency_hz == pytest.approx(f, rel=1e-12)
    assert elastic.damping_ratio == 0.0 and elastic.damped_frequency_hz == elastic.frequency_hz
    # nodes move in antiphase with amplitudes inversely proportional to inertia
    assert elastic.shape == pytest.approx({"a": 1.0, "b": -J1 / J2}, rel=1e-12)


def test_rigid_gear_equals_hand_reduced_reflected_inertia(write_model):
    """A gear of ratio n = ω_a/ω_b between a and b: b's inertia appears as J_b/n² on a."""
    Ja, Jb, Jc, n, k1, k2 = 0.05, 0.8, 1.5, 3.7, 900.0, 4000.0
    geared = (f"inertia a J = {Ja} kg*m^2\ninertia b J = {Jb} kg*m^2\n"
              f"inertia c J = {Jc} kg*m^2\n"
              f"spring ground_spring a -- ground k = {k1} N*m/rad\n"
              f"gear g a -- b ratio = {n}\nspring s b -- c k = {k2} N*m/rad\n")
    # by hand, in the coordinates (a, c'): c' = n θ_c, so c's inertia is Jc/n² on a's scale
    hand = (f"inertia a J = {Ja + Jb / n**2} kg*m^2\ninertia c J = {Jc / n**2} kg*m^2\n"
            f"spring ground_spring a -- ground k = {k1} N*m/rad\n"
            f"spring s a -- c k = {k2 / n**2} N*m/rad\n")
    got = [m.frequency_hz for m in ptmc.load(str(write_model(geared, "g.ptm"))).modes()]
    want = [m.frequency_hz for m in ptmc.load(str(write_model(hand, "h.ptm"))).modes()]
    assert len(got) == 2
    for g, w in zip(got, want, strict=True):
        assert abs(g - w) <= 1e-12 * w


def test_single_dof_damping_ratio_and_damped_frequency():
    J, k, c = 2.0, 800.0, 12.0
    (mode,) = modal_analysis(np.array([[J]]), np.array([[c]]), np.array([[k]]), ["x"])
    wn = math.sqrt(k / J)
    zeta = c / (2 * math.sqrt(k * J))
    assert mode.frequency_hz == pytest.approx(wn / (2 * math.pi), rel=1e-14)
    assert mode.damping_ratio == pytest.approx(zeta, rel=1e-12)
    assert mode.damped_frequency_hz == pytest.approx(wn * math.sqrt(1 - zeta**2) / (2 * math.pi),
                                                     rel=1e-12)


def test_overdamped_mode_is_not_oscillatory():
    J, k, c = 1.0, 100.0, 50.0  # ζ = 2.5
    (mode,) = modal_analysis(np.array([[J]]), np.array([[c]]), np.array([[k]]), ["x"])
    assert mode.damped_frequency_hz is None
    assert mode.damping_ratio == pytest.approx(2.5, rel=1e-10)
    assert mode.natural_frequency_hz == pytest.approx(10 / (2 * math.pi), rel=1e-10)


def test_heavily_damped_modes_stay_paired_with_their_shapes():
    """Proportional damping C = αM + βK: each mode's ζ = α/(2ω) + βω/2 exactly."""
    M = np.diag([1.0, 2.0, 0.5])
    K = np.array([[400.0, -300.0, 0.0], [-300.0, 800.0, -500.0], [0.0, -500.0, 500.0]])
    alpha, beta = 4.0, 0.02
    modes = modal_analysis(M, alpha * M + beta * K, K, ["a", "b", "c"])
    for mode in modes:
        w = 2 * math.pi * mode.frequency_hz
        assert mode.damping_ratio == pytest.approx(alpha / (2 * w) + beta * w / 2, rel=1e-9)


def test_rigid_body_mode_with_damping_to_ground():
    M, C, K = np.diag([1.0, 1.0]), np.diag([0.5, 0.0]), np.array([[1e4, -1e4], [-1e4, 1e4]])
    modes = modal_analysis(M, C, K, ["a", "b"])
    assert modes[0].frequency_hz == 0.0 and modes[0].damped_frequency_hz is None
    assert modes[1].damped_frequency_hz is not None


def test_shapes_are_normalised_with_the_largest_component_positive():
    M = np.diag([1.0, 1.0])
    K = np.array([[2.0, -1.0], [-1.0, 2.0]])
    for mode in modal_analysis(M, np.zeros((2, 2)), K, ["a", "b"]):
        values = list(mode.shape.values())
        assert max(abs(v) for v in values) == 1.0
        assert values[0] == 1.0  # the tie goes to the first coordinate


def test_modes_are_sorted_and_indexed_from_one(write_model):
    text = ("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\ninertia c J = 1 kg*m^2\n"
            "spring s1 a -- b k = 1 N*m/rad\nspring s2 b -- c k = 1 N*m/rad\n")
    modes = ptmc.load(str(write_model(text))).modes()
    assert [m.index for m in modes] == [1, 2, 3]
    f = [m.frequency_hz for m in modes]
    assert f == sorted(f)
    assert f[1] == pytest.approx(1 / (2 * math.pi), rel=1e-12)
    assert f[2] == pytest.approx(math.sqrt(3) / (2 * math.pi), rel=1e-12)


def test_fully_locked_state_has_no_modes(write_model):
    text = "inertia a J = 1 kg*m^2\ncoupling B a -- ground\nstate held: lock B\n"
    assert ptmc.load(str(write_model(text))).modes("held") == []
