"""Sweeps on a real 2-worker Dask LocalCluster: full-factorial and listed sets, agreement
with single runs, a failing member reported with its parameters, .nc and .npz output, the
CLI with --scheduler."""

from __future__ import annotations

import numpy as np
import pytest

import ptmc
from ptmc.cli import main
from ptmc.cli_sweep import parse_grid

distributed = pytest.importorskip("distributed")
xr = pytest.importorskip("xarray")


@pytest.fixture(scope="module")
def cluster():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    yield client, cluster.scheduler_address
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def first():
    return ptmc.load("stdlib:modelica_first")


@pytest.mark.parametrize("backend", ["c", "python"])
def test_full_factorial_matches_single_runs(first, cluster, backend):
    client, _ = cluster
    grid = {"k_spring": [5e3, 1e4, 2e4], "d_damper": [5.0, 10.0]}
    result = first.sweep(grid, 0.5, dt_out=0.01, backend=backend, client=client)
    assert result.members == 6 and not result.failures
    assert result.metadata["workers"] == 2
    np.testing.assert_array_equal(result.parameters["k_spring"], [5e3, 5e3, 1e4, 1e4, 2e4, 2e4])
    np.testing.assert_array_equal(result.parameters["d_damper"], [5, 10] * 3)
    assert result.time.shape == (51,) and result.columns["spring.tau"].shape == (6, 51)
    for member in (0, 5):
        params = {k: float(v[member]) for k, v in result.parameters.items()}
        alone = first.simulate(0.5, dt_out=0.01, backend=backend, params=params)
        for name in ("inertia3.w", "spring.tau", "damper_phi_rel"):
            np.testing.assert_allclose(result.columns[name][member], alone[name],
                                       rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(result.columns["energy.dissipated"][member],
                                   alone.energies["dissipated"], rtol=1e-12, atol=1e-12)
    dataset = result.to_xarray()
    assert dataset["spring.tau"].dims == ("member", "time")
    assert dataset["spring.tau"].attrs["units"] == "N*m"
    assert dataset.coords["k_spring"].attrs["units"] == "N*m/rad"


def test_a_sweep_keeps_the_chosen_columns(first, cluster):
    client, _ = cluster
    grid = {"k_spring": [5e3, 2e4]}
    full = first.sweep(grid, 0.2, dt_out=0.01, client=client)
    part = first.sweep(grid, 0.2, dt_out=0.01, client=client,
                       columns="inertia3.w,spring.tau,energy.dissipated")
    assert list(part.columns) == ["inertia3.w", "spring.tau", "energy.dissipated"]
    for name, values in part.columns.items():
        np.testing.assert_array_equal(values, full.columns[name])
    with pytest.raises(ptmc.UsageError, match="'nothing' matches no column"):
        first.sweep(grid, 0.2, client=client, columns="nothing")


def test_a_failing_member_is_reported_and_the_rest_kept(first, cluster, tmp_path):
    client, _ = cluster
    # RK4 with dt = 1 ms is unstable for k_spring = 1e9 (omega dt ~ 22): that member diverges
    sets = [{"k_spring": 1e4}, {"k_spring": 1e9}, {"k_spring": 2e4}]
    result = first.sweep(sets, 0.2, dt_out=0.01, method="rk4", dt=1e-3, client=client)
    assert [f.member for f in result.failures] == [1]
    failure = result.failures[0]
    assert failure.parameters == {"k_spring": 1e9}
    assert "diverges" in failure.error or "not finite" in failure.error
    assert "k_spring=1e+09 N*m/rad" in failure.describe(result.units)
    assert np.isnan(result.columns["inertia3.w"][1]).all()
    assert np.isfinite(result.columns["inertia3.w"][[0, 2]]).all()
    path = tmp_path / "sweep.nc"
    result.save(path)
    with xr.open_dataset(path) as dataset:
        assert list(dataset["failed"].values) == [False, True, False]
        assert "diverges" in str(dataset["error"].values[1]) or "finite" in str(
            dataset["error"].values[1])
        np.testing.assert_array_equal(dataset["k_spring"].values, [1e4, 1e9, 2e4])


def test_cli_sweep_with_a_scheduler(cluster, tmp_path, capsys):
    _, address = cluster
    out = tmp_path / "sweep.npz"
    status = main(["sweep", "stdlib:modelica_first", "--grid", "k_spring=1e3:1e4:4",
                   "--grid", "d_damper=5,10", "--t-end", "0.2", "--scheduler", address,
                   "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert status == 0, err
    assert "8 parameter sets (8 ok, 0 failed) on 2 workers" in err
    data = np.load(out)
    np.testing.assert_array_equal(data["param.k_spring"], np.repeat([1e3, 4e3, 7e3, 1e4], 2))
    assert data["column.inertia3.w"].shape == (8, 501)
    assert not data["failed"].any()


def test_cli_failed_member_exit_status(cluster, tmp_path, capsys):
    _, address = cluster
    status = main(["sweep", "stdlib:modelica_first", "--grid", "k_spring=1e4,1e9",
                   "--t-end", "0.1", "--method", "rk4", "--dt", "1e-3", "--scheduler", address,
                   "-o", str(tmp_path / "s.npz"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 1
    assert "ptmc: error: member 1 (k_spring=1e+09 N*m/rad): " in err
    assert "(1 ok, 1 failed)" in err


def test_grid_syntax_and_units(first):
    name, values = parse_grid("k_spring=100:500:5 N*m/deg", first)
    assert name == "k_spring"
    np.testing.assert_allclose(values, np.linspace(100, 500, 5) * 180 / np.pi)
    assert parse_grid("d_damper=1,2,3", first)[1].tolist() == [1.0, 2.0, 3.0]
    for bad, message in (("nope=1,2", "no parameter 'nope'"), ("k_spring=1:2", "START:STOP"),
                         ("k_spring=1:2:0", "START:STOP"),
                         ("k_spring=1,2 kg", "but 'kg' is")):
        with pytest.raises(ptmc.UsageError, match=message):
            parse_grid(bad, first)


def test_sweep_output_must_be_nc_or_npz(tmp_path, capsys):
    assert main(["sweep", "stdlib:modelica_first", "--grid", "k_spring=1,2", "--t-end", "1",
                 "-o", str(tmp_path / "x.csv")]) == 2
    assert ".nc or .npz" in capsys.readouterr().err
