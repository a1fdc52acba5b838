"""Ecosystem formats: xarray/NetCDF, python-control TimeResponseData, pandas/Parquet sweep tables, w_L in result.npz."""

from pathlib import Path

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.cli import main
from vfm_analysis.results import files
from vfm_analysis.studies import sweep

ROOT = Path(__file__).resolve().parents[1]
STORED_TABLE = ROOT / "reports" / "data" / "robustness_proposed.csv"


@pytest.fixture(scope="module")
def run():
    return simulate("proposed", paper(), t_end=0.05)


def _netcdf_engine():
    pytest.importorskip("xarray", reason="xarray missing: the formats extra is not installed")
    try:
        import netCDF4  # noqa: F401
    except ImportError:
        pytest.importorskip("h5netcdf", reason="no NetCDF engine (netCDF4 or h5netcdf): formats extra missing")
        pytest.importorskip("h5py", reason="h5netcdf needs h5py: formats extra missing")


def test_to_xarray_has_coordinates_units_and_symbols(run):
    pytest.importorskip("xarray", reason="xarray missing: the formats extra is not installed")
    ds = run.to_xarray()
    assert ds["w"].dims == ("t", "x") and ds["theta"].dims == ("t",)
    np.testing.assert_array_equal(ds["t"].values, run.t)
    np.testing.assert_array_equal(ds["x"].values, run.x)
    np.testing.assert_array_equal(ds["w"].values, run.w)
    np.testing.assert_array_equal(ds["w_L"].values, run.w[:, -1])
    assert ds["t"].attrs["units"] == "s" and ds["x"].attrs["units"] == "m"
    assert ds["tau"].attrs["units"] == "N m" and ds["theta"].attrs["symbol"] == "θ(t)"
    # Every array of result.npz is in the dataset, each with units.
    assert set(files.RESULT_ARRAYS) == set(ds.data_vars) | set(ds.coords)
    assert all("units" in ds[name].attrs for name in files.RESULT_ARRAYS)
    assert ds.attrs["case"] == "proposed" and ds.attrs["status"] == "completed"


def test_to_xarray_round_trips_through_netcdf(run, tmp_path):
    _netcdf_engine()
    import xarray as xr

    ds = run.to_xarray()
    ds.to_netcdf(tmp_path / "result.nc")
    back = xr.load_dataset(tmp_path / "result.nc")
    xr.testing.assert_identical(ds, back)
    assert back.attrs["params"] == ds.attrs["params"]


def test_cli_format_netcdf_writes_result_nc(tmp_path, capsys):
    _netcdf_engine()
    import xarray as xr

    out = tmp_path / "run"
    assert main(["simulate", "--case", "pid", "--t-end", "0.02", "--format", "netcdf", "--out", str(out)]) == 0
    ds = xr.load_dataset(out / "result.nc")
    stored = files.load_result(out)  # result.npz is still written and read
    np.testing.assert_array_equal(ds["theta"].values, stored.theta)
    np.testing.assert_array_equal(ds["w"].values, stored.w)


def test_to_timeresponse_names_the_signals_as_the_linear_models(run):
    import control as ct

    from vfm_analysis.linear import models

    resp = run.to_timeresponse()
    assert isinstance(resp, ct.TimeResponseData)
    np.testing.assert_array_equal(resp.time, run.t)
    np.testing.assert_array_equal(resp.outputs[2], run.w[:, -1])
    np.testing.assert_array_equal(resp.inputs[0], run.tau)
    sys = models.state_space("proposed", "fd", intervals=10)
    assert resp.output_labels == list(sys.output_labels)
    assert resp.input_labels == list(sys.input_labels)[:3]
    assert resp.state_labels[: len(sys.state_labels)] == list(sys.state_labels)[: len(resp.state_labels)]
    assert "$" not in resp.sysname


def test_sweep_table_to_pandas_equals_the_csv():
    pd = pytest.importorskip("pandas", reason="pandas missing: the formats extra is not installed")
    frame = sweep.read_table(STORED_TABLE).to_pandas()
    pd.testing.assert_frame_equal(frame, pd.read_csv(STORED_TABLE))


def test_sweep_table_to_parquet_round_trips(tmp_path):
    pd = pytest.importorskip("pandas", reason="pandas missing: the formats extra is not installed")
    pytest.importorskip("pyarrow", reason="pyarrow missing: the formats extra is not installed")
    table = sweep.read_table(STORED_TABLE)
    path = table.to_parquet(tmp_path / "runs.parquet")
    back = pd.read_parquet(path)
    # An undecided funnel flag is a null: Parquet reads it back as None, read_csv as NaN (the same missing value).
    back = back.astype({c: object for c in back.columns if back[c].dtype == object}).where(back.notna(), np.nan)
    pd.testing.assert_frame_equal(back, pd.read_csv(STORED_TABLE))


def test_result_npz_holds_w_L_and_older_files_are_still_read(run, tmp_path):
    out = files.save_result(run, tmp_path / "new")
    with np.load(out / "result.npz") as npz:
        assert "w_L" in npz.files
        np.testing.assert_array_equal(npz["w_L"], run.w[:, -1])
    # Files of the two previous formats (no dissipated work; before that, no w_L either): read, w_L
    # taken from w, the dissipated work 0 (damping did not exist then).
    old = tmp_path / "old"
    files.save_result(run, old)
    for dropped in (("dissipated",), ("dissipated", "w_L")):
        with np.load(old / "result.npz") as npz:
            arrays = {name: npz[name] for name in npz.files if name not in dropped}
        with open(old / "result.npz", "wb") as handle:
            np.savez(handle, **arrays)
        stored = files.load_result(old)
        assert tuple(stored.arrays()) == files.RESULT_ARRAYS
        np.testing.assert_array_equal(stored.w_L, run.w[:, -1])
        assert not stored.dissipated.any()
    # A w_L that is not the tip column is refused.
    arrays["w_L"] = run.w[:, -2]
    arrays["dissipated"] = run.dissipated
    with open(old / "result.npz", "wb") as handle:
        np.savez(handle, **{name: arrays[name] for name in files.RESULT_ARRAYS})
    with pytest.raises(ValueError, match="w_L differs"):
        files.load_result(old)


def test_a_damped_run_saves_and_reads_back_its_dissipated_work(tmp_path):
    from vfm_analysis import paper, simulate

    res = simulate("open", paper().replace(plant={"eta": 1e-4}), t_end=0.05)
    assert res.dissipated[-1] > 0  # the link's damping did work
    out = files.save_result(res, tmp_path / "damped")
    np.testing.assert_array_equal(files.load_result(out).dissipated, res.dissipated)
