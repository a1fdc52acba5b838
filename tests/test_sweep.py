"""Sweeps: spec validation, sampling, rows, dask against serial, resume after a kill, CLI, report."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.cli import main
from vfm_analysis.model.params import Performance
from vfm_analysis.results.formatting import round_significant
from vfm_analysis.studies import sweep

SHORT = {"numerics": {"t_end": 0.3}}


def spec_of(case="proposed", metrics=("funnel_held", "settling_time", "final_errors"), fixed=SHORT, **tables):
    head = {"case": case, "metrics": list(metrics)}
    head.update(tables.pop("head", {}))
    return sweep.parse_spec({"sweep": head, "fixed": fixed, **tables})


def monte_carlo(runs=6, seed=11, t_end=0.3):
    return sweep.parse_spec({
        "sweep": {"case": "proposed", "runs": runs, "seed": seed,
                  "metrics": ["funnel_held", "settling_time", "peak_inputs", "final_errors", "peak_errors"]},
        "fixed": {"numerics": {"t_end": t_end}},
        "distributions": {
            "plant.M": {"distribution": "uniform", "relative": 0.2},
            "plant.EI": {"distribution": "normal", "mean": 0.2, "std": 0.01},
        },
    })


def write_spec(path: Path, runs: int, t_end: float) -> Path:
    path.write_text(f"""
