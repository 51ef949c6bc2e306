"""The bundled models: exact matrices, closed-form frequencies, documented states."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import sympy as sp

import ptmc

from support import STDLIB, run_ptmc

SEED000 = str(STDLIB / "seed000_manual_3dof.ptm")


def _symbols(names):
    return {n: sp.Symbol(n) for n in names}


def test_seed000_matrices_match_the_seed_exactly():
    m = ptmc.load(SEED000).matrices()
    s = _symbols("J1 J2 J3 k2 k3 k4 c1 c2 c3 c4 n".split())
    J1, J2, J3, k2, k3, k4, c1, c2, c3, c4, n = s.values()
    assert m.coordinates == ("engine", "gearbox", "wheel")
    expected = {
        "M": sp.diag(J1, J2, J3),
        "K": sp.Matrix([[k2, -k2, 0], [-k2, k2 + n**2 * k3, -n * k3], [0, -n * k3, k3 + k4]]),
        "C": sp.Matrix([[c1 + c2, -c2, 0], [-c2, c2 + n**2 * c3, -n * c3],
                        [0, -n * c3, c3 + c4]]),
    }
    for name, want in expected.items():
        got = getattr(m, name)
        assert sp.simplify(sp.Matrix(got) - want) == sp.zeros(3, 3), name


def test_seed000_json_round_trips_through_sympify():
    result = run_ptmc("matrices", SEED000, "--format", "json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["model"] == "seed000_manual_3dof" and doc["state"] == "default"
    assert doc["coordinates"] == ["engine", "gearbox", "wheel"]
    names = _symbols(doc["parameters"])
    K = sp.Matrix([[sp.sympify(e, locals=names) for e in row] for row in doc["K"]])
    k2, k3, k4, n = (names[x] for x in ("k2", "k3", "k4", "n"))
    assert sp.simplify(K - sp.Matrix([[k2, -k2, 0], [-k2, k2 + n**2 * k3, -n * k3],
                                      [0, -n * k3, k3 + k4]])) == sp.zeros(3, 3)
    assert doc["parameters"]["J1"] == {"value": 0.25, "unit": "kg*m^2"}
    assert doc["parameters"]["k2"]["unit"] == "N*m/rad"
    assert doc["parameters"]["n"]["value"] == pytest.approx(1 / (2.1 * 3.9), rel=1e-15)


def test_seed000_numeric_json_evaluates_the_entries():
    result = run_ptmc("matrices", SEED000, "--format", "json", "--numeric", "-p", "k3=2e4")
    doc = json.loads(result.stdout)
    n = 1 / (2.1 * 3.9)
    assert doc["K"][1][1] == pytest.approx(600 + n**2 * 2e4, rel=1e-14)
    assert doc["K"][2][1] == pytest.approx(-n * 2e4, rel=1e-14)


def _first_closed_form():
    """modelica_first in coordinates (inertia1, inertia3): inertia2 = inertia1/10."""
    J1, J2, J3, r, k = 0.1, 2.0, 2.0, 10.0, 1e4
    j_eff = J2 + r**2 * J1  # inertia1 reflected to inertia2's coordinate
    return math.sqrt(k * (j_eff + J3) / (j_eff * J3)) / (2 * math.pi)


def test_modelica_first_modes_against_closed_form():
    result = run_ptmc("modes", STDLIB / "modelica_first.ptm", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    rigid, elastic = doc["modes"]
    assert rigid["frequency_hz"] == 0.0 and rigid["damped_frequency_hz"] is None
    assert elastic["frequency_hz"] == pytest.approx(_first_closed_form(), rel=1e-12)
    # rigid-body mode: inertia2 = inertia1/10 and inertia3 follows inertia2
    assert rigid["shape"] == pytest.approx({"inertia1": 1.0, "inertia3": 0.1}, rel=1e-9)
    # elastic mode shape from the 2x2 problem: (k/100 - w2*M1) x1 = (k/10) x3
    w2 = (2 * math.pi * elastic["frequency_hz"]) ** 2
    ratio = (1e4 / 100 - w2 * 0.12) / (1e4 / 10)
    assert elastic["shape"]["inertia1"] == 1.0
    assert elastic["shape"]["inertia3"] == pytest.approx(ratio, rel=1e-9)
    # damping: the damper d on inertia2 acts as d/100 on inertia1
    assert 0 < elastic["damping_ratio"] < 0.01


def test_ptu_states_and_fitted_frequencies():
    model = ptmc.load(str(STDLIB / "seed001_ptu.ptm"))
    assert model.states == ("connected", "disconnected")
    assert model.matrices("connected").coordinates == ("ring", "pinion", "flange")
    assert model.matrices("disconnected").coordinates == ("input", "ring", "pinion", "flange")
    free = model.modes("disconnected")
    assert free[0].rigid
    # thesis (seed 001, table 4.2): 1747.76 / 2369.93 / 3680.63 Hz; assumed values fitted
    thesis = [1747.76, 2369.93, 3680.63]
    for mode, f in zip(free[1:], thesis, strict=True):
        assert mode.frequency_hz == pytest.approx(f, rel=0.025)
    assert not any(m.rigid for m in model.modes("connected"))


def test_ptu_shaft_units_are_converted():
    model = ptmc.load(str(STDLIB / "seed001_ptu.ptm"))
    k_tube, unit = model.parameters["k_tube"]
    assert unit == "N*m/rad"
    assert k_tube == pytest.approx(1989.68 * 180 / math.pi, rel=1e-14)
    c_shaft, unit = model.parameters["c_shaft"]
    assert unit == "N*m*s/rad"
    assert c_shaft == pytest.approx(0.1 * 60 / (2 * math.pi), rel=1e-14)
    assert model.parameters["r_ring"] == (pytest.approx(0.09, rel=1e-15), "m")


def test_branched_model_splits_one_shaft_into_two():
    model = ptmc.load(str(STDLIB / "branched_locked_diff.ptm"))
    m = model.matrices()
    assert m.coordinates == ("engine", "gearbox", "wheel_left", "wheel_right")
    i = sp.Symbol("i_final")
    assert set(m.eliminated) == {"case", "left_out", "right_out"}
    for q in ("case", "left_out", "right_out"):
        assert sp.simplify(m.eliminated[q] - sp.Symbol("gearbox") / i) == 0
    k_left, k_right, k_clutch = sp.symbols("k_left k_right k_clutch")
    assert sp.simplify(m.K[1, 1] - (k_clutch + (k_left + k_right) / i**2)) == 0
    assert m.K[2, 3] == 0 and sp.simplify(m.K[1, 2] + k_left / i) == 0
    # unequal half shafts: the wheel modes differ
    shapes = [mode.shape for mode in model.modes()]
    assert len(shapes) == 4
    assert all(abs(max(s.values(), key=abs)) == 1.0 for s in shapes)


@pytest.mark.parametrize("path", sorted(STDLIB.glob("*.ptm")), ids=lambda p: p.stem)
def test_every_stdlib_model_checks_and_documents_itself(path):
    result = run_ptmc("check", path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("\n") == 1 and " ok " in result.stdout
    text = path.read_text()
    assert text.startswith("#"), "every stdlib model starts with a header comment"
    header = text.split("\nmodel ")[0].lower()
    for word in ("source:", "units:"):
        assert word in header, f"{path.name}: header comment lacks '{word}'"


def test_stdlib_prefix_loads_the_bundled_copy():
    a = ptmc.load("stdlib:seed000_manual_3dof.ptm").matrices()
    b = ptmc.load("stdlib:seed000_manual_3dof").matrices()
    assert a.K == b.K


def test_numeric_matrices_of_the_api():
    m = ptmc.load(SEED000).matrices()
    num = m.numeric()
    assert num["M"].shape == (3, 3)
    np.testing.assert_allclose(np.diag(num["M"]), [0.25, 0.015, 1.6])


def test_with_params_keeps_earlier_overrides():
    base = ptmc.load(SEED000, {"k2": 700})
    both = base.with_params({"k3": 1000})
    assert both.parameters["k2"][0] == 700 and both.parameters["k3"][0] == 1000
    assert base.parameters["k3"][0] == 12000
