"""``ptmc modes`` output: the f_n column (|λ|/2π), --units, --max-modes, shapes without
-0.0000 and the mode-shape plot."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import ptmc
from ptmc import cli
from ptmc.analysis import node_shapes
from ptmc.runtime.modal_report import shape_component

from support import STDLIB, run_ptmc

THREE_DOF = STDLIB / "seed000_manual_3dof.ptm"  # non-proportional damping: f_n ≠ f

# a symmetric free chain J-k-J-k-J: mode 2 is (1, 0, -1) with its middle zero to rounding
CHAIN = """\
inertia a J = 1 kg*m^2
inertia b J = 1 kg*m^2
inertia c J = 1 kg*m^2
shaft s1 a -- b k = 1000 N*m/rad
shaft s2 b -- c k = 1000 N*m/rad
free a
"""


def _rows(stdout: str) -> list[list[str]]:
    return [line.split() for line in stdout.splitlines()[2:]]


def test_the_table_gives_f_n_beside_f_and_f_d():
    result = run_ptmc("modes", THREE_DOF)
    assert result.returncode == 0, result.stderr
    header = result.stdout.splitlines()[1]
    assert header.split()[:9] == ["mode", "f", "[Hz]", "f_n", "[Hz]", "f_d", "[Hz]", "zeta",
                                  "shape"]
    modes = ptmc.load(str(THREE_DOF)).modes()
    for row, m in zip(_rows(result.stdout), modes, strict=True):
        f, fn, fd = (float(x) for x in row[1:4])
        assert f == pytest.approx(m.frequency_hz, rel=1e-5)
        assert fn == pytest.approx(m.natural_frequency_hz, rel=1e-5)
        assert fd == pytest.approx(m.damped_frequency_hz, rel=1e-5)
    # non-proportional damping: |λ|/2π of mode 2 differs from the undamped f by ~1 %
    assert modes[1].natural_frequency_hz / modes[1].frequency_hz == pytest.approx(1.01146,
                                                                                  rel=1e-4)


def test_units_rpm_and_cpm_are_sixty_times_hz():
    hz = _rows(run_ptmc("modes", THREE_DOF).stdout)
    for unit in ("rpm", "cpm"):
        result = run_ptmc("modes", THREE_DOF, "--units", unit)
        assert f"f [{unit}]" in result.stdout and f"f_d [{unit}]" in result.stdout
        for a, b in zip(hz, _rows(result.stdout), strict=True):
            for k in (1, 2, 3):
                assert float(b[k]) == pytest.approx(60 * float(a[k]), rel=1e-5)
            assert a[4:] == b[4:]  # zeta and shape unchanged
    assert run_ptmc("modes", THREE_DOF, "--units", "rad").returncode == 2


def test_max_modes_in_text_and_json():
    result = run_ptmc("modes", THREE_DOF, "--max-modes", "2")
    assert result.returncode == 0
    assert "first 2 modes shown" in result.stdout.splitlines()[0]
    assert [r[0] for r in _rows(result.stdout)] == ["1", "2"]
    doc = json.loads(run_ptmc("modes", THREE_DOF, "--max-modes", "1", "--json").stdout)
    assert [m["index"] for m in doc["modes"]] == [1]
    many = run_ptmc("modes", THREE_DOF, "--max-modes", "10")
    assert len(_rows(many.stdout)) == 3 and "shown" not in many.stdout
    bad = run_ptmc("modes", THREE_DOF, "--max-modes", "0")
    assert bad.returncode == 2 and "--max-modes must be a positive integer" in bad.stderr


def test_no_negative_zero_in_shapes(write_model):
    path = write_model(CHAIN)
    (_, middle, _) = ptmc.load(str(path)).modes()
    assert abs(middle.shape["b"]) < 1e-12
    result = run_ptmc("modes", path)
    assert "-0.0000" not in result.stdout
    assert _rows(result.stdout)[1][-3:] == ["+1.0000", "+0.0000", "-1.0000"]
    assert shape_component(-1e-17) == "+0.0000" and shape_component(-0.00006) == "-0.0001"
    assert shape_component(0.0) == "+0.0000" and shape_component(-1.0) == "-1.0000"


def test_node_shapes_follow_the_constraints():
    """at_shift_planetary, state first: the eliminated carrier moves as (sun + ρ·ring)/(1+ρ)
    with the ring braked, ρ = zr/zs."""
    model = ptmc.load("stdlib:at_shift_planetary")
    modes = model.modes("first")
    nodes, shapes = node_shapes(model, "first", modes)
    assert nodes == ["engine", "sun", "carrier", "ring", "vehicle"]
    zs, zr = (float(model.system.element("gearset").attrs[k]) for k in ("zs", "zr"))
    rho = zr / zs
    for m, row in zip(modes, shapes, strict=True):
        assert np.max(np.abs(row)) == pytest.approx(1.0)
        assert row[3] == 0.0  # the ring is braked
        assert row[2] == pytest.approx(row[1] / (1 + rho), rel=1e-12, abs=1e-15)
        ratio = m.shape["engine"] / m.shape["sun"]
        assert row[0] / row[1] == pytest.approx(ratio, rel=1e-12)


def test_mode_shape_plot(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "shapes.png"
    result = run_ptmc("modes", "stdlib:seed001_ptu", "--state", "disconnected", "--plot", out)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.image import imread
    height, width = imread(out).shape[:2]
    assert height > width  # one panel per mode, stacked
    assert not list(tmp_path.glob("*.tmp*"))


def test_plot_without_matplotlib_is_a_usage_error(tmp_path, monkeypatch, capsys):
    import sys
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    status = cli.main(["modes", str(THREE_DOF), "--plot", str(tmp_path / "m.png")])
    assert status == 2
    assert "plotting needs matplotlib" in capsys.readouterr().err
    assert not (tmp_path / "m.png").exists()


def test_a_plot_into_a_missing_folder_fails_before_the_analysis(tmp_path):
    result = run_ptmc("modes", THREE_DOF, "--plot", tmp_path / "nope" / "m.png")
    assert result.returncode == 1
    assert "could not write" in result.stderr and result.stdout == ""


def test_frequencies_in_the_table_are_the_closed_form(write_model):
    """Two inertias on a shaft, free: ω² = k(1/J1 + 1/J2), ζ = c·√(1/J1+1/J2)/(2√k)."""
    path = write_model("inertia a J = 2 kg*m^2\ninertia b J = 3 kg*m^2\n"
                       "shaft s a -- b k = 6000 N*m/rad, c = 4 N*m*s/rad\nfree a\n")
    inv = 1 / 2 + 1 / 3
    w = math.sqrt(6000 * inv)
    zeta = 4 * inv / (2 * w)
    row = _rows(run_ptmc("modes", path).stdout)[1]
    # six significant digits printed
    assert float(row[1]) == pytest.approx(w / (2 * math.pi), rel=5e-6)
    assert float(row[2]) == pytest.approx(w / (2 * math.pi), rel=5e-6)
    assert float(row[3]) == pytest.approx(w * math.sqrt(1 - zeta**2) / (2 * math.pi),
                                          rel=5e-6)
    assert float(row[4]) == pytest.approx(zeta, rel=1e-4)
