"""Report data objects: every verdict flips when the data behind it changes; committed outputs carry
no timings and are reproducible."""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vfm_analysis.studies import paper as paper_study
from vfm_analysis.studies import robustness as robustness_study
from vfm_analysis.studies.paper import SAME_SCALE, PaperReport, Row, range_verdict

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- paper reproduction


def test_range_verdict_flips_at_each_threshold():
    """Planted bug caught: the report threshold SAME_SCALE (0.3 of the axis) or the 2 % axis margin changed."""
    axis = (0.0, 1.0)
    assert range_verdict(0.0, SAME_SCALE * 1.01, axis) == "agrees"
    assert range_verdict(0.0, SAME_SCALE * 0.99, axis) == "smaller"
    assert range_verdict(0.0, SAME_SCALE * 0.99, axis, scale_check=False) == "agrees"
    assert range_verdict(0.0, 1.019, axis) == "agrees"  # inside the 2 % margin
    assert range_verdict(0.0, 1.021, axis) == "larger"
    assert range_verdict(1.5, 2.0, axis) == "differs"  # no overlap with the axis at all
    assert SAME_SCALE == 0.3  # the value the report's text states


def _report(rows):
    return PaperReport(10, 0.06, 2e-4, 4.0, 1000.0, "compensating", "law38", 9.8, (), (), tuple(rows))


def test_paper_report_verdict_counts_the_rows():
    agree = Row(7, "(b)", "theta [rad]", "axis", "range 0 .. 0.2", "agrees")
    assert _report([agree, agree]).verdict == "All 2 comparisons with the paper agree."
    larger = dataclasses.replace(agree, verdict="larger")
    report = _report([agree, larger])
    assert report.disagreements == (larger,)
    assert report.verdict.startswith("1 of 2 comparisons with the paper agree; 1 do not")


def test_settling_thresholds_are_two_percent_or_the_funnel_width():
    from vfm_analysis import paper

    p = paper()
    assert paper_study.settling_thresholds(p, (-0.2, -1.0, 0.0)) == pytest.approx(
        (0.004, 0.02, p.performance.lambda3_inf))


def test_paper_report_of_short_runs_is_consistent_with_the_runs():
    from vfm_analysis import paper, simulate

    results = {case: simulate(case, paper(), t_end=0.2) for case in paper_study.CASES}
    report = paper_study.paper_report(results)
    assert [r.case for r in report.runs] == list(paper_study.CASES)
    for run in report.runs:
        res = results[run.case]
        assert run.final_errors == tuple(float(res.e[i, -1]) for i in range(3))
        assert run.funnel_held == tuple(bool(h) for h in res.funnel_held)
    # Every row's verdict is one of the four the text defines; the funnel rows follow funnel_held.
    assert {r.verdict for r in report.rows} <= {"agrees", "smaller", "larger", "differs"}
    funnel = [r for r in report.rows if "vs +/-lambda" in r.quantity and r.panel == "(b)"]
    held = results["proposed"].funnel_held
    assert [r.verdict == "agrees" for r in funnel] == [bool(h) for h in held]


# ---------------------------------------------------------------- robustness


class _Table:
    """A minimal stand-in for a sweep table: columns of numbers."""

    def __init__(self, data, funnel_all):
        self.data = data
        self.columns = tuple(data)
        self.parameters = ("plant.M",)
        self._all = funnel_all

    def __getitem__(self, name):
        return self.data[name]

    def __len__(self):
        return len(self.data["plant.M"])

    def status_counts(self):
        return {"completed": len(self)}

    def funnel_share(self):
        return {"e1": self._all, "e2": self._all, "e3": self._all, "all": self._all}


def _tables(share_pid, share_prop, settled_prop=3):
    def table(share, settled):
        n = 4
        settling = np.array([1.0] * settled + [np.nan] * (n - settled))
        return _Table({"plant.M": np.array([0.02, 0.03, 0.04, 0.05]), "settling_e1": settling,
                       "settling_e2": settling, "settling_e3": settling,
                       "final_e1": np.array([1e-3, 2e-3, 3e-3, 4e-3]), "final_e2": np.array([1e-3] * 4),
                       "peak_v": np.array([50.0, 52.0, 55.0, 60.0])}, share)
    return {"pid": table(share_pid, 0), "proposed": table(share_prop, settled_prop)}


