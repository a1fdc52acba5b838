"""The spillover study's execution: parallel runs equal to serial ones, reused eigenproblems, progress lines."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from helpers_loops import StandInTruth

from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover import execution as ex
from vfm_analysis.spillover.study import run

SMALL = dict(intervals=20, modes=(1, 2), patches=(2,), paper_intervals=(10, 20), observer_scales=(1.0,),
             sample_rates=(1e4,), modal_truth_modes=8, convergence_intervals=(20, 40), simulate=False,
             balanced=False, progress=False)


def test_two_workers_give_the_serial_study_in_the_serial_order():
    serial = run(workers=1, **SMALL)
    parallel = run(workers=2, **SMALL)
    assert json.dumps(parallel.as_dict()) == json.dumps(serial.as_dict())
    assert [e.name for e in parallel.designs] == [e.name for e in serial.designs]
    for a, b in zip(serial.paper, parallel.paper):
        np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)


def test_execute_keeps_the_order_of_the_tasks_whatever_their_costs():
    tasks = [lambda k=k: k * k for k in range(7)]
    assert ex.execute(tasks, workers=2, costs=[0, 5, 1, 9, 2, 0, 3]) == [k * k for k in range(7)]


def test_a_task_error_reaches_the_caller():
    def bad():
        raise ValueError("planted")

    with pytest.raises(ValueError, match="planted"):
        ex.execute([lambda: 1, bad, lambda: 3], workers=2)


class _Loop:
    """A loop whose growth rate is a planted function of eta; counts its eigenproblems."""

    def __init__(self, rate):
        self.rate = rate
        self.solved = 0

    def eigenvalues(self, truth):
        self.solved += 1
        return np.array([self.rate(truth.eta) + 10j, self.rate(truth.eta) - 10j, -1.0])


def _window(eta):
    """Stable for 1e-6 <= eta <= 2e-6 and from 1e-4 on: unstable again at 10 times the first critical value."""
    return -1.0 if 1e-6 <= eta <= 2e-6 or eta >= 1e-4 else 1.0


def test_a_warm_started_search_still_checks_ten_times_its_answer():
    warm = cr.critical_damping(_Loop(_window), StandInTruth(), "eta", guess=1.2e-6)
    assert warm.value == pytest.approx(1e-6, rel=0.11)
    assert warm.regains_instability
    monotone = _Loop(lambda eta: -1.0 if eta >= 1e-6 else 1.0)
    assert not cr.critical_damping(monotone, StandInTruth(), "eta", guess=1.2e-6).regains_instability


def test_a_known_undamped_spectrum_is_not_solved_again():
    planted = _Loop(lambda eta: -1.0 if eta >= 1e-6 else 1.0)
    plain = cr.critical_damping(planted, StandInTruth(), "eta")
    again = _Loop(planted.rate)
    known = cr.abscissa_of(again.eigenvalues(StandInTruth()))
    again.solved = 0
    reused = cr.critical_damping(again, StandInTruth(), "eta", undamped=known)
    assert (reused.value, reused.abscissa_undamped, reused.regains_instability) == \
        (plain.value, plain.abscissa_undamped, plain.regains_instability)
    assert again.solved == planted.solved - 1


def test_progress_lines_without_a_terminal_on_a_patched_clock():
    ticks = iter(range(0, 1000, 20))  # every reading of the clock is 20 s after the previous one
    stream = io.StringIO()
    with ex.Progress(True, 3, "spillover", clock=lambda: next(ticks), stream=stream) as bar:
        assert bar.mode == "lines"  # a StringIO stderr is no terminal
        for _ in range(3):
            bar.update()
    lines = stream.getvalue().splitlines()
    assert lines[-1].startswith("spillover: 3/3 done")
    assert len(lines) == 3


def test_vfm_spillover_prints_progress_lines_when_stderr_is_piped(cli, tmp_path, monkeypatch):
    monkeypatch.setattr(ex, "PROGRESS_INTERVAL", 0.0)  # a line per step: no dependence on the clock
    code, _, err = cli("spillover", "--intervals", "20", "--modes", "1", "--patches", "2", "--paper-intervals", "10",
                       "--convergence-intervals", "none", "--sample-rates", "1e4", "--modal-truth", "6",
                       "--no-simulate", "--workers", "2", "--out", tmp_path / "s")
    assert code == 0
    lines = [line for line in err.splitlines() if line.startswith("spillover: ")]
    assert len(lines) >= 3 and lines[-1].split()[1].split("/")[0] == lines[-1].split()[1].split("/")[1]
    code, _, err = cli("spillover", "--intervals", "20", "--modes", "1", "--patches", "2", "--paper-intervals", "10",
                       "--convergence-intervals", "none", "--sample-rates", "1e4", "--modal-truth", "6",
                       "--no-simulate", "--no-progress", "--out", tmp_path / "t")
    assert code == 0 and "done" not in err


def _report_files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_vfm_report_with_a_writer_in_the_background_writes_the_same_files(cli, tmp_path, monkeypatch):
    import shutil
    from pathlib import Path

    from vfm_analysis.cli import report

    data = Path(__file__).resolve().parents[1] / "reports" / "data"
    outs = {}
    for label, background in (("serial", ()), ("background", ("robustness",))):
        out = tmp_path / label
        shutil.copytree(data, out / "data")
        monkeypatch.setattr(report, "BACKGROUND", background)
        code, stdout, _ = cli("report", "--only", "performance", "robustness", "--out", out, "--no-progress")
        assert code == 0
        assert [line.split(":")[0] for line in stdout.splitlines()] == ["performance", "robustness"]
        outs[label] = _report_files(out)
    assert outs["background"] == outs["serial"]


def test_vfm_report_prints_a_line_every_few_seconds_when_stderr_is_piped(cli, tmp_path, monkeypatch):
    import shutil
    from pathlib import Path

    from vfm_analysis.cli import report

    monkeypatch.setattr(report, "HEARTBEAT_S", 0.001)  # many beats during the shortest writer: no timing dependence
    shutil.copytree(Path(__file__).resolve().parents[1] / "reports" / "data", tmp_path / "data")
    code, _, err = cli("report", "--only", "performance", "--out", tmp_path)
    assert code == 0
    assert "report performance: running" in err
    assert any(line.startswith("vfm report: performance running, ") for line in err.splitlines())


def test_vfm_sweep_prints_progress_lines_when_stderr_is_piped(cli, tmp_path, monkeypatch):
    from vfm_analysis.studies import sweep

    monkeypatch.setattr(sweep.execution, "PROGRESS_LINE_S", 0.0)  # a line per run: no dependence on the clock
    spec = tmp_path / "tiny.toml"
    spec.write_text('[sweep]\ncase = "proposed"\nruns = 3\nseed = 1\nmetrics = ["settling_time"]\n\n'
                    '[fixed.numerics]\nt_end = 0.05\n\n[distributions]\n'
                    '"plant.M" = { distribution = "uniform", relative = 0.1 }\n', encoding="utf-8")
    code, _, err = cli("sweep", spec, "--serial", "--out", tmp_path / "s")
    assert code == 0
    assert [line for line in err.splitlines() if line.startswith("sweep: done")] == \
        [f"sweep: done {k} of 3, failed 0" for k in (1, 2, 3)]
    code, _, err = cli("sweep", spec, "--serial", "--no-progress", "--out", tmp_path / "t")
    assert code == 0 and "sweep: done" not in err
