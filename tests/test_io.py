"""Result directories: exact round trips, reproducibility, atomic writes."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.model.params import load
from vfm_analysis.results import files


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
