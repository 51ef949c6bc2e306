"""stdlib seed001_ptu_te: the PTU of seed 001 with its mesh stiffness varying over the mesh
cycle. What the thesis' claims allow: table 4.2 (frequencies read as |λ|/2π, damping
ratios) and table 4.1 (the TE fundamental, 13 µrad, by a Hann-windowed FFT); the TE's mean
and harmonics against the quasi-static closed form."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

from support import STDLIB

MODEL = STDLIB / "seed001_ptu_te.ptm"
MESH_HZ = 30 * 25 / 60  # ring teeth times the ring speed [Hz]
CYCLES = 16             # mesh cycles in the FFT window
DT = 2e-4               # output interval [s]


@pytest.fixture(scope="module")
def model() -> ptmc.Model:
    return ptmc.load(str(MODEL))


def test_table_4_2_frequencies_as_eigenvalue_moduli_and_damping_ratios(model):
    modes = [m for m in model.modes("disconnected") if not m.rigid]
    np.testing.assert_allclose([m.natural_frequency_hz for m in modes],
                               [1747.76, 2369.93, 3680.63], rtol=1.5e-3)
    np.testing.assert_allclose([m.damping_ratio for m in modes], [0.033, 0.617, 0.571],
                               atol=6e-3)


@pytest.fixture(scope="module")
def te(model):
    """hypoid.te_angle over 16 mesh cycles of steady running (C backend: kHz modes)."""
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler (set CC)")
    run = model.simulate(1.5 + CYCLES / MESH_HZ, dt_out=DT)
    t = np.asarray(run["time"])
    keep = (t >= 1.5 - 1e-9) & (t < 1.5 + CYCLES / MESH_HZ - 1e-9)
    return np.asarray(run["hypoid.te_angle"])[keep], np.asarray(run["pinion.w"])[keep]


def harmonics(x: np.ndarray) -> np.ndarray:
    """Amplitudes at 1, 2, 3 times the mesh frequency: Hann window, amplitude-corrected."""
    window = np.hanning(len(x))
    amplitude = 2 * np.abs(np.fft.rfft((x - x.mean()) * window)) / window.sum()
    f = np.fft.rfftfreq(len(x), DT)
    return np.array([amplitude[np.argmin(abs(f - n * MESH_HZ))] for n in (1, 2, 3)])


def test_te_fundamental_is_the_thesis_13_urad(te):
    fundamental, first_harmonic, _ = harmonics(te[0]) * 1e6
    assert fundamental == pytest.approx(13, abs=0.5)  # table 4.1, model and test
    # the first harmonic: near the test's 2 µrad, not the thesis model's 9 µrad
    assert 0.5 < first_harmonic < 3


def test_te_is_the_quasi_static_deflection_closed_form(model, te):
    """te = (b/2 + F/k(φ))/ra with k = k̄(1 + ε cos φ): mean (F/k̄)/√(1−ε²), harmonics
    2rⁿ(F/k̄)/√(1−ε²), r = (1 − √(1−ε²))/ε; F = (load + friction of pinion and flange)/rb."""
    p = model.parameters
    value = {name: v for name, (v, _) in p.items()}
    eps, k, ra, rb = value["eps"], value["k_mesh"], value["r_ring"], value["r_pinion"]
    w_pinion = te[1].mean()
    force = (value["load"] + 2 * value["c_inertia"] * w_pinion) / rb
    root = np.sqrt(1 - eps**2)
    r = (1 - root) / eps
    static = force / k / root / ra
    assert te[0].mean() == pytest.approx((value["lash"] / 2) / ra + static, rel=1e-4)
    np.testing.assert_allclose(harmonics(te[0]), [2 * r**n * static for n in (1, 2, 3)],
                               rtol=2e-3)
