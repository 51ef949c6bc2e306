"""FMU export (FMI 2.0), its co-simulation interface, checked with the real fmpy:
validation, and agreement with ``ptmc simulate`` within 1e-6 of each column's range (model
exchange: tests/test_fmu_me.py).

The FMU restarts its integrator at every communication point, ``ptmc simulate`` integrates
once with dense output, so the two agree to their tolerances: both run at rtol = 1e-9
here (at the default 1e-6 they differ by up to 1.5e-4 of the range of energy.potential in
modelica_first, 5e-5 of spring.tau).
"""

from __future__ import annotations

import sys
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import ptmc
from ptmc.cli import main

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

RTOL = 1e-9


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu")
    out = {}
    for name in ("modelica_first", "modelica_coupled_clutches"):
        path = folder / f"{name}.fmu"
        assert main(["emit", f"stdlib:{name}", "--target", "fmu", "-o", str(path)]) == 0
        out[name] = path
    return out


def _column(results, name):
    if name.startswith("energy."):
        return results.energies[name.removeprefix("energy.")]
    return results[name]


@pytest.mark.parametrize("name", ["modelica_first", "modelica_coupled_clutches"])
def test_fmu_validates_and_agrees_with_simulate(fmus, name):
    path = fmus[name]
    assert validate_fmu(str(path)) == []
    t_end = {"modelica_first": 1.0, "modelica_coupled_clutches": 1.5}[name]
    model = ptmc.load(f"stdlib:{name}")
    ref = model.simulate(t_end, dt_out=t_end / 500, rtol=RTOL, atol=RTOL * 1e-3)
    got = fmpy.simulate_fmu(str(path), stop_time=t_end, output_interval=t_end / 500,
                            relative_tolerance=RTOL)
    t = got["time"]
    assert len(t) == 501 and t[-1] == pytest.approx(t_end)
    # the grid rows of ptmc's results (after an event at a grid time: the row after it)
    rows = np.array([np.nonzero(np.abs(ref.time - x) <= 1e-12)[0][-1] for x in t])
    names = got.dtype.names[1:]
    assert set(ref.columns) <= set(names)
    for column in names:
        expected = _column(ref, column)[rows]
        scale = np.ptp(expected) or 1.0
        assert np.max(np.abs(got[column] - expected)) <= 1e-6 * scale, column


def test_model_description(fmus):
    md = fmpy.read_model_description(str(fmus["modelica_first"]))
    by_name = {v.name: v for v in md.modelVariables}
    k = by_name["k_spring"]
    assert (k.causality, k.variability, float(k.start), k.unit) == (
        "parameter", "fixed", 1e4, "N*m/rad")
    assert k.description == "spring stiffness (Modelica: spring.c)"
    for name, unit in (("inertia3.w", "rad/s"), ("spring.tau", "N*m"),
                       ("damper_w_rel", "rad/s"), ("energy.dissipated", "J")):
        assert by_name[name].causality == "output" and by_name[name].unit == unit
    assert md.coSimulation is not None and md.modelExchange is not None
    with zipfile.ZipFile(fmus["modelica_first"]) as z:
        names = z.namelist()
    assert any(n.startswith("binaries/") for n in names)
    assert not any(n.endswith("fmi2Functions.h") for n in names)


def test_parameters_set_through_fmpy(fmus):
    """A parameter set by the importer changes the run as -p does (derived ones follow)."""
    model = ptmc.load("stdlib:modelica_first", {"k_spring": 2e4})
    ref = model.simulate(0.5, dt_out=0.001, rtol=RTOL, atol=RTOL * 1e-3)
    got = fmpy.simulate_fmu(str(fmus["modelica_first"]), stop_time=0.5, output_interval=0.001,
                            relative_tolerance=RTOL, start_values={"k_spring": 2e4})
    scale = np.ptp(ref["spring.tau"])
    assert np.max(np.abs(got["spring.tau"] - ref["spring.tau"])) <= 1e-6 * scale


def test_names_and_text_are_escaped_in_xml(write_model, tmp_path):
    path = write_model('model esc "a <b> & \\"c\\" ]]> d"\n'
                       'param J = 1 kg*m^2 "</ScalarVariable><x a=\'1\'>&amp;"\n'
                       "inertia a J = J\n"
                       "torque drive at a = 1 N*m\n")
    fmu = tmp_path / "esc.fmu"
    assert main(["emit", str(path), "--target", "fmu", "-o", str(fmu)]) == 0
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert root.get("description") == 'a <b> & "c" ]]> d'
    variable = root.find("ModelVariables/ScalarVariable[@name='J']")
    assert variable.get("description") == "</ScalarVariable><x a='1'>&amp;"


def test_missing_fmpy_is_a_clear_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "fmpy", None)  # import fmpy raises ImportError
    status = main(["emit", "stdlib:modelica_first", "--target", "fmu",
                   "-o", str(tmp_path / "x.fmu")])
    err = capsys.readouterr().err
    assert status == 2
    assert "fmpy" in err and "Traceback" not in err
    assert not (tmp_path / "x.fmu").exists()


def test_fmu_output_must_end_in_fmu(tmp_path, capsys):
    assert main(["emit", "stdlib:modelica_first", "--target", "fmu",
                 "-o", str(tmp_path / "x.zip")]) == 2
    assert ".fmu" in capsys.readouterr().err


INPUT_MODEL = """model inp "a rotor driven by an FMU input"
param J = 0.5 kg*m^2 "rotor"
param c = 0.2 N*m*s/rad "bearing loss"
inertia rotor J = J
damper d rotor -- ground c = c
input torque drive at rotor = 2 N*m "drive torque"
"""


def test_input_torque(write_model, tmp_path):
    """``input torque``: a constant torque in ptmc simulate (-p drive.tau=… overrides it),
    an FMU input that the importer sets at each communication point."""
    path = write_model(INPUT_MODEL)
    model = ptmc.load(str(path))
    assert model.warnings == () or not model.warnings
    ref = model.simulate(1.0, dt_out=0.5)
    assert ref["drive.tau"][-1] == 2.0
    assert ptmc.load(str(path), {"drive.tau": "4 N*m"}).simulate(1.0)["drive.tau"][-1] == 4.0
    fmu = tmp_path / "inp.fmu"
    assert main(["emit", str(path), "--target", "fmu", "-o", str(fmu)]) == 0
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    drive = by_name["drive.tau"]
    assert (drive.causality, drive.unit, float(drive.start)) == ("input", "N*m", 2.0)
    u = np.array([(0.0, 1.0), (0.5, 1.0), (0.5, -3.0), (1.0, -3.0)],
                 dtype=[("time", float), ("drive.tau", float)])
    got = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.25, input=u,
                            relative_tolerance=RTOL)
    # J w' = u - c w from rest: w = (u/c)(1 - exp(-c t/J)) while u = 1
    w_half = 5 * (1 - np.exp(-0.2 * 0.5 / 0.5))
    assert got["rotor.w"][2] == pytest.approx(w_half, rel=1e-7)
    w_end = -15 + (w_half + 15) * np.exp(-0.2 * 0.5 / 0.5)
    assert got["rotor.w"][-1] == pytest.approx(w_end, rel=1e-7)


def test_only_a_torque_is_an_input(write_model):
    path = write_model("param J = 1 kg*m^2\ninertia a J = J\ninput speed s at a = 1 rad/s\n")
    with pytest.raises(ptmc.ModelError, match="only a torque can be an input"):
        ptmc.load(str(path))
