"""Amplitude spectra (``ptmc spectrum``, ``Results.spectrum``): exact amplitudes of sines on
bins, the documented scalloping loss between bins, event rows, resampling, order spectra,
errors, and a simulated steady state against its closed-form amplitude."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

import ptmc
from ptmc.runtime.cbackend import compiler_command
from ptmc.runtime.spectrum import WINDOWS, amplitude_spectrum, find_peaks, spectrum

from support import run_ptmc

TWO_PI = 2 * math.pi
HAVE_CC = shutil.which(compiler_command()[0]) is not None

# three sines on the bins of a 2 s record (0.5 Hz resolution), far enough apart for flattop
SINES = [(12.5, 0.7, 0.3), (40.0, 2.0, -1.1), (97.5, 0.05, 2.0)]  # (Hz, amplitude, phase)


def _multisine(time: np.ndarray, offset: float = 3.0) -> np.ndarray:
    return offset + sum(a * np.sin(TWO_PI * f * time + p) for f, a, p in SINES)


def _write_csv(path, time, **columns):
    names = list(columns)
    lines = ["time," + ",".join(names)]
    lines += [",".join(repr(float(v)) for v in row)
              for row in zip(time, *columns.values(), strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("window", list(WINDOWS))
def test_sines_on_bins_give_their_amplitudes_exactly(window):
    time = np.arange(2001) * 1e-3  # 0 … 2 s: 2000 samples in [0, 2)
    result = spectrum(time, _multisine(time), window=window)
    assert result.resolution == pytest.approx(0.5, rel=1e-12)
    assert not result.resampled and result.samples == 2000
    for f, a, _ in SINES:
        k = int(round(f / result.resolution))
        assert result.x[k] == pytest.approx(f, rel=1e-12)
        assert result.amplitude[k] == pytest.approx(a, rel=1e-9, abs=0)
    assert result.amplitude[0] == pytest.approx(0.0, abs=1e-12)  # mean removed
    found = sorted((round(p.x, 9), p.amplitude) for p in result.peaks[:3])
    assert [f for f, _ in found] == [12.5, 40.0, 97.5]
    for (_, got), (_, a, _) in zip(found, SINES, strict=True):
        assert got == pytest.approx(a, rel=1e-9)


@pytest.mark.parametrize("window", list(WINDOWS))
def test_between_bins_the_loss_is_at_most_the_documented_scalloping(window):
    time = np.arange(2001) * 1e-3  # 0 … 2 s: 2000 samples in [0, 2)
    worst = 0.0
    for offset in np.linspace(0.0, 0.5, 11):
        f = (80 + offset) * 0.5  # bin 80 + offset
        a = spectrum(time, np.sin(TWO_PI * f * time), window=window).peaks[0].amplitude
        loss = 1 - a
        assert loss <= WINDOWS[window].scalloping * 1.02 + 1e-12
        worst = max(worst, loss)
    # half a bin off is the worst case, and it is what the table says
    assert worst == pytest.approx(WINDOWS[window].scalloping, rel=0.03)


def test_event_rows_are_dropped():
    time = np.arange(2001) * 1e-3  # 0 … 2 s: 2000 samples in [0, 2)
    x = _multisine(time)
    # an event at 0.3004 s: two rows (before, after), with values that are not on the sine
    t_ev = np.array([0.3004, 0.3004, 1.20005, 1.20005])
    times = np.concatenate([time, t_ev])
    values = np.concatenate([x, [99.0, -99.0, 55.0, 66.0]])
    order = np.argsort(times, kind="stable")
    with_events = spectrum(times[order], values[order], window="hann")
    plain = spectrum(time, x, window="hann")
    assert not with_events.resampled
    assert np.array_equal(with_events.amplitude, plain.amplitude)


def test_rows_off_a_uniform_grid_are_resampled_linearly():
    time = np.arange(2001) * 1e-3  # 0 … 2 s: 2000 samples in [0, 2)
    time[500] += 2e-4  # one row moved: the grid value there is interpolated
    x = np.sin(TWO_PI * 40 * time)
    result = spectrum(time, x, window="rect")
    assert result.resampled
    assert result.peaks[0].x == pytest.approx(40.0) and result.peaks[0].amplitude == \
        pytest.approx(1.0, rel=1e-3)


def test_interval_is_half_open_and_checked():
    time = np.arange(2001) * 1e-3  # rows 0 … 2 s inclusive
    x = np.sin(TWO_PI * 10 * time)
    whole = spectrum(time, x, t_from=0.5, t_to=1.5, window="rect")
    assert whole.samples == 1000 and whole.resolution == pytest.approx(1.0)
    assert whole.peaks[0].amplitude == pytest.approx(1.0, rel=1e-9)
    for kwargs, message in [({"t_from": -1.0}, "must lie within"),
                            ({"t_to": 3.0}, "must lie within"),
                            ({"t_from": 1.0, "t_to": 1.0}, "must lie within"),
                            ({"t_from": 1.0, "t_to": 1.004}, "at least 8"),
                            ({"window": "kaiser"}, "unknown window")]:
        with pytest.raises(ptmc.UsageError, match=message):
            spectrum(time, x, **kwargs)


def test_order_spectrum_of_a_run_up():
    """x = A·cos(n·θ) while the node runs up (θ = ω0 t + α t²/2): order n, amplitude A,
    whatever the speed does; cubic-spline resampling is accurate to ~1e-6 here."""
    time = np.arange(10001) * 2e-4
    w0, alpha = 2 * TWO_PI, 6 * TWO_PI  # 2 → 14 rev/s
    theta = w0 * time + alpha * time**2 / 2
    x = 1.5 * np.cos(3 * theta) + 0.25 * np.sin(7.5 * theta + 0.4)
    result = spectrum(time, x, angle=theta, reference="crank", window="hann")
    assert result.axis == "order" and result.revolutions == 16  # 16 whole revolutions
    assert result.resolution == pytest.approx(1 / 16)
    peaks = sorted((p.x, p.amplitude) for p in result.peaks[:2])
    assert peaks[0][0] == pytest.approx(3.0) and peaks[0][1] == pytest.approx(1.5, rel=1e-6)
    assert peaks[1][0] == pytest.approx(7.5) and peaks[1][1] == pytest.approx(0.25, rel=1e-5)
    # turning backwards is as good; standing still is not
    back = spectrum(time, x, angle=-theta, reference="crank", window="hann")
    assert np.allclose(back.amplitude, result.amplitude, atol=1e-12)
    with pytest.raises(ptmc.UsageError, match="not strictly monotonic"):
        spectrum(time, x, angle=np.sin(time), reference="crank")
    with pytest.raises(ptmc.UsageError, match="at least one"):
        spectrum(time, x, angle=0.1 * time, reference="crank")


def test_find_peaks_keeps_the_larger_of_close_ones():
    x = np.arange(10.0)
    a = np.array([0, 1, 0.5, 0.9, 0, 0, 3, 0, 0, 2.0])
    assert [(p.x, p.amplitude) for p in find_peaks(x, a)] == [(6, 3), (9, 2), (1, 1),
                                                              (3, 0.9)]
    assert [p.x for p in find_peaks(x, a, separation=3)] == [6, 9, 1]
    assert [p.x for p in find_peaks(x, a, count=2)] == [6, 9]
    assert find_peaks(x, np.zeros(10)) == []
    assert amplitude_spectrum(np.ones(16), "hann") == pytest.approx(np.zeros(9))


# ---- the command line -----------------------------------------------------------------------

def test_cli_json_text_csv_and_plot(tmp_path):
    time = np.arange(2001) * 1e-3  # 0 … 2 s: 2000 samples in [0, 2)
    path = _write_csv(tmp_path / "r.csv", time, **{"crank.w": _multisine(time)})
    result = run_ptmc("spectrum", path, "--column", "crank.w", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert set(doc) >= {"frequency_hz", "amplitude", "peaks", "unit"}
    assert doc["unit"] == "rad/s"
    assert set(doc["peaks"][0]) == {"frequency_hz", "amplitude"}
    assert doc["peaks"][0]["frequency_hz"] == pytest.approx(40.0)
    assert doc["peaks"][0]["amplitude"] == pytest.approx(2.0, rel=1e-9)
    text = run_ptmc("spectrum", path, "--column", "crank.w", "--peaks", "3", "--window",
                    "rect", "-o", tmp_path / "s.csv")
    assert text.returncode == 0
    lines = text.stdout.splitlines()
    assert "rect window" in lines[0] and "resolution 0.5 Hz" in lines[0]
    assert [float(x.split()[0]) for x in lines[2:]] == [40.0, 12.5, 97.5]
    table = np.loadtxt(tmp_path / "s.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "s.csv").read_text().startswith("frequency_hz,amplitude\n")
    assert table[80, 1] == pytest.approx(2.0, rel=1e-9)
    if pytest.importorskip("matplotlib"):
        png = tmp_path / "s.png"
        assert run_ptmc("spectrum", path, "--column", "crank.w", "--plot", png).returncode == 0
        assert png.read_bytes()[:4] == b"\x89PNG"


def test_cli_orders_of_a_node(tmp_path):
    time = np.arange(10001) * 2e-4
    theta = 4 * math.pi * time + 6 * math.pi * time**2
    path = _write_csv(tmp_path / "r.csv", time, **{"crank.phi": theta,
                                                     "crank.w": np.gradient(theta, time),
                                                     "wheel.tau": 1.5 * np.cos(3 * theta)})
    doc = json.loads(run_ptmc("spectrum", path, "--column", "wheel.tau", "--orders-of",
                              "crank", "--json").stdout)
    assert doc["reference"] == "crank" and doc["unit"] == "N*m"
    assert set(doc["peaks"][0]) == {"order", "amplitude"}
    assert doc["peaks"][0]["order"] == pytest.approx(3.0)
    assert doc["peaks"][0]["amplitude"] == pytest.approx(1.5, rel=1e-6)


@pytest.mark.parametrize(("args", "fragment"), [
    (["--column", "nope"], "no column 'nope'"),
    (["--column", "time"], "no column 'time'"),
    (["--column", "a.w", "--orders-of", "b"], "has neither 'b.phi' nor 'b.w'"),
    (["--column", "a.w", "--from", "5"], "must lie within"),
    (["--column", "a.w", "--window", "kaiser"], "invalid choice"),
    (["--column", "a.w", "--peaks", "0"], "--peaks must be a positive integer"),
    (["--column", "a.w", "--member", "1"], "holds a single run"),
    (["--column", "a.w", "-o", "out.txt"], "ends in .csv or .json"),
])
def test_cli_usage_errors(tmp_path, args, fragment):
    time = np.arange(1001) * 1e-3
    path = _write_csv(tmp_path / "r.csv", time, **{"a.w": np.sin(TWO_PI * 5 * time)})
    result = run_ptmc("spectrum", path, *args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr and "Traceback" not in result.stderr


def test_cli_bad_files(tmp_path):
    missing = run_ptmc("spectrum", tmp_path / "none.csv", "--column", "x")
    assert missing.returncode == 2 and "cannot read" in missing.stderr
    (tmp_path / "bad.csv").write_text("time,x\n0,1\n1,abc\n")
    bad = run_ptmc("spectrum", tmp_path / "bad.csv", "--column", "x")
    assert bad.returncode == 2 and "not a results CSV" in bad.stderr
    (tmp_path / "nohead.csv").write_text("a,b\n0,1\n")
    assert "with a 'time' column" in run_ptmc("spectrum", tmp_path / "nohead.csv",
                                              "--column", "a").stderr


def test_cli_batch_member(tmp_path):
    time = np.arange(1001) * 1e-3
    rows = ["member,time,a.w"]
    for m, amp in enumerate((1.0, 2.0)):
        rows += [f"{m},{float(t)!r},{amp * math.sin(TWO_PI * 5 * t)!r}" for t in time]
    path = tmp_path / "batch.csv"
    path.write_text("\n".join(rows) + "\n")
    assert "choose one with --member K" in run_ptmc("spectrum", path, "--column",
                                                    "a.w").stderr
    doc = json.loads(run_ptmc("spectrum", path, "--column", "a.w", "--member", "1",
                              "--json").stdout)
    assert doc["peaks"][0]["amplitude"] == pytest.approx(2.0, rel=1e-9)
    assert "holds members 0 to 1" in run_ptmc("spectrum", path, "--column", "a.w",
                                              "--member", "4").stderr


# ---- against a simulation ---------------------------------------------------------------------

SPRING_MASS = """\
param A = 3 N*m
param f = 20 Hz
inertia m1 J = 0.01 kg*m^2
inertia m2 J = 0.02 kg*m^2
shaft s m1 -- m2 k = 1e4 N*m/rad, c = 5 N*m*s/rad
shaft g m2 -- ground k = 5e3 N*m/rad, c = 5 N*m*s/rad
torque drive at m1 = A * sine(f)
"""


def _closed_form_speed_amplitude(f: float) -> float:
    """|ω2| of the 2-DOF chain under A·sin(2πft) on m1: |jω [(K − ω²M + jωC)⁻¹]₂₁|·A."""
    w = TWO_PI * f
    M = np.diag([0.01, 0.02])
    K = np.array([[1e4, -1e4], [-1e4, 1.5e4]])
    C = np.array([[5.0, -5.0], [-5.0, 10.0]])
    H = np.linalg.solve(K - w**2 * M + 1j * w * C, np.array([1.0, 0.0]))
    return abs(1j * w * H[1]) * 3.0


@pytest.mark.parametrize("backend", ["python", pytest.param("c", marks=pytest.mark.skipif(
    not HAVE_CC, reason="no C compiler"))])
def test_the_spectrum_of_a_simulated_steady_state_is_the_closed_form(write_model, backend):
    model = ptmc.load(str(write_model(SPRING_MASS)))
    # the slowest free mode decays at ~80 1/s: from 0.5 s on the transient is below 1e-17
    results = model.simulate(1.5, backend=backend, dt_out=5e-4, rtol=1e-10, atol=1e-12)
    got = results.spectrum("m2.w", t_from=0.5, t_to=1.5, window="rect")
    assert got.peaks[0].x == pytest.approx(20.0, rel=1e-12)
    assert got.peaks[0].amplitude == pytest.approx(_closed_form_speed_amplitude(20.0),
                                                   rel=1e-6)
    assert got.unit == "rad/s" and got.column == "m2.w"
    with pytest.raises(ptmc.UsageError, match="no column"):
        results.spectrum("m3.w")
    with pytest.raises(ptmc.UsageError, match="no node"):
        results.spectrum("m2.w", orders_of="m3")
