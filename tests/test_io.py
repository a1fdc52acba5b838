"""Result directories: exact round trips, reproducibility, atomic writes."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.model.params import load
from vfm_analysis.results import files
from vfm_analysis.simulation.result import SimulationResult


def _siblings(parent):
    return sorted(p.name for p in parent.iterdir())


@pytest.fixture(scope="module")
def short_run():
    # A run whose dt does not divide t_end exactly once sampled: every = 2 samples per output.
    return simulate("proposed", paper(), t_end=0.03, dt=1e-4, sample_rate=5000.0)


def test_arrays_round_trip_bit_for_bit(tmp_path, short_run):
    out = files.save_result(short_run, tmp_path / "run", argv=["vfm", "simulate"])
    stored = files.load_result(out)
    original = short_run.arrays()
    assert tuple(stored.arrays()) == files.RESULT_ARRAYS == tuple(original)
    for name, a in original.items():
        b = stored.arrays()[name]
        assert b.dtype == a.dtype and b.shape == a.shape, name
        assert b.tobytes() == a.tobytes(), name


def test_summary_is_the_result_summary_plus_provenance(tmp_path, short_run):
    out = files.save_result(short_run, tmp_path / "run", argv=["vfm", "simulate", "--case", "proposed"])
    summary = json.loads((out / "summary.json").read_text())
    expected = short_run.summary()
    for key in ("case", "status", "stop_time", "intervals", "dt", "final_errors", "max_abs_errors",
                "funnel_held", "inputs"):
        assert summary[key] == expected[key], key
    # The run's simulated time and output rate, even though they were passed as keywords.
    assert summary["t_end"] == 0.03 and summary["sample_rate"] == 5000.0
    assert summary["argv"] == ["vfm", "simulate", "--case", "proposed"]
    assert summary["version"]
    # The parameter set in the summary is the one in params.toml.
    assert summary["params"] == asdict(load(out / "params.toml"))
    # Final errors are the state minus the set point (computed here from the arrays).
    data = files.load_result(out).arrays()
    assert summary["final_errors"]["e1"] == pytest.approx(data["theta"][-1] - paper().setpoint.theta_d, abs=0)


def test_params_toml_reproduces_the_run(tmp_path, short_run):
    out = files.save_result(short_run, tmp_path / "run")
    again = simulate("proposed", load(out / "params.toml"))
    for name, a in short_run.arrays().items():
        assert again.arrays()[name].tobytes() == a.tobytes(), name


def test_run_params_resolves_an_automatic_step():
    # N = 40 on the paper's link needs a step below 2e-4 s: the automatic one must be written down.
    res = simulate("open", paper(), intervals=40, t_end=0.002)
    p = files.run_params(res)
    assert p.numerics.intervals == 40 and p.numerics.dt == res.dt < 2e-4
    again = simulate("open", p)
    assert again.w.tobytes() == res.w.tobytes()


def test_run_params_keeps_the_sampling_when_dt_was_shortened():
    # dt = 3e-4 does not divide 0.1 s: simulate shortens it; the written sample rate must still give
    # the same output interval.
    res = simulate("pid", paper(), t_end=0.1, dt=3e-4, sample_rate=1111.0)
    p = files.run_params(res)
    again = simulate("pid", p)
    assert again.t.tobytes() == res.t.tobytes()
    assert again.w.tobytes() == res.w.tobytes()


def test_failed_write_leaves_nothing(tmp_path, short_run):
    target = tmp_path / "run"
    with pytest.raises(RuntimeError):
        with files.atomic_directory(target) as tmp:
            (tmp / "result.npz").write_bytes(b"partial")
            raise RuntimeError("disk full")
    assert _siblings(tmp_path) == []


def test_interrupt_during_write_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with files.atomic_directory(tmp_path / "run") as tmp:
            (tmp / "summary.json").write_text("{}")
            raise KeyboardInterrupt
    assert _siblings(tmp_path) == []


def test_existing_directory_needs_force_and_must_be_ours(tmp_path, short_run):
    out = files.save_result(short_run, tmp_path / "run")
    before = (out / "result.npz").read_bytes()
    with pytest.raises(ValueError, match="already exists"):
        files.save_result(short_run, out)
    assert (out / "result.npz").read_bytes() == before
    files.save_result(short_run, out, force=True)
    assert _siblings(tmp_path) == ["run"]  # no leftovers of the swap

    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(ValueError, match="refusing"):
        files.save_result(short_run, foreign, force=True)
    assert (foreign / "thesis.tex").read_text() == "precious"


def test_load_rejects_an_incomplete_directory(tmp_path, short_run):
    out = files.save_result(short_run, tmp_path / "run")
    (out / "summary.json").unlink()
    with pytest.raises(ValueError, match="summary.json is missing"):
        files.load_result(out)


def test_write_text_atomic_refuses_without_force(tmp_path):
    path = files.write_text_atomic(tmp_path / "a.toml", "x = 1\n")
    with pytest.raises(ValueError, match="already exists"):
        files.write_text_atomic(path, "x = 2\n", force=False)
    assert path.read_text() == "x = 1\n"
    assert _siblings(tmp_path) == ["a.toml"]


# ------------------------------------------------- a run read back is a run


DATA = Path(__file__).parent / "data"


def _same_run(back, res) -> None:
    """``back`` is ``res`` read back: the same type, every array bit for bit, the same summary and record."""
    assert type(back) is SimulationResult
    assert tuple(back.arrays()) == tuple(res.arrays())
    for name, a in res.arrays().items():
        b = back.arrays()[name]
        assert b.dtype == a.dtype and b.shape == a.shape and b.tobytes() == a.tobytes(), name
    assert back.summary() == res.summary()
    for name in ("case", "status", "message", "stop_time", "funnel_held", "first_crossing", "dt", "intervals",
                 "steps", "integrator", "wall_s"):
        assert getattr(back, name) == getattr(res, name), name
    assert back.params == files.run_params(res)
    if res.actuation is None:
        assert back.actuation is None
    else:
        for name in ("demanded", "applied", "v_demanded", "v_applied"):
            a, b = getattr(res.actuation, name), getattr(back.actuation, name)
            assert (a is None and b is None) or a.tobytes() == b.tobytes(), name
        assert back.actuation.saturated_time == res.actuation.saturated_time
        assert (back.actuation.limits, back.actuation.delays) == (res.actuation.limits, res.actuation.delays)


def _damper(t, m):
    return {"tau": -20.0 * m["theta_t"]}


@pytest.mark.parametrize("run", [
    lambda: simulate("proposed", paper(), t_end=0.03, dt=1e-4, sample_rate=5000.0),
    lambda: simulate("proposed", paper().replace(performance={"lambda1_0": 0.21, "l1": 40.0}), t_end=0.5),
    lambda: simulate("proposed", paper().replace(actuators={"u_m_max": 5.0, "tau_delay": 4e-4}), t_end=0.05),
    lambda: simulate("proposed", paper().replace(actuators={"u_L_max": 0.1, "v_max": 3.0}), t_end=0.05),
    lambda: simulate(_damper, paper(), t_end=0.02),
], ids=["completed", "funnel_breach", "actuation", "actuation_voltage", "user_controller"])
def test_save_then_load_gives_the_same_simulation_result(tmp_path, run):
    res = run()
    if res.actuation is not None:  # the record is not trivial: something was clipped or delayed
        assert res.actuation.applied.tobytes() != res.actuation.demanded.tobytes()
    out = res.save(tmp_path / "run")
    assert out == tmp_path / "run" and sorted(p.name for p in out.iterdir()) == sorted(files.RESULT_FILES)
    back = SimulationResult.load(out)
    _same_run(back, res)
    _same_run(files.load_result(out), res)  # the function form, the same type
    again = back.save(tmp_path / "again")  # and what was read back saves the same arrays again
    assert (again / "result.npz").read_bytes() == (out / "result.npz").read_bytes()


def test_save_refuses_an_existing_directory_unless_forced(tmp_path, short_run):
    out = short_run.save(tmp_path / "run")
    with pytest.raises(ValueError, match="already exists; pass force=True"):
        short_run.save(out)
    assert short_run.save(out, force=True) == out


def test_the_output_of_vfm_simulate_loads_as_the_run(tmp_path, cli):
    code, _, err = cli("simulate", "--case", "pid", "--t-end", "0.02", "--out", tmp_path / "r")
    assert code == 0, err
    back = SimulationResult.load(tmp_path / "r")
    res = simulate("pid", paper(), t_end=0.02)
    assert type(back) is SimulationResult and back.case == "pid" and back.status == "completed"
    for name, a in res.arrays().items():
        assert back.arrays()[name].tobytes() == a.tobytes(), name
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["argv"][:2] == ["vfm", "simulate"]


@pytest.mark.parametrize("folder, missing", [("result_before_w_L", ("w_L", "dissipated")),
                                             ("result_before_dissipated", ("dissipated",))])
def test_result_folders_of_older_versions_load(folder, missing):
    """Folders written by ``vfm simulate --out`` of older versions (before w_L, before dissipated were stored).

    They were written by the code of those versions (``tests/data/README.md``), so the arrays they
    hold are an independent record: simulating their ``params.toml`` today must repeat them.
    """
    with np.load(DATA / folder / "result.npz") as npz:
        assert set(missing).isdisjoint(npz.files)
        stored = {name: npz[name] for name in npz.files}
    back = SimulationResult.load(DATA / folder)
    assert type(back) is SimulationResult and tuple(back.arrays()) == files.RESULT_ARRAYS
    np.testing.assert_array_equal(back.w_L, stored["w"][:, -1])
    assert not back.dissipated.any()  # damping did not exist then
    again = simulate(back.case, back.params)
    for name, a in stored.items():
        assert again.arrays()[name].tobytes() == a.tobytes(), name


def test_plot_draws_the_outputs_and_inputs_of_the_run(short_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vfm_analysis.plotting.result import PlotResult

    drawn = short_run.plot()
    try:
        assert isinstance(drawn, PlotResult) and len(drawn.axes) == 6
        for name in ("theta", "r", "w_L", "tau", "u_m", "u_L"):
            line = drawn[name]
            np.testing.assert_array_equal(line.get_xdata(), short_run.t)
            # Drawn in the unit of its axis label: SI, or milli- or micro- when the values are small.
            a = short_run.arrays()[name]
            scales = [f for f in (1.0, 1e3, 1e6) if np.allclose(line.get_ydata(), f * a, rtol=1e-12, atol=0)]
            assert len(scales) == 1, name
            unit = line.axes.get_ylabel().rsplit("(", 1)[1].rstrip(")")
            si = {"theta": "rad", "r": "m", "w_L": "m", "tau": "N m", "u_m": "N", "u_L": "N"}[name]
            assert unit == {1.0: "", 1e3: "m", 1e6: "µ"}[scales[0]] + si, (name, unit)
        with pytest.raises(ValueError, match="axes must hold 6 axes"):
            short_run.plot(axes=drawn.axes[:2])
    finally:
        plt.close(drawn.figure)