def test_robustness_reading_follows_the_numbers():
    report = robustness_study.robustness_report(_tables(0.0, 1.0))
    first = report.reading()[0]
    assert "100.0 % of the 4 plants, Case 2 in 0.0 % (more plants under Case 3)" in first
    flipped = robustness_study.robustness_report(_tables(1.0, 0.5)).reading()[0]
    assert "(fewer plants under Case 3)" in flipped
    assert "in 3 of 4 plants under Case 3, 0 of 4 under Case 2" in report.reading()[1]
    assert "in 1 of 4 plants under Case 3" in robustness_study.robustness_report(_tables(0.0, 1.0, 1)).reading()[1]
    assert report.voltage_spread == {"pid": 10.0, "proposed": 10.0}
    summary = report.summaries[("settling_e1", "proposed")]
    assert (summary.median, summary.finite, summary.total) == (1.0, 3, 4)


def test_correlation_against_numpy_and_undefined_cases():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    y = np.array([2.0, 1.0, 4.0, 3.0])
    # Pearson r by its definition: cov / (std std).
    dx, dy = x - x.mean(), y - y.mean()
    assert robustness_study.correlation(x, y) == pytest.approx((dx @ dy) / math.sqrt((dx @ dx) * (dy @ dy)))
    assert math.isnan(robustness_study.correlation(x, np.ones(4)))
    assert math.isnan(robustness_study.correlation(x[:2], y[:2]))


# ---------------------------------------------------------------- linear


def test_linear_report_functions():
    from vfm_analysis.linear import report as lr

    sizes = np.array([10.0, 20.0, 40.0])
    errors = np.array([[4e-2, 1e-3], [1e-2, 1e-13], [2.5e-3, 1e-14]])
    local = lr.local_orders(sizes, errors)
    assert local[0] == pytest.approx(2.0) and math.isnan(local[1])  # the second is at rounding
    assert lr.needed_size(sizes, errors[:, 0], 2.0, 2.5e-5) == pytest.approx(400.0)
    assert lr.order_label(np.nan, [1e-13, 1e-14]) == "exact to rounding"
    assert lr.order_label(np.nan, [1e-3, 1e-14]) == "at rounding"
    assert lr.order_label(1.996, [1e-3]) == "2.00"


def test_small_signal_verdict_flips_with_the_errors():
    from vfm_analysis.linear.report import LinearReport

    cv = type("CV", (), {"errors_ltv": {"theta": 0.003}, "errors_lti": {"theta": 0.016}})()
    report = LinearReport(None, {}, None, {}, (cv,), 320, 64, 200, 10, np.zeros(6))
    assert report.small_signal_verdict.startswith("the time-variation of the funnels matters more")
    cv.errors_ltv = {"theta": 0.02}
    assert report.small_signal_verdict.startswith("the nonlinearity matters as much")


# ---------------------------------------------------------------- reproducible outputs


_WRITERS = ("paper", "linear", "robustness", "spillover")


@pytest.mark.parametrize("name", _WRITERS)
def test_report_writers_contain_no_timing(name):
    """Committed reports carry no wall times: nothing in their writers measures or prints one."""
    import importlib

    source = inspect.getsource(importlib.import_module(f"vfm_analysis.reporting.{name}"))
    for marker in ("perf_counter", "time.time(", "wall_s", "wall [s]", "steps_per_second", "import time"):
        assert marker not in source, f"reporting/{name}.py: {marker}"


def test_reports_need_no_clock_in_their_numbers():
    # The core objects of the reports hold no timing field either.
    from vfm_analysis.linear.report import LinearReport
    from vfm_analysis.studies.paper import RunSummary

    for cls in (PaperReport, RunSummary, LinearReport, robustness_study.RobustnessReport):
        names = {f.name for f in dataclasses.fields(cls)}
        assert not any("wall" in n or "time_s" in n or "timing" in n for n in names), cls.__name__


