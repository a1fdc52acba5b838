"""Exact output sampling: the samples are at k * t_end / n_samples, the last one at t_end.

The references are the requested numbers themselves (t_end, the rate) and a
second, shorter run: the state at t = 2 s of a 4 s run must be the final
state of a 2 s run on the same grid and step, which holds only if the last
sample is the state at t_end.
"""

import json

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.results.files import save_result

# Sample times come from linspace (the end point exact, the others within a few ulps of
# k * interval): 4 ulps of 4 s is 3.6e-15 s, so 1e-14 s bounds the spacing error.
ULPS = 1e-14


def test_automatic_step_samples_at_the_requested_rate_up_to_t_end():
    # N = 40: the automatic step (80 % of the stability bound, 8.06e-5 s) does not divide 1 ms;
    # before the fix the output was at 1/(12 dt) = 1034 Hz and the last sample at 3.99936 s.
    res = simulate("proposed", paper(), intervals=40, t_end=4.0, sample_rate=1000.0)
    assert res.status == "completed"
    assert res.t[-1] == 4.0
    assert res.t.size == 4001
    np.testing.assert_allclose(np.diff(res.t), 1e-3, rtol=0, atol=ULPS)
    assert res.sample_rate == 1000.0
    # The step divides the sampling interval, is not above the automatic one and the run is whole steps.
    every = round(1e-3 / res.dt)
    assert abs(every * res.dt - 1e-3) < 1e-15
    assert res.dt <= 8.0621e-5
    assert res.steps * res.dt == pytest.approx(4.0, rel=1e-12)


def test_last_sample_is_the_state_at_t_end():
    long = simulate("proposed", paper(), intervals=40, t_end=4.0)
    short = simulate("proposed", paper(), intervals=40, t_end=2.0)
    assert long.dt == short.dt
    k = int(np.flatnonzero(long.t == 2.0)[0])
    assert short.t[-1] == 2.0
    # Same steps in the same order: identical to the last bit.
    assert long.theta[k] == short.theta[-1] and np.array_equal(long.w[k], short.w[-1])


def test_rate_that_does_not_divide_the_run_is_replaced_and_reported(tmp_path):
    # 1000 Hz does not divide 10.5 ms: the nearest rate that does is 10 samples / 10.5 ms.
    res = simulate("open", paper(), t_end=0.0105, sample_rate=1000.0)
    assert res.t[-1] == 0.0105 and res.t.size == 11
    assert res.sample_rate == pytest.approx(10 / 0.0105, rel=1e-15)
    summary = json.loads((save_result(res, tmp_path / "run") / "summary.json").read_text())
    assert summary["sample_rate_requested"] == 1000.0
    assert summary["sample_rate"] == pytest.approx(952.380952, rel=1e-9)
    assert summary["t_last"] == 0.0105


def test_given_step_is_shortened_to_divide_the_sampling_interval():
    # dt = 3e-4 s at 1000 Hz: 1 ms / 3e-4 s = 3.33 steps; four steps of 2.5e-4 s are taken instead.
    res = simulate("pid", paper(), dt=3e-4, t_end=0.1, sample_rate=1000.0)
    assert res.dt == pytest.approx(2.5e-4, rel=1e-12)
    assert res.steps == 400 and res.t[-1] == 0.1
    # A step that divides it is kept bit for bit (the paper's 2e-4 s).
    assert simulate("pid", paper(), t_end=0.01).dt == 2e-4


def test_run_shorter_than_one_sampling_interval_keeps_only_t0():
    res = simulate("proposed", paper(), t_end=5e-4, sample_rate=1000.0)
    assert res.t.tolist() == [0.0] and res.sample_rate is None
    assert res.steps * res.dt == pytest.approx(5e-4, rel=1e-12)


def test_cli_says_when_the_rate_was_changed(tmp_path, capsys):
    from vfm_analysis.cli import main

    assert main(["simulate", "--case", "open", "--t-end", "0.0105", "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert "sample_rate = 1000 Hz does not divide t_end = 0.0105 s; sampled at 952.380952" in err
    assert main(["simulate", "--case", "open", "--t-end", "0.01", "--out", str(tmp_path / "s")]) == 0
    assert "does not divide" not in capsys.readouterr().err
