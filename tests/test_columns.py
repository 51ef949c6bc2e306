"""Choosing the columns of a run (``columns=`` / ``--columns``): the results hold exactly
the columns asked for, with the values of a full run, in both backends and every method;
the parts of a row that no chosen column needs are not computed."""

from __future__ import annotations

import numpy as np
import pytest

import ptmc
from ptmc.core.constants import ROW_CONSTRAINT_FORCES, ROW_KINETIC, ROW_OUTPUTS, ROW_POTENTIAL
from ptmc.core.errors import IntegrationError, UsageError
from ptmc.runtime.columns import ALL, select_columns

from support import run_ptmc

CHAIN = """\
model chain
inertia a J = 0.01 kg*m^2
inertia b J = 0.02 kg*m^2
inertia c J = 0.01 kg*m^2
shaft s1 a -- b k = 1e4 N*m/rad, c = 1 N*m*s/rad
shaft s2 b -- c k = 2e4 N*m/rad, c = 1 N*m*s/rad
spring g c -- ground k = 1e4 N*m/rad
torque drive at a = 10 N*m * sin(2*pi*5 Hz * t)
"""


@pytest.fixture(params=["c", "python"])
def backend(request):
    return request.param


def _same_as_full(part, full) -> None:
    for name, values in part.columns.items():
        assert np.array_equal(values, full[name]), name
    for name, values in part.energies.items():
        assert np.array_equal(values, full.energies[name]), name
    assert np.array_equal(part.time, full.time)


@pytest.mark.parametrize("method", ["dopri5", "dop853", "exponential"])
def test_chosen_columns_equal_the_full_run(write_model, backend, method):
    model = ptmc.load(str(write_model(CHAIN)))
    options = dict(backend=backend, dt_out=1e-3, method=method)
    full = model.simulate(0.3, **options)
    speeds = model.simulate(0.3, columns="*.w", **options)
    assert list(speeds.columns) == ["a.w", "b.w", "c.w"] and speeds.energies == {}
    _same_as_full(speeds, full)
    some = model.simulate(0.3, columns=["s2.tau", "b.phi", "energy.dissipated",
                                        "energy.kinetic"], **options)
    assert list(some.columns) == ["b.phi", "s2.tau"]  # in the results' own order
    assert sorted(some.energies) == ["dissipated", "kinetic"]
    _same_as_full(some, full)
    assert set(speeds.speeds) == {"a", "b", "c"} and speeds.angles == {}
    assert speeds.torques == {} and list(some.torques) == ["s2"]


def test_a_model_with_events_keeps_its_event_rows(backend):
    model = ptmc.load("stdlib:modelica_coupled_clutches")
    full = model.simulate(1.5, backend=backend)
    part = model.simulate(1.5, backend=backend, columns="J1.w,clutch2.tau,energy.dissipated.*")
    assert part.events == full.events and len(part.events) > 0
    assert list(part.columns) == ["J1.w", "clutch2.tau"]
    assert sorted(part.energies) == [f"dissipated.clutch{k}" for k in (1, 2, 3)]
    _same_as_full(part, full)


def test_a_batch_keeps_the_chosen_columns(write_model, backend):
    text = CHAIN.replace("model chain", "model chain\nparam kk = 1e4 N*m/rad").replace(
        "s1 a -- b k = 1e4 N*m/rad", "s1 a -- b k = kk")
    model = ptmc.load(str(write_model(text)))
    stiffness = [5e3, 1e4, 2e4]
    full = model.simulate(0.2, backend=backend, dt_out=1e-3, params={"kk": stiffness})
    part = model.simulate(0.2, backend=backend, dt_out=1e-3, params={"kk": stiffness},
                          columns="s1.tau")
    assert list(part.columns) == ["s1.tau"] and part["s1.tau"].shape == (3, 201)
    _same_as_full(part, full)


GEARED = """\
model geared
inertia a J = 0.5 kg*m^2
inertia b J = 0.5 kg*m^2
inertia c J = 0.1 kg*m^2
inertia d J = 1 kg*m^2
shaft s1 a -- b k = 5000 N*m/rad, c = 10 N*m*s/rad
gear g b -- c ratio = -8
shaft s2 c -- d k = 1000 N*m/rad, c = 5 N*m*s/rad
torque drive at a = 10 N*m
torque load at d = -30 N*m * step(0.1 s)
"""


