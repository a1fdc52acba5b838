"""Stored results and sweeps convert without simulating again: a result directory (``vfm simulate
--out``, a sweep's ``runs/``) to xarray and to python-control's TimeResponseData, a sweep table to
xarray; sweeps run on a given dask client (left open) and under a user's controller."""

import math

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.results import files
from vfm_analysis.studies import sweep

xr = pytest.importorskip("xarray")
PAPER = paper()


def _same_attrs(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)


def test_a_stored_result_gives_the_runs_xarray_and_time_response(tmp_path, cli):
    """`vfm simulate --out` then load_result: the same Dataset and TimeResponseData as the run itself."""
    code, _, _ = cli("simulate", "--case", "proposed", "--t-end", "0.05", "--out", tmp_path / "r")
    assert code == 0
    run = simulate("proposed", PAPER, t_end=0.05)
    stored = files.load_result(tmp_path / "r")
    got, want = stored.to_xarray(), run.to_xarray()
    xr.testing.assert_equal(got, want)
    _same_attrs(got.attrs, want.attrs)
    for name in want.variables:
        assert got[name].attrs == want[name].attrs
    resp, ref = stored.to_timeresponse(), run.to_timeresponse()
    assert resp.output_labels == ["theta", "r", "w_L"] and resp.input_labels == ["tau", "u_m", "u_L"]
    assert resp.state_labels == ref.state_labels and resp.sysname == "proposed_nonlinear_10"
    np.testing.assert_array_equal(resp.outputs, ref.outputs)
    np.testing.assert_array_equal(resp.states, ref.states)
    np.testing.assert_array_equal(resp.inputs, ref.inputs)
    back = stored
    assert back.funnel_held == run.funnel_held and back.first_crossing == run.first_crossing
    assert (back.status, back.steps, back.dt, back.intervals) == (run.status, run.steps, run.dt, run.intervals)


def test_a_stored_partial_result_keeps_its_undecided_funnels(tmp_path):
    """A breached run: first crossing and undecided funnels come back as they were (None, not 0)."""
    p = PAPER.replace(performance={"lambda1_0": 0.21, "l1": 40.0})
    run = simulate("proposed", p, t_end=0.5)
    assert run.status == "funnel_breach" and None in run.funnel_held
    files.save_result(run, tmp_path / "b")
    back = files.load_result(tmp_path / "b")
    assert back.funnel_held == run.funnel_held
    assert back.first_crossing == run.first_crossing and back.stop_time == run.stop_time


def _grid_spec(**head):
    return sweep.parse_spec({
        "sweep": {"case": "open", "metrics": ["funnel_held", "final_errors"], **head},
        "fixed": {"numerics": {"t_end": 0.02}},
        "grid": {"plant.M": [0.1, 0.2], "plant.rho": [0.08, 0.09, 0.1]},
    })


def _damper(t, m):
    return {"tau": -20.0 * m["theta_t"]}


def test_a_sweep_over_a_users_controller_and_its_stored_runs(tmp_path):
    spec = _grid_spec(save_runs=True).with_controller(_damper)
    assert spec.case == "_damper"
    assert spec.canonical()["controller"].endswith("._damper")
    sweep.run(spec, tmp_path / "s", serial=True, progress=False, log=None)
    stored = sweep.load(tmp_path / "s")
    table = stored.table
    assert set(table["case"]) == {"_damper"} and set(table["status"]) == {"completed"}
    for i in (0, 4):
        values = spec.assignments()[i]
        p = PAPER.replace(plant={"M": values["plant.M"], "rho": values["plant.rho"]}, numerics={"t_end": 0.02})
        direct = simulate(_damper, p)
        # The table keeps 12 significant digits; the user's controller ran, not the open loop (below).
        assert table["final_e1"][i] == pytest.approx(float(direct.e[0, -1]), rel=1e-11, abs=0)
        resp = stored.result(i).to_timeresponse()
        np.testing.assert_array_equal(resp.outputs[2], direct.w_L)
        open_loop = simulate("open", p)
        assert abs(table["final_e1"][i] - float(open_loop.e[0, -1])) > 1e-6
    with pytest.raises(ValueError, match="run 9 has no stored result"):
        stored.result(9)


def test_a_users_controller_is_refused_where_a_metric_needs_a_paper_law():
    spec = sweep.parse_spec({"sweep": {"case": "pid", "metrics": ["spectral_abscissa"]},
                             "grid": {"plant.M": [0.1]}})
    with pytest.raises(ValueError, match="metric spectral_abscissa is defined for the paper's cases"):
        spec.with_controller(_damper)

    def pid(t, m):
        return {}

    with pytest.raises(ValueError, match="controller name 'pid' is a paper case's"):
        _grid_spec().with_controller(pid)
    with pytest.raises(ValueError, match="for a paper case use with_case"):
        _grid_spec().with_controller("proposed")


