"""Expression functions ``sign`` and ``mod`` and periodic tables and maps, in both backends,
with located errors for a zero-length period and a zero divisor."""

from __future__ import annotations

import csv
import io
import shutil

import numpy as np
import pytest
import sympy as sp

import ptmc
from ptmc.core.errors import ModelError
from ptmc.core.symbols import Modulo
from ptmc.runtime.cbackend import compiler_command

from support import run_ptmc

BACKENDS = ["python", pytest.param("c", marks=pytest.mark.skipif(
    shutil.which(compiler_command()[0]) is None, reason="no C compiler (set CC)"))]

MODEL = """\
model periodic
table saw = [0 deg, 0 N*m; 360 deg, 36 N*m] periodic
table wave = [90 deg, 1; 180 deg, 0; 270 deg, -1; 450 deg, 1] periodic
map   cyl = [_, 0, 1; 0 deg, 0 N*m, 10 N*m; 720 deg, 72 N*m, 82 N*m] periodic
inertia a J = 1 kg*m^2
angle drive at a = 3 rad/s * t - 7 rad
probe s  = saw(a.phi)
probe wv = wave(a.phi)
probe c  = cyl(a.phi, 0.5)
probe m  = mod(a.phi, 2*pi)
probe mn = mod(a.phi, -2*pi)
probe sg = sign(a.phi) / 2 + sign(0 N*m)
"""

T_END = 5.0


def wave(phi):
    """The 'wave' table, repeated every 360°, written out."""
    x = 90 + np.mod(np.degrees(phi) - 90, 360)
    return np.interp(x, [90, 180, 270, 450], [1, 0, -1, 1])


@pytest.fixture(params=BACKENDS)
def run(request, write_model):
    model = ptmc.load(str(write_model(MODEL)))
    return model.simulate(T_END, backend=request.param, dt_out=1e-2)


def test_periodic_tables_repeat_their_x_range(run):
    phi = run["a.phi"]
    assert phi[0] < -6.9 and phi[-1] > 7.9  # negative and several periods
    np.testing.assert_allclose(run["s"], 36 * np.mod(phi, 2 * np.pi) / (2 * np.pi),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(run["wv"], wave(phi), rtol=0, atol=1e-12)
    np.testing.assert_allclose(run["c"], 5 + 72 * np.mod(phi, 4 * np.pi) / (4 * np.pi),
                               rtol=0, atol=1e-12)
    assert run.units["s"] == "N*m" and run.units["wv"] == "1"


def test_sign_and_mod_are_floored_as_numpy(run):
    phi = run["a.phi"]
    np.testing.assert_allclose(run["m"], np.mod(phi, 2 * np.pi), rtol=0, atol=1e-12)
    np.testing.assert_allclose(run["mn"], np.mod(phi, -2 * np.pi), rtol=0, atol=1e-12)
    assert np.all(run["m"] >= 0) and np.all(run["mn"] <= 0)
    np.testing.assert_array_equal(run["sg"], np.sign(phi) / 2)


def test_backends_agree(write_model):
    if shutil.which(compiler_command()[0]) is None:
        pytest.skip("no C compiler")
    model = ptmc.load(str(write_model(MODEL)))
    py, c = (model.simulate(T_END, backend=b, dt_out=1e-2) for b in ("python", "c"))
    for name in ("s", "wv", "c", "m", "mn", "sg"):
        np.testing.assert_allclose(py[name], c[name], rtol=0, atol=1e-12)


def test_modulo_evaluates_and_differentiates():
    x, y = sp.symbols("x y")
    assert float(Modulo(-1, 3)) == 2.0 and float(Modulo(7.5, -2)) == -0.5
    assert sp.diff(Modulo(x, y), x) == 1
    assert Modulo(x, y).subs({x: 10, y: 4}) == 2


def test_a_zero_length_period_is_a_located_error(write_model):
    text = "table one = [0 deg, 1] periodic\ninertia a J = 1 kg*m^2\n"
    with pytest.raises(ModelError) as err:
        ptmc.load(str(write_model(text)))
    assert "cannot be periodic: its x values span a period of zero length" in str(err.value)
    result = run_ptmc("check", str(write_model(text)))
    assert result.returncode == 1
    assert "model.ptm:1:24: error: table 'one' cannot be periodic" in result.stderr


def test_mod_by_zero_and_wrong_dimensions_are_located(write_model):
    cases = [("probe m = mod(a.phi, 0 rad)", "model.ptm:3:22: error: mod() by zero"),
             ("probe m = mod(a.phi, 1 s)", "model.ptm:3:22: error: the arguments of mod() "
                                           "must have the same dimension"),
             ("probe m = mod(a.phi)", "model.ptm:3:11: error: mod() takes 2 arguments"),
             ("probe m = sign(a.phi, 1)", "model.ptm:3:11: error: sign() takes 1 argument")]
    for line, message in cases:
        path = write_model(f"inertia a J = 1 kg*m^2\ntorque d at a = 1 N*m\n{line}\n")
        result = run_ptmc("check", str(path))
        assert result.returncode == 1, line
        assert message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_cli_simulates_a_periodic_table_in_both_backends(write_model):
    path = write_model(MODEL)
    columns = {}
    for backend in ("python", "c"):
        if backend == "c" and shutil.which(compiler_command()[0]) is None:
            continue
        result = run_ptmc("simulate", str(path), "--t-end", "1", "--dt-out", "0.1",
                          "--backend", backend)
        assert result.returncode == 0, result.stderr
        rows = list(csv.DictReader(io.StringIO(result.stdout)))
        columns[backend] = np.array([float(r["s"]) for r in rows])
        phi = np.array([float(r["a.phi"]) for r in rows])
        np.testing.assert_allclose(columns[backend], 36 * np.mod(phi, 2 * np.pi) / (2 * np.pi),
                                   rtol=0, atol=1e-9)


def test_periodic_stays_a_name(write_model):
    model = ptmc.load(str(write_model("param periodic = 2 kg*m^2\ninertia a J = periodic\n"
                                      "torque d at a = 1 N*m\n")))
    assert model.system.nodes[0].inertia != 0