def _git(*args, cwd):
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout


@pytest.mark.slow
def test_vfm_report_leaves_a_fresh_clone_clean(tmp_path):
    """`vfm report` in a fresh clone rewrites no committed file (several minutes: slow)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs the package's git checkout")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    env = {**os.environ, "PYTHONPATH": str(clone), "MPLBACKEND": "Agg"}
    run = subprocess.run([sys.executable, "-m", "vfm_analysis", "report", "--no-progress"], cwd=clone, env=env,
                         capture_output=True, text=True, timeout=3600)
    assert run.returncode == 0, run.stderr
    status = _git("status", "--porcelain", "--untracked-files=all", cwd=clone)
    assert status == "", status


def test_spectral_abscissa_has_one_meaning():
    from vfm_analysis.linear.analysis import spectral_abscissa
    from vfm_analysis.spillover import models

    assert models.spectral_abscissa is spectral_abscissa
    A = np.array([[0.0, 1.0], [-4.0, -0.2]])
    assert spectral_abscissa(np.linalg.eigvals(A)) == pytest.approx(-0.1)
    with pytest.raises(ValueError, match="eigenvalues"):
        spectral_abscissa(A)  # a matrix is refused, not read as a list of numbers


def test_benchmark_results_go_to_the_checkout_only_for_its_own_reports(tmp_path):
    from vfm_analysis.cli.bench import results_path_for
    from vfm_analysis.reporting.performance import benchmarks_dir

    assert results_path_for(None) == benchmarks_dir() / "results.json"
    assert results_path_for(benchmarks_dir().parent / "reports") == benchmarks_dir() / "results.json"
    assert results_path_for(tmp_path / "reports") == tmp_path / "reports" / "benchmark_results.json"


def test_report_into_another_folder_writes_nothing_into_the_checkout(cli, tmp_path):
    stored = ROOT / "benchmarks" / "results.json"
    before = stored.stat().st_mtime_ns
    code, out, err = cli("report", "--only", "performance", "--out", tmp_path / "reports", "--no-progress")
    assert code == 0, err
    assert (tmp_path / "reports" / "performance.md").is_file()
    assert stored.stat().st_mtime_ns == before


def test_the_performance_report_does_not_run_the_suite_by_itself():
    from vfm_analysis.reporting import performance

    with pytest.raises(ValueError, match="measure"):
        performance.write("unused", full=True, progress=False)
    source = inspect.getsource(performance)
    assert "spec_from_file_location" not in source and "run_all" not in source  # no import of benchmarks/


def _fake_run(rates, e0=(-0.2, -1.0, 0.0)):
    """A stand-in result: errors e_i(t) = e0_i exp(-rate_i t) (e3 a decaying 1e-3 sin), constant energy."""
    from types import SimpleNamespace

    from vfm_analysis import paper

    t = np.linspace(0.0, 4.0, 4001)
    e = np.vstack([e0[0] * np.exp(-rates[0] * t), e0[1] * np.exp(-rates[1] * t),
                   1e-3 * np.exp(-rates[2] * t) * np.sin(5 * t)])
    return SimpleNamespace(t=t, e=e, params=paper(), energy=np.ones_like(t))


def test_claim_verdicts_flip_with_the_settling_times():
    """The paper's claims (Case 1 does not converge; PID settles slower) follow the data both ways."""
    fast, slow = _fake_run((4.0, 4.0, 4.0)), _fake_run((1.5, 1.5, 1.5))
    rows = paper_study._claim_rows({"open": slow, "pid": slow, "proposed": fast})
    assert rows[0].verdict == "differs"  # the "unstable" Case 1 settled here
    assert [r.verdict for r in rows[1:]] == ["agrees"] * 3
    swapped = paper_study._claim_rows({"open": _fake_run((0.0, 0.0, 0.0)), "pid": fast, "proposed": slow})
    assert swapped[0].verdict == "agrees"  # not settled within 4 s
    assert [r.verdict for r in swapped[1:]] == ["differs"] * 3