def test_sweep_tables_to_xarray(tmp_path):
    """Table.to_xarray along run; Sweep.to_xarray on the grid's axes, each cell the row of its values."""
    spec = _grid_spec()
    sweep.run(spec, tmp_path / "g", serial=True, progress=False, log=None)
    stored = sweep.load(tmp_path / "g")
    table = stored.table
    flat = table.to_xarray()
    assert flat["final_e3"].dims == ("run",)
    np.testing.assert_array_equal(flat["run"].values, table["run"])
    for name in table.columns[1:]:
        np.testing.assert_array_equal(flat[name].values, table[name])
    np.testing.assert_array_equal(flat["funnel_held_undecided"].values, table.undecided["funnel_held"])
    grid = stored.to_xarray()
    assert grid["final_e3"].dims == ("plant.M", "plant.rho")
    assert grid["plant.rho"].values.tolist() == [0.08, 0.09, 0.1]
    for i in range(len(table)):
        cell = grid.sel({"plant.M": table["plant.M"][i], "plant.rho": table["plant.rho"][i]})
        assert int(cell["run"]) == table["run"][i]
        assert float(cell["final_e3"]) == table["final_e3"][i]
        assert str(cell["status"].values) == table["status"][i]
    assert grid.attrs["case"] == "open"


def test_sweep_tables_to_xarray_leave_missing_runs_empty(tmp_path):
    """An unfinished grid sweep: the cells of the runs not done are NaN, -1 and undecided."""
    spec = _grid_spec()
    sweep.run(spec, tmp_path / "g", serial=True, progress=False, log=None)
    table_path = tmp_path / "g" / "runs.csv"
    lines = table_path.read_text().splitlines(keepends=True)
    table_path.write_text("".join(lines[:-2]))  # the last two runs are missing
    grid = sweep.load(tmp_path / "g").to_xarray()
    assert int(grid["run"].values.reshape(-1)[-1]) == -1
    assert math.isnan(float(grid["final_e1"].values.reshape(-1)[-1]))
    assert bool(grid["funnel_held_undecided"].values.reshape(-1)[-1])
    assert not math.isnan(float(grid["final_e1"].values.reshape(-1)[0]))


def test_sweep_runs_on_a_given_client_and_leaves_it_open(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = _grid_spec()
    sweep.run(spec, tmp_path / "serial", serial=True, progress=False, log=None)
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=":0") as client:
        out = sweep.run(spec, tmp_path / "given", client=client, progress=False, log=None)
        assert client.status == "running"  # not closed by the sweep
        assert out.executor.startswith("the given dask client")
        assert client.submit(lambda: 41 + 1).result() == 42  # and still usable
        with pytest.raises(ValueError, match="drop scheduler, workers and serial=True"):
            sweep.run(spec, tmp_path / "x", client=client, workers=2, progress=False, log=None)
        mine = spec.with_controller(_damper)
        sweep.run(mine, tmp_path / "mine", client=client, progress=False, log=None)
        assert client.status == "running"
    assert (tmp_path / "given" / "runs.csv").read_bytes() == (tmp_path / "serial" / "runs.csv").read_bytes()
    assert set(sweep.read_table(tmp_path / "mine" / "runs.csv")["case"]) == {"_damper"}
    with pytest.raises(ValueError, match="client must be a distributed.Client, got str"):
        sweep.run(spec, tmp_path / "y", client="tcp://localhost:1", progress=False, log=None)


def test_resuming_a_user_controller_sweep_checks_the_controller(tmp_path):
    spec = _grid_spec().with_controller(_damper)
    sweep.run(spec, tmp_path / "s", serial=True, progress=False, log=None)

    def other(t, m):
        return {}

    with pytest.raises(ValueError, match="holds a sweep of a different spec .*differs in: case, controller"):
        sweep.run(_grid_spec().with_controller(other), tmp_path / "s", resume=True, serial=True, progress=False,
                  log=None)
    with pytest.raises(ValueError, match="holds a sweep of a different spec"):
        sweep.run(_grid_spec(), tmp_path / "s", resume=True, serial=True, progress=False, log=None)
    again = sweep.run(spec, tmp_path / "s", resume=True, serial=True, progress=False, log=None)
    assert again.ran == () and again.reused == 6
