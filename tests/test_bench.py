"""Smoke test of the benchmarks: the fast simulator gives the baseline's answer.

The baseline (benchmarks/baseline.py) is the same FD model written
independently: dense mass matrix, generic Lagrangian velocity terms, laws
transcribed from model.md, Radau at rtol 1e-8. No wall-clock time is asserted.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.controllers import laws
from vfm_analysis.model import fd
from vfm_analysis.simulation.kernel import _derivative

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "baseline.py"
_spec = importlib.util.spec_from_file_location("vfm_benchmarks_baseline", _PATH)
baseline = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = baseline  # its dataclasses look their module up
_spec.loader.exec_module(baseline)


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
def test_compiled_right_hand_side_matches_the_dense_lagrangian_one(case):
    p = paper().replace(initial={"w_L": 1e-4, "theta": 0.15})
    n = 9
    model = baseline.BaselineModel(case, p, n)
    grid = fd.Grid.make(p.plant, n)
    k = laws.pack_constants(p, grid)
    rng = np.random.default_rng(7)
    for _ in range(5):
        y = model.initial_state()
        y[0] += 0.05 * rng.standard_normal()
        y[1] += 0.8 + 0.1 * rng.standard_normal()
        y[2 : 2 + n] += 1e-5 * rng.standard_normal(n)
        y[2 + n : 4 + 2 * n] = 0.5 * rng.standard_normal(n + 2)
        y[4 + 2 * n :] = rng.standard_normal(3)
        t = 0.5
        dy, u = np.zeros(y.size), np.zeros(3)
        breach = _derivative(laws.CASES[case], t, y, dy, n, model.w0, k, grid.nodes, grid.weights,
                             grid.masses, np.zeros(n + 1), np.zeros(n), u)
        assert breach == 0
        expected = model.rhs(t, y)
        # Same discretisation, two implementations: agreement to rounding.
        assert np.max(np.abs(dy - expected)) <= 1e-12 * np.max(np.abs(expected))


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
def test_short_run_agrees_with_the_radau_baseline(case):
    p = paper()
    t_end = 0.3
    fast = simulate(case, p, t_end=t_end)
    slow = baseline.run(case, p, intervals=10, t_end=t_end)
    assert fast.status == "completed" and slow.status == "success"
    assert np.allclose(fast.t, slow.t, rtol=0, atol=1e-12)
    # RK4 at dt = 2e-4 against Radau at rtol 1e-8: differences far below the
    # motion (theta and r move by ~0.1, w_L by ~1e-3 in 0.3 s).
    assert np.max(np.abs(fast.theta - slow.theta)) < 1e-7
    assert np.max(np.abs(fast.r - slow.r)) < 1e-7
    assert np.max(np.abs(fast.w_L - slow.w_L)) < 1e-8
    assert np.max(np.abs(slow.w_L)) > 1e-5  # the link really moves


def _bench_run():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "run.py"
    spec = importlib.util.spec_from_file_location("vfm_benchmarks_run_test", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_command_rows_go_into_the_stored_results_in_place():
    # `vfm bench --commands` measures two rows only: they replace their stored rows (or are added, in the
    # order of ROWS), every other row and field is kept, and when they were measured is recorded.
    run = _bench_run()
    stored = {"generated": "then", "rows": [{"key": "paper_grid", "measured": 1.0},
                                            {"key": "spillover_command", "measured": 300.0},
                                            {"key": "sweep_cli", "measured": 1.6}], "scaling": {"x": 1}}
    new = [{"key": "spillover_command", "measured": 80.0}, {"key": "report_command", "measured": 170.0}]
    merged = run.merge_rows(stored, new, load_before=(0.5, 0.5, 0.5))
    assert [(r["key"], r["measured"]) for r in merged["rows"]] == [
        ("paper_grid", 1.0), ("sweep_cli", 1.6), ("spillover_command", 80.0), ("report_command", 170.0)]
    assert merged["generated"] == "then" and merged["scaling"] == {"x": 1}
    assert set(merged["rows_updated"]) == {"spillover_command", "report_command"}
    assert merged["rows_updated"]["report_command"]["load_average_before"] == [0.5, 0.5, 0.5]
    assert stored["rows"][1]["measured"] == 300.0  # the input is not modified