[sweep]
case = "proposed"
runs = {runs}
seed = 5
metrics = ["funnel_held", "final_errors", "peak_inputs"]
[fixed.numerics]
t_end = {t_end}
[distributions]
plant.M = {{ distribution = "uniform", low = 0.024, high = 0.036 }}
plant.rho = {{ distribution = "uniform", relative = 0.2 }}
""", encoding="utf-8")
    return path


# ------------------------------------------------------------------ spec


def test_grid_runs_every_point_in_product_order():
    spec = spec_of(grid={"proposed.kp1": {"start": 20, "stop": 60, "num": 3}, "proposed": {"kd1": [5, 10]}})
    assert spec.kind == "grid" and spec.runs == 6
    points = [(a["proposed.kp1"], a["proposed.kd1"]) for a in spec.assignments()]
    assert points == [(k, d) for k in np.linspace(20, 60, 3) for d in (5.0, 10.0)]


def test_log_grid_is_geometric():
    spec = spec_of(grid={"plant.EI": {"start": 0.1, "stop": 1.0, "num": 3, "scale": "log"}})
    assert np.allclose([a["plant.EI"] for a in spec.assignments()], [0.1, math.sqrt(0.1), 1.0], rtol=1e-12)


def test_monte_carlo_samples_are_numpys_draws_per_run_in_spec_order():
    spec = monte_carlo(runs=50, seed=7)
    m, ei = [], []
    for i in range(50):  # one stream per run, the parameters in spec order, 12 significant digits
        rng = np.random.default_rng([7, i])
        m.append(float(f"{rng.uniform(0.03 * 0.8, 0.03 * 1.2):.12g}"))
        ei.append(float(f"{rng.normal(0.2, 0.01):.12g}"))
    got = spec.assignments()
    assert [a["plant.M"] for a in got] == m
    assert [a["plant.EI"] for a in got] == ei
    assert spec.with_case("pid").assignments() == got  # Case 2 and Case 3 see the same plants


def test_changing_runs_keeps_the_plants_of_the_first_runs():
    assert monte_carlo(runs=80, seed=7).assignments()[:20] == monte_carlo(runs=20, seed=7).assignments()


def test_drawn_and_ranged_values_are_written_as_they_were_run(tmp_path):
    # linspace(0.1, 0.7, 4)[1] is 0.30000000000000004 in floating point; the grid runs 0.3.
    spec = spec_of(grid={"proposed.kp1": {"start": 0.1, "stop": 0.7, "num": 4}}, metrics=("funnel_held",),
                   fixed={"numerics": {"t_end": 0.01}})
    assert spec.grid[0] == (0.1, 0.3, 0.5, 0.7)
    out = sweep.run(spec, tmp_path / "g", serial=True, progress=False, log=None)
    text = out.table.read_text()
    assert "0.30000000000000004" not in text and ",0.3," in text


@pytest.mark.parametrize("tables, message", [
    ({"grid": {"plant.betaL": [1.0]}}, "did you mean 'beta_L'"),
    ({"grid": {"plnt.M": [1.0]}}, "did you mean 'plant'"),
    ({"grid": {"M": [1.0]}}, "table.key"),
    ({"grid": {"plant.M": []}}, "non-empty"),
    ({"grid": {"plant.M": [0.1, 0.1]}}, "more than once"),
    ({"grid": {"numerics.intervals": [10.5]}}, "integer"),
    ({"grid": {"plant.M": [0.03]}, "distributions": {"plant.EI": {"distribution": "uniform", "relative": 0.1}}},
     "exactly one"),
    ({}, "exactly one"),
    ({"distributions": {"plant.M": {"distribution": "beta", "relative": 0.1}}, "head": {"runs": 3, "seed": 1}},
     "allowed: uniform, normal"),
    ({"distributions": {"plant.M": {"distribution": "normal", "mean": 0.03, "std": 0.0}},
      "head": {"runs": 3, "seed": 1}}, "std must be positive"),
    ({"distributions": {"plant.M": {"distribution": "uniform", "low": 0.04, "high": 0.02}},
      "head": {"runs": 3, "seed": 1}}, "must be below"),
    ({"distributions": {"plant.M": {"distribution": "uniform", "relative": 0.1}}, "head": {"runs": 3}},
     "sweep.seed is missing"),
    ({"grid": {"plant.M": [0.03]}, "head": {"seed": 1}}, "Monte Carlo sweeps only"),
    ({"grid": {"numerics.t_end": [0.2]}}, "both fixed and swept"),
    ({"grid": {"plant.M": [0.03]}, "head": {"metrics": ["setling_time"]}}, "did you mean 'settling_time'"),
    ({"grid": {"plant.M": [0.03]}, "head": {"case": "closed"}}, "allowed: open, pid, proposed"),
    ({"grid": {"plant.M": [0.03]}, "head": {"case": "open", "metrics": ["spectral_abscissa"]}},
     "not for case 'open'"),
    ({"grid": {"plant.M": [0.03]}, "head": {"colour": 1}}, "unknown key in [sweep]"),
])
def test_bad_specs_are_refused_in_one_line(tables, message):
    with pytest.raises(ValueError, match=".*") as info:
        spec_of(**tables)
    assert message in str(info.value) and "\n" not in str(info.value)


# --------------------------------------------------------------- metrics


def test_settling_time_of_an_exponential_decay():
    # e_i(t) = e0 exp(-t / T) leaves the band lambda_inf at T ln(e0 / lambda_inf).
    perf = Performance()
    t = np.linspace(0.0, 4.0, 4001)
    T = np.array([0.3, 0.5, 0.2])
    e0 = np.array([0.2, 1.0, 1e-3])
    e = e0[:, None] * np.exp(-t[None, :] / T[:, None])
    fake = SimpleNamespace(status="completed", t=t, e=e, params=paper())
    expected = T * np.log(e0 / np.array([perf.lambda1_inf, perf.lambda2_inf, perf.lambda3_inf]))
    got = np.array(sweep.settling_times(fake))
    assert np.all(got >= expected) and np.all(got - expected <= 1e-3 + 1e-12)  # the first sample after
    # An error still outside the band at the end has not settled; a run that stopped has no settling time.
    slow = SimpleNamespace(status="completed", t=t, e=np.full_like(e, 0.01), params=paper())
    assert all(math.isnan(v) for v in sweep.settling_times(slow))
    assert all(math.isnan(v) for v in sweep.settling_times(SimpleNamespace(status="diverged")))


def test_rows_reproduce_direct_simulations_and_record_breaches(tmp_path):
    # With kd1 = 20, kp1 = 10 lets e1 fall behind its funnel (a breach ends the run), kp1 = 40 does not.
    spec = sweep.parse_spec({"sweep": {"case": "proposed", "metrics": ["funnel_held", "final_errors", "peak_inputs"]},
                             "fixed": {"numerics": {"t_end": 1.5}, "proposed": {"kd1": 20.0}},
                             "grid": {"proposed.kp1": [10.0, 40.0]}})
    out = sweep.run(spec, tmp_path / "s", serial=True, progress=False, log=None)
    table = sweep.read_table(out.table)
    for i, kp1 in enumerate((10.0, 40.0)):
        direct = simulate("proposed", paper().replace(numerics={"t_end": 1.5}, proposed={"kp1": kp1, "kd1": 20.0}))
        assert table["status"][i] == direct.status and table["message"][i] == direct.message
        # The table holds 12 significant digits (vfm_analysis.results.formatting).
        assert table["final_e1"][i] == round_significant(direct.e[0, -1])
        assert table["final_e3"][i] == round_significant(direct.e[2, -1])
        assert table["peak_v"][i] == round_significant(np.max(np.abs(direct.v)))
        assert table["funnel_held_e1"][i] == direct.funnel_held[0]
    assert table["status"].tolist() == ["funnel_breach", "completed"]
    assert out.counts == {"completed": 1, "funnel_breach": 1} and out.failed == 1


def test_an_invalid_sample_is_a_failed_row_not_a_crash(tmp_path):
    # EI = 0.05 < h_L^2 / beta_L = 0.08: no short-circuit stiffness, refused by the parameters.
    spec = spec_of(grid={"plant.EI": [0.2, 0.05]})
    out = sweep.run(spec, tmp_path / "s", serial=True, progress=False, log=None)
    table = sweep.read_table(out.table)
    assert table["status"].tolist() == ["completed", "invalid"]
    assert "plant.EI" in table["message"][1]
    assert math.isnan(table["final_e1"][1]) and not table["funnel_held"][1]
    assert table.funnel_share()["all"] == 1.0  # the invalid row is not counted as a breach


def test_spectral_abscissa_is_that_of_the_linearised_closed_loop(tmp_path):
    linear = pytest.importorskip("vfm_analysis.linear.models")
    spec = spec_of(case="pid", grid={"pid.k1": [20.0, 30.0]}, metrics=("spectral_abscissa",))
    table = sweep.read_table(sweep.run(spec, tmp_path / "s", serial=True, progress=False, log=None).table)
    for i, k1 in enumerate((20.0, 30.0)):
        model = linear.state_space("pid", "fd", paper().replace(pid={"k1": k1}))
        assert table["spectral_abscissa"][i] == round_significant(np.max(np.linalg.eigvals(model.A).real))
    assert np.all(table["spectral_abscissa"] < 0)  # Case 2 is asymptotically stable about the set point


# ------------------------------------------------------------- execution


def test_same_spec_and_seed_give_the_same_table(tmp_path):
    spec = monte_carlo()
    a = sweep.run(spec, tmp_path / "a", serial=True, progress=False, log=None)
    b = sweep.run(monte_carlo(), tmp_path / "b", serial=True, progress=False, log=None)
    assert a.table.read_bytes() == b.table.read_bytes()


def test_local_cluster_with_two_workers_gives_the_serial_table(tmp_path):
    pytest.importorskip("distributed")
    spec = monte_carlo()
    serial = sweep.run(spec, tmp_path / "serial", serial=True, progress=False, log=None)
    parallel = sweep.run(spec, tmp_path / "dask", workers=2, progress=False, log=None)
    assert parallel.executor == "dask LocalCluster of 2 workers"
    assert parallel.table.read_bytes() == serial.table.read_bytes()
    assert len(sweep.read_table(parallel.table)) == spec.runs


def test_without_dask_the_sweep_runs_serially_and_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr("vfm_analysis.studies.sweep.execution.have_distributed", lambda: False)
    messages = []
    out = sweep.run(monte_carlo(runs=2), tmp_path / "s", serial=False, progress=False, log=messages.append)
    assert out.executor == "serial" and out.counts == {"completed": 2}
    assert len(messages) == 1 and "serially" in messages[0] and "vfm_analysis[sweep]" in messages[0]
    for options in ({"scheduler": "tcp://127.0.0.1:1"}, {"workers": 2}):
        with pytest.raises(ValueError, match="need dask.distributed"):
            sweep.run(monte_carlo(runs=2), tmp_path / "t", progress=False, log=None, **options)
    assert not (tmp_path / "t").exists()


def test_a_sweep_too_small_for_dask_runs_serially_and_says_why(tmp_path):
    messages = []
    out = sweep.run(monte_carlo(runs=2), tmp_path / "s", progress=False, log=messages.append)
    assert out.executor == "serial" and "too few for a dask cluster" in out.why_serial
    # The API names its parameter (workers=K); vfm sweep prints the option (--workers K).
    assert len(messages) == 1 and "serially" in messages[0] and "workers=K" in messages[0]


def test_resume_after_a_killed_sweep_runs_only_the_missing_runs(tmp_path):
    spec_path = write_spec(tmp_path / "spec.toml", runs=24, t_end=1.0)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "vfm_analysis", "sweep", str(spec_path), "--out", str(out),
                             "--serial", "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    table = out / sweep.TABLE_FILE
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if table.exists() and table.read_text().count("\n") >= 4:  # header + 3 rows
                break
            time.sleep(0.005)
        assert proc.poll() is None, "the sweep finished before it could be killed: " + proc.stderr.read().decode()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stderr.close()
    lines = table.read_text().splitlines()
    stored = {int(line.split(",")[0]) for line in lines[1:]}
    assert 3 <= len(stored) < 24
    with open(table, "a") as f:  # a row cut off in the middle of its write
        f.write("23,proposed,compl")

    spec = sweep.load_spec(spec_path)
    with pytest.raises(ValueError, match="resume=True"):
        sweep.run(spec, out, serial=True, progress=False, log=None)
    resumed = sweep.run(spec, out, resume=True, serial=True, progress=False, log=None)
    assert resumed.reused == len(stored)
    assert set(resumed.ran) == set(range(24)) - stored and len(resumed.ran) == 24 - len(stored)
    fresh = sweep.run(spec, tmp_path / "fresh", serial=True, progress=False, log=None)
    assert table.read_bytes() == fresh.table.read_bytes()

    other = write_spec(tmp_path / "other.toml", runs=24, t_end=0.5)
    with pytest.raises(ValueError, match="different spec"):
        sweep.run(sweep.load_spec(other), out, resume=True, serial=True, progress=False, log=None)


# -------------------------------------------------------------------- CLI


def test_cli_bad_spec_exits_2_in_one_line_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\ncase = "proposed"\n[grid]\n"plant.betaL" = [50.0]\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vfm: error:") and "did you mean 'beta_L'" in err and "\n" not in err
    assert not (tmp_path / "out").exists()
    assert main(["sweep", str(bad)]) == 2
    assert main(["sweep", "--plot", str(tmp_path), str(bad)]) == 2
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o"), "--serial", "--workers", "2"]) == 2
    assert not (tmp_path / "o").exists()


def test_cli_runs_and_plots_a_grid_and_a_monte_carlo(tmp_path, capsys):
    grid = tmp_path / "grid.toml"
    grid.write_text('[sweep]\ncase = "proposed"\nmetrics = ["funnel_held", "settling_time"]\n'
                    '[fixed.numerics]\nt_end = 0.2\n[grid]\n"proposed.kp1" = [30, 40]\n"proposed.kd1" = [10, 15]\n')
    assert main(["sweep", str(grid), "--out", str(tmp_path / "g"), "--serial", "--no-progress", "--save-runs"]) == 0
    assert "4 runs" in capsys.readouterr().out
    assert (tmp_path / "g" / "runs" / "000003" / "summary.json").is_file()
    assert main(["sweep", "--plot", str(tmp_path / "g")]) == 0
    names = {p.name for p in (tmp_path / "g" / "figures").iterdir()}
    assert {"funnel_share.png", "heatmap_settling_e1.png", "heatmap_funnel_held.png"} <= names

    mc = write_spec(tmp_path / "mc.toml", runs=4, t_end=0.2)
    assert main(["sweep", str(mc), "--out", str(tmp_path / "m"), "--serial", "--no-progress"]) == 0
    assert main(["sweep", "--plot", str(tmp_path / "m"), "--figures", str(tmp_path / "mf")]) == 0
    assert {p.name for p in (tmp_path / "mf").iterdir()} == {"funnel_share.png", "histograms.png"}


def test_cli_uses_an_existing_scheduler(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    spec_path = write_spec(tmp_path / "mc.toml", runs=4, t_end=0.2)
    assert main(["sweep", str(spec_path), "--out", str(tmp_path / "serial"), "--serial", "--no-progress"]) == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster:
        code = main(["sweep", str(spec_path), "--out", str(tmp_path / "remote"), "--scheduler",
                     cluster.scheduler_address, "--workers", "1", "--no-progress"])
    assert code == 0
    assert f"dask scheduler {cluster.scheduler_address}" in capsys.readouterr().out
    assert ((tmp_path / "remote" / "runs.csv").read_bytes() == (tmp_path / "serial" / "runs.csv").read_bytes())


# ----------------------------------------------------------------- report


def test_robustness_report_reuses_matching_tables_and_reruns_stale_ones(tmp_path, monkeypatch):
    from vfm_analysis.reporting import robustness

    configs = tmp_path / "configs"
    configs.mkdir()
    for case in robustness.CASES:
        text = robustness.SPEC_TEMPLATE.format(case=case, title=case)
        text = text.replace("runs = 200", "runs = 3").replace("t_end = 4.0", "t_end = 0.2")
        (configs / f"robustness_{case}.toml").write_text(text)
    md = robustness.write(tmp_path, progress=False)
    assert md == tmp_path / "robustness.md" and "Case 3" in md.read_text()
    assert {p.name for p in (tmp_path / "figures" / "robustness").iterdir()} >= {"funnel_share.png", "histograms.png"}
    stored = tmp_path / "data" / "robustness_proposed.csv"
    assert robustness.table_matches(sweep.read_table(stored), sweep.load_spec(configs / "robustness_proposed.toml"))

    # The tables (not the figures) are what is reused or rerun: check that step alone.
    def no_runs(*args, **kwargs):
        raise AssertionError("the stored tables should have been reused")

    specs = robustness._specs(tmp_path)
    with monkeypatch.context() as patch:
        patch.setattr(robustness.sweep, "run", no_runs)
        robustness._tables(tmp_path, specs, progress=False, full=False)
        with pytest.raises(AssertionError):
            robustness._tables(tmp_path, specs, progress=False, full=True)

    # A different seed in both specs makes the stored tables stale: they are rerun.
    for case in robustness.CASES:
        path = configs / f"robustness_{case}.toml"
        path.write_text(path.read_text().replace("seed = 2018", "seed = 2019"))
    robustness._tables(tmp_path, robustness._specs(tmp_path), progress=False, full=False)
    assert robustness.table_matches(sweep.read_table(stored), sweep.load_spec(configs / "robustness_proposed.toml"))

    pid = configs / "robustness_pid.toml"
    pid.write_text(pid.read_text().replace("runs = 3", "runs = 4"))
    with pytest.raises(ValueError, match="differ only in sweep.case"):
        robustness.write(tmp_path, progress=False)


def test_plot_writes_all_figures_or_none(tmp_path, capsys, monkeypatch):
    # A failure while drawing the second figure leaves no figure, no temporary folder and the old figures.
    mc = write_spec(tmp_path / "mc.toml", runs=4, t_end=0.2)
    assert main(["sweep", str(mc), "--out", str(tmp_path / "m"), "--serial", "--no-progress"]) == 0
    figures = tmp_path / "m" / "figures"
    figures.mkdir()
    (figures / "histograms.png").write_bytes(b"old")
    from vfm_analysis.reporting import figures as saver

    real, calls = saver.save_figure, []

    def failing(*args, **kwargs):
        calls.append(args[1])
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(*args, **kwargs)

    monkeypatch.setattr(saver, "save_figure", failing)
    assert main(["sweep", "--plot", str(tmp_path / "m")]) == 2
    assert [p.name for p in figures.iterdir()] == ["histograms.png"]
    assert (figures / "histograms.png").read_bytes() == b"old"
    assert not [p for p in (tmp_path / "m").iterdir() if p.name.startswith(".figures.")]
    monkeypatch.undo()
    assert main(["sweep", "--plot", str(tmp_path / "m")]) == 2  # histograms.png exists: one overwrite rule
    assert (figures / "histograms.png").read_bytes() == b"old"
    assert main(["sweep", "--plot", str(tmp_path / "m"), "--force"]) == 0
    assert {p.name for p in figures.iterdir()} == {"funnel_share.png", "histograms.png"}


def test_the_tables_not_in_the_paper_enter_sweep_json_only_when_set():
    """A sweep begun before [actuators], [controller] and [sensors] existed resumes: at their defaults they are
    left out of the description that resume compares; set, they are in it (and a change of them refuses the
    resume)."""
    grid = {"proposed.kp1": [20, 40]}
    base = spec_of(grid=grid).canonical()["base"]
    assert "actuators" not in base and "controller" not in base and "sensors" not in base
    limited = spec_of(grid=grid, fixed={**SHORT, "actuators": {"tau_max": 5.0}}).canonical()["base"]
    assert limited["actuators"]["tau_max"] == 5.0 and "controller" not in limited
    nominal = spec_of(grid=grid, fixed={**SHORT, "controller": {"rho": 0.2}}).canonical()["base"]
    assert nominal["controller"]["rho"] == 0.2
    noisy = spec_of(grid=grid, fixed={**SHORT, "sensors": {"theta_std": 1e-3}}).canonical()["base"]
    assert noisy["sensors"]["theta_std"] == 1e-3 and "actuators" not in noisy


def _forked_start(tmp_path, mode):
    pytest.importorskip("distributed")
    if not sys.platform.startswith("linux"):
        pytest.skip("local workers are forked on Linux only")
    script = Path(__file__).resolve().parent / "forked_start.py"
    # A generous bound, not a timing: without the fixes below the sweep never ends.
    proc = subprocess.run([sys.executable, str(script), mode, str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_forked_workers_that_never_report_are_started_again_and_the_sweep_completes(tmp_path):
    # A forked worker that never reports (one that inherited a held lock) stalled the LocalCluster's start
    # for ever: the start is bounded, and the workers are started again with the configured method.
    got = _forked_start(tmp_path, "never-report")
    assert got["same_table"] and got["executor"] == "dask LocalCluster of 2 workers"
    assert len(got["messages"]) == 1 and "the forked dask workers did not start" in got["messages"][0]
    assert "spawn" in got["messages"][0]


def test_workers_fork_only_while_the_dask_config_lock_is_free(tmp_path):
    # The lock a forked worker takes first (dask.config.set) is held by another thread when the fork
    # begins: the fork waits for it, so the workers start forked at the first attempt.
    got = _forked_start(tmp_path, "lock-held")
    assert got == {"executor": "dask LocalCluster of 2 workers", "messages": [], "same_table": True}
