"""The Python API's manners: short reprs, a docstring on every public method, parameter
values with units at run time, and errors that speak Python, not command-line flags."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

import ptmc
from ptmc.api import Model, StateMatrices
from ptmc.core import errors
from ptmc.runtime.modal import Mode
from ptmc.runtime.results import Results

from support import run_ptmc

MODEL = "stdlib:seed000_manual_3dof"


@pytest.fixture(scope="module")
def model() -> Model:
    return ptmc.load(MODEL)


def test_model_repr_is_one_short_line(model):
    text = repr(model)
    assert text == ("<Model 'seed000_manual_3dof': 4 nodes, 5 elements, 11 parameters, "
                    "0 probes; states: default>")


def test_results_repr_is_short_and_has_no_arrays(model):
    text = repr(model.simulate(0.5, backend="python"))
    assert text.startswith("<Results 'seed000_manual_3dof' (python backend): 501 rows, "
                           "t = 0 … 0.5 s; 13 signals (4 nodes, 5 elements, 0 probes)")
    assert "\n" not in text and "array" not in text and len(text) < 200
    batch = repr(model.simulate(0.5, backend="python", params={"k2": [500.0, 700.0]}))
    assert "batch of 2 runs" in batch and "\n" not in batch


PUBLIC = [Model, Results, StateMatrices, Mode,
          *(c for c in vars(errors).values() if isinstance(c, type)
            and issubclass(c, errors.PtmcError))]


@pytest.mark.parametrize("cls", PUBLIC, ids=lambda c: c.__name__)
def test_every_public_method_has_a_docstring(cls):
    assert (cls.__doc__ or "").strip(), cls
    missing = []
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        target = member.fget if isinstance(member, property) else getattr(member, "__func__",
                                                                          member)
        if (inspect.isfunction(target) or isinstance(member, property)) and not (
                target.__doc__ or "").strip():
            missing.append(name)
    assert not missing, f"{cls.__name__}: {missing}"


def test_every_exported_function_has_a_docstring():
    for name in ptmc.__all__:
        obj = getattr(ptmc, name)
        if callable(obj):
            assert (obj.__doc__ or "").strip(), name


def test_simulate_takes_parameter_values_with_units(model):
    with_unit = model.simulate(0.3, backend="python", params={"k2": "1500 N*m/deg"})
    si = model.simulate(0.3, backend="python", params={"k2": 1500 * 180 / math.pi})
    for name in si.columns:
        np.testing.assert_array_equal(with_unit[name], si[name])
    assert with_unit.parameters["k2"] == pytest.approx(1500 * 180 / math.pi, rel=1e-15)
    batch = model.simulate(0.3, backend="python", params={"k2": ["1500 N*m/deg", 600.0]})
    np.testing.assert_array_equal(batch.member(0)["engine.w"], si["engine.w"])


@pytest.mark.parametrize(("params", "message"), [
    ({"k2": "1 kg"}, "params['k2'] = '1 kg': 'k2' is a quantity in N*m/rad, but the value is "
                     "a quantity in kg"),
    ({"k2": "nosuch"}, "params['k2'] = 'nosuch': unknown name 'nosuch'"),
    ({"k2": object()}, "params['k2']: expected SI numbers or text with a unit"),
])
def test_run_time_parameter_errors_speak_python(model, params, message):
    with pytest.raises(ptmc.UsageError) as info:
        model.simulate(0.3, backend="python", params=params)
    assert str(info.value).startswith(message)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: ptmc.load(MODEL, {"k2": "1 kg"}), "params['k2'] = '1 kg':"),
    (lambda: ptmc.load(MODEL, {"nosuch": 1}), "params['nosuch']: the model has no parameter"),
    (lambda: ptmc.load(MODEL).simulate(0.3, method="rk4"), "give dt"),
    (lambda: ptmc.load(MODEL).simulate(-1), "t_end must be"),
    (lambda: ptmc.load(MODEL).simulate(1e9, dt_out=1e-9),
     "use a larger output interval dt_out or a shorter t_end"),
])
def test_api_errors_name_no_command_line_flag(call, message):
    with pytest.raises(ptmc.PtmcError) as info:
        call()
    text = str(info.value)
    assert message in text
    assert "--" not in text and "-p " not in text, text


def test_the_command_line_still_names_its_flags(tmp_path):
    result = run_ptmc("check", MODEL, "-p", "k2=1 kg")
    assert result.returncode == 2
    assert result.stderr.startswith("ptmc: error: -p k2=1 kg: 'k2' is a quantity in N*m/rad")
    result = run_ptmc("simulate", MODEL, "--t-end", "1e9", "--dt-out", "1e-9")
    assert result.returncode == 2 and "--dt-out" in result.stderr