@pytest.mark.parametrize("method", ["dopri5", "exponential"])
def test_constraint_forces_only_for_the_outputs_that_hold_one(write_model, backend, method):
    """A gear's torque is its constraint force, solved from the accelerations; a shaft's
    torque is not: a run that keeps the shafts' torques skips that solve and gives the
    same values, one that keeps the gear's solves it."""
    model = ptmc.load(str(write_model(GEARED)))
    module = model.compiled.module
    assert [module.OUTPUTS[k] for k in module.OUTPUTS_WITH_CONSTRAINT_FORCES] == ["g.tau"]
    assert select_columns(module, "s*.tau").parts == ROW_OUTPUTS
    assert select_columns(module, "g.tau").parts == ROW_OUTPUTS | ROW_CONSTRAINT_FORCES
    options = dict(backend=backend, dt_out=1e-3, method=method)
    full = model.simulate(0.3, **options)
    assert np.max(np.abs(full["g.tau"])) > 1.0  # (the gear carries load)
    _same_as_full(model.simulate(0.3, columns="s*.tau,*.w", **options), full)
    _same_as_full(model.simulate(0.3, columns="g.tau", **options), full)


def test_the_row_parts_follow_the_columns(write_model):
    module = ptmc.load(str(write_model(CHAIN))).compiled.module
    assert select_columns(module, None) is ALL
    assert select_columns(module, "*.w,*.phi").parts == 0  # a copy of the state
    assert select_columns(module, "drive.tau").parts == ROW_OUTPUTS
    assert select_columns(module, "energy.kinetic").parts == ROW_KINETIC
    assert select_columns(module, "energy.potential").parts == ROW_POTENTIAL
    assert select_columns(module, "energy.input,energy.dissipated").parts == 0
    # exact steps take the dissipated energy from the balance with both energies
    assert select_columns(module, "energy.dissipated", "exponential").parts == (
        ROW_KINETIC | ROW_POTENTIAL)
    assert select_columns(module, "time,a.w").chosen == frozenset({"a.w"})


@pytest.mark.parametrize("columns, message", [
    ("nothing*", "'nothing\\*' matches no column \\(columns: time, a.phi, a.w"),
    ([1, "a.w"], "column names and patterns are text"),
    (" , ", "give at least one column name or pattern"),
])
def test_bad_columns_are_usage_errors(write_model, columns, message):
    model = ptmc.load(str(write_model(CHAIN)))
    with pytest.raises(UsageError, match=message):
        model.simulate(0.1, columns=columns)


def test_a_failed_run_keeps_the_chosen_columns(write_model, backend):
    text = "model m\ninertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n" \
           "shaft s a -- b k = 1 N*m/rad\ntorque d at a = 1e25 N*m\n"
    model = ptmc.load(str(write_model(text)))
    with pytest.raises(IntegrationError, match="diverges: a.w") as caught:
        model.simulate(1.0, backend=backend, method="exponential", columns="b.w")
    assert caught.value.results is None or list(caught.value.results.columns) == ["b.w"]
    model = ptmc.load(str(write_model(text.replace("1e25", "1e22"))))  # past 1e20 at 0.01 s
    with pytest.raises(IntegrationError) as caught:
        model.simulate(1.0, backend=backend, dt_out=1e-4, columns="s.tau")
    partial = caught.value.results
    assert list(partial.columns) == ["s.tau"] and len(partial.time) > 1


def test_cli_writes_the_chosen_columns(write_model):
    path = write_model(CHAIN)
    done = run_ptmc("simulate", path, "--t-end", "0.01", "--dt-out", "0.005", "--columns",
                    "a.w, s1.tau", "--backend", "python")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == "time,a.w,s1.tau" and len(lines) == 4
    done = run_ptmc("simulate", path, "--t-end", "0.01", "--columns", "a.w", "--energies",
                    "--backend", "python")
    assert done.stdout.splitlines()[0] == ("time,a.w,energy.kinetic,energy.potential,"
                                           "energy.dissipated,energy.input")
    done = run_ptmc("simulate", path, "--t-end", "0.01", "--columns", "x.w")
    assert done.returncode == 2 and "--columns: 'x.w' matches no column" in done.stderr
    assert "Traceback" not in done.stderr
    done = run_ptmc("simulate", path, "--t-end", "0.01", "--columns", "a.w", "--plot",
                    path.with_suffix(".png"), "--signals", "b.w", "-o", path.with_suffix(".csv"))
    assert done.returncode == 2
    assert "'b.w' matches no signal (signals that --columns keeps: a.w)" in done.stderr
