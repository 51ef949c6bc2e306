"""The bundled launch example (stdlib vehicle_launch: engine map, clutch, gear, final drive,
differential, two LuGre tyres, a 1500 kg car, road load): 0–100 km/h with its clutch events
in both backends, its energy balance, and the differential's equal split."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command

HAS_CC = shutil.which(compiler_command()[0]) is not None


@pytest.fixture(scope="module")
def runs():
    model = ptmc.load("stdlib:vehicle_launch")
    backends = ["python"] + (["c"] if HAS_CC else [])
    return {b: model.simulate(14.0, backend=b, dt_out=0.02, rtol=1e-8, atol=1e-10)
            for b in backends}


def hundred(r) -> float:
    """The time [s] the car passes 100 km/h, interpolated between rows."""
    v = r["speed_kmh"]
    k = int(np.argmax(v >= 100.0))
    assert v[k] >= 100.0 > v[k - 1]
    return float(np.interp(100.0, v[k - 1:k + 1], r.time[k - 1:k + 1]))


def test_reaches_100_kmh_after_the_clutch_locks(runs):
    for r in runs.values():
        assert [e[1:] for e in r.events] == [("C", "free", "backward"),
                                            ("C", "backward", "stuck")]
        assert r.events[0][0] == pytest.approx(0.3, abs=1e-9)  # the capacity ramp's start
        assert 10.0 < hundred(r) < 14.0
        assert np.max(r["crank.w"]) * 30 / np.pi < 6500  # within the engine map


def test_energy_balance(runs):
    for r in runs.values():
        e = r.energies
        stored = e["kinetic"] + e["potential"]  # the engine idles at t = 0: ½·J·ω² stored
        balance = stored - stored[0] + e["dissipated"] - e["input"]
        assert np.max(np.abs(balance)) <= 1e-6 * e["input"][-1]
        assert e["dissipated.C"][-1] > 0  # the launch slip


def test_equal_tyres_split_the_drive_equally(runs):
    r = runs["python"]
    # to the integration's accuracy (rounding feeds the antisymmetric mode a little)
    scale = np.max(np.abs(r["hl.tau"]))
    np.testing.assert_allclose(r["hl.tau"], r["hr.tau"], rtol=0, atol=1e-5 * scale)
    assert scale > 300  # it carries the launch torque


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_backends_agree(runs):
    py, c = runs["python"], runs["c"]
    assert abs(py.events[1][0] - c.events[1][0]) <= 1e-6
    assert abs(hundred(py) - hundred(c)) <= 1e-4
