"""Every entry point refuses bad input clearly: one line, exit 2, nothing written.

The CLI cases cover every command (also those of other modules: eig, bode,
convergence, spillover, sweep, report, bench); the Python API cases cover what
``tests/test_simulate.py`` and ``tests/test_params.py`` do not already.
The reference of each refusal is the rule it enforces (the stability bound
from :func:`stable_dt`, 1/dt, Assumption 2, the bounds of the solvers), not a
message pasted from a run.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.cli import one_line
from vfm_analysis.cli import sim as cli_sim
from vfm_analysis.linear import modal, models
from vfm_analysis.results import files
from vfm_analysis.results.files import load_result
from vfm_analysis.simulation.simulate import stable_dt


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def assert_refused(code, out, err, fragment=None):
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("vfm: error: "), err
    assert "Traceback" not in err
    if fragment is not None:
        assert fragment in lines[0], lines[0]


def _forbidden(*args, **kwargs):
    raise AssertionError("simulate() must not run for a refused input")


@pytest.fixture
def never_simulate(monkeypatch):
    """Fail loudly if a refused command gets as far as simulating."""
    monkeypatch.setattr(cli_sim, "simulate", _forbidden)


# --------------------------------------------------------------- vfm simulate

BOUND = stable_dt(paper())

SIMULATE_REFUSALS = {
    # The step bound of the paper's grid, from stable_dt, and 1/dt of the paper's step.
    "dt just above the bound": (["--dt", repr(1.01 * BOUND)], f"{BOUND:.4g}"),
    "dt nan": (["--dt", "nan"], "numerics.dt must be finite"),
    "dt negative": (["--dt=-1e-4"], "numerics.dt must be positive, got -0.0001 (from --dt)"),
    "t_end negative": (["--t-end", "-1"], "numerics.t_end must be positive"),
    "t_end inf": (["--t-end", "inf"], "numerics.t_end must be finite"),
    "sample rate above 1/dt": (["--dt", "2e-4", "--sample-rate", "5001"], "above 1/dt = 5000"),
    "sample rate zero": (["--sample-rate", "0"], "numerics.sample_rate must be positive"),
    "sample rate below 1/t_end": (["--t-end", "0.5", "--sample-rate", "1.5"], "at least 1/t_end = 2"),
    "intervals 3": (["--intervals", "3"], "numerics.intervals must be at least 4"),
    "intervals not an integer": (["--intervals", "4.5"], "invalid int value"),
    "too many steps": (["--dt", "1e-15"], "more than 1e+12"),
    "a grid whose stability problem cannot fit in memory": (["--intervals", "100000000"], "GB"),
    "samples that cannot fit in memory": (["--t-end", "1e7", "--dt", "1e-4", "--sample-rate", "1e4"], "GB"),
    "unknown case": (["--case", "lqr"], "invalid choice: 'lqr'"),
    "unknown option": (["--t_end", "1"], "unrecognized arguments: --t_end"),
}


# Refused by simulate() itself, at once, naming the bound: these reach it.
BY_SIMULATE = ("dt just above the bound", "sample rate above 1/dt")


@pytest.mark.parametrize("what", list(SIMULATE_REFUSALS))
def test_simulate_refuses_before_running(cli, tmp_path, monkeypatch, what):
    if what not in BY_SIMULATE:
        monkeypatch.setattr(cli_sim, "simulate", _forbidden)
    extra, fragment = SIMULATE_REFUSALS[what]
    case = [] if "--case" in extra else ["--case", "proposed"]
    t_end = [] if "--t-end" in extra else ["--t-end", "0.01"]
    code, out, err = cli("simulate", *case, *t_end, *extra, "--out", tmp_path / "run")
    assert_refused(code, out, err, fragment)
    assert out == "" and listing(tmp_path) == []


def test_extreme_plant_constants_are_refused_naming_them(cli, tmp_path, never_simulate):
    # Each value is positive and finite, so valid on its own; the grid then has no finite
    # stability bound (dx^2 underflows) or needs more steps than any run can take.
    for text, fragment in (("[plant]\nL = 1e-300\n", "no finite stability bound"),
                           ("[plant]\nL = 1e300\n", "no finite stability bound"),
                           ("[plant]\nrho = 1e-300\n", "time steps, more than")):
        config = tmp_path / "extreme.toml"
        config.write_text(text)
        code, out, err = cli("simulate", "--case", "open", "--config", config, "--out", tmp_path / "run")
        assert_refused(code, out, err, fragment)
    assert listing(tmp_path) == ["extreme.toml"]


def test_a_file_in_the_way_of_out_is_refused_before_running(cli, tmp_path, never_simulate):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    for out, fragment in ((blocker, "is not a directory"), (blocker / "run", "is not a directory")):
        code, stdout, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", out)
        assert_refused(code, stdout, err, fragment)
        code, stdout, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", out, "--force")
        assert_refused(code, stdout, err, fragment)
    assert listing(tmp_path) == ["file"] and blocker.read_text() == "not a folder"


def test_the_literal_command_line_is_recorded_and_repeats_the_run(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "short.toml").write_text("[numerics]\nt_end = 0.02\n")
    argv = ["simulate", "--case=pid", "--config", "cfg/short.toml", "--sample-rate", "2000.0", "--out", "first"]
    code, _, err = cli(*argv)
    assert code == 0, err
    summary = json.loads((tmp_path / "first" / "summary.json").read_text())
    assert summary["argv"] == ["vfm", *argv]  # as typed: "--case=pid", the relative path, "2000.0"
    assert summary["cwd"] == str(tmp_path)
    # The recorded command, run again in the recorded folder, repeats the run bit for bit.
    again = [a if a != "first" else "second" for a in summary["argv"][1:]]
    monkeypatch.chdir(summary["cwd"])
    assert cli(*again)[0] == 0
    a, b = load_result(tmp_path / "first"), load_result(tmp_path / "second")
    for name, values in a.arrays().items():
        assert values.tobytes() == b.arrays()[name].tobytes(), name


def test_figures_of_non_finite_data_are_not_drawn(cli, tmp_path, monkeypatch):
    import dataclasses

    real = simulate("proposed", paper(), t_end=0.02)
    v = np.array(real.v)
    v[-1, 3] = np.nan
    monkeypatch.setattr(cli_sim, "simulate", lambda *a, **k: dataclasses.replace(real, v=v))
    out = tmp_path / "run"
    code, stdout, err = cli("simulate", "--case", "proposed", "--t-end", "0.02", "--out", out, "--plot")
    assert code == cli_sim.EXIT_STOPPED
    assert len(err.splitlines()) == 1 and "non-finite values in v" in err
    assert sorted(p.name for p in out.iterdir()) == ["params.toml", "result.npz", "summary.json"]  # no PNG


def test_no_command_is_one_line(cli):
    code, out, err = cli()
    assert_refused(code, out, err, "a command is required")
    assert "simulate" in err


def test_debug_shows_the_traceback(tmp_path):
    base = [sys.executable, "-m", "vfm_analysis"]
    args = ["simulate", "--case", "open", "--intervals", "3", "--out", str(tmp_path / "run")]
    plain = subprocess.run(base + args, capture_output=True, text=True, timeout=300)
    debug = subprocess.run(base + ["--debug"] + args, capture_output=True, text=True, timeout=300)
    assert plain.returncode == 2 and len(plain.stderr.splitlines()) == 1
    assert debug.returncode == 2 and "Traceback" in debug.stderr  # the traceback, and the bad input's exit code
    assert "ValueError: numerics.intervals must be at least 4" in debug.stderr
    assert listing(tmp_path) == []


def test_an_internal_error_is_one_line_with_exit_1(cli, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")
    monkeypatch.setattr(cli_sim, "simulate", broken)
    code, _, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", tmp_path / "run")
    assert code == 1 and len(err.splitlines()) == 1
    assert "internal error: ZeroDivisionError: float division by zero" in err and "--debug" in err
    assert listing(tmp_path) == []


# ------------------------------------------------------- the other commands


def _other_commands(d: Path):
    spec = d / "spec.toml"  # written by the test: a sweep spec with an unknown key
    return {
        "eig modes 0": (["eig", "--case", "proposed", "--model", "modal", "--modes", "0"], "from 1 to"),
        "eig modes above the solver's": (["eig", "--case", "proposed", "--model", "modal", "--modes",
                                          str(modal.MAX_MODES + 1)], f"from 1 to {modal.MAX_MODES}"),
        "eig modes with fd": (["eig", "--case", "proposed", "--modes", "4"], "modal model only"),
        "eig intervals 3": (["eig", "--case", "proposed", "--intervals", "3"], "at least 4"),
        "eig unknown model": (["eig", "--case", "proposed", "--model", "lqr"], "invalid choice: 'lqr'"),
        "eig unknown case": (["eig", "--case", "cart"], "invalid choice: 'cart'"),
        "bode unknown model": (["bode", "--case", "proposed", "--input", "tau", "--output", "theta",
                                "--model", "fd,pod", "--out", d / "b"], "unknown model 'pod'"),
        "bode modes 0": (["bode", "--case", "proposed", "--input", "tau", "--output", "theta", "--model", "modal",
                          "--modes", "0", "--out", d / "b"], "from 1 to"),
        "bode unknown input": (["bode", "--case", "proposed", "--input", "torque", "--output", "theta",
                                "--out", d / "b"], "unknown input 'torque'"),
        "bode nan frequency": (["bode", "--case", "proposed", "--input", "tau", "--output", "theta",
                                "--omega-min", "nan", "--out", d / "b"], "0 < low < high"),
        "bode out is a file": (["bode", "--case", "proposed", "--input", "tau", "--output", "theta",
                                "--out", spec], "not a directory"),
        "convergence N below 4": (["convergence", "--fd-sizes", "2,4", "--out", d / "c"], "4 or more"),
        "convergence not integers": (["convergence", "--fd-sizes", "10,x", "--out", d / "c"], "integers"),
        "convergence count 0": (["convergence", "--count", "0", "--out", d / "c"], "--count"),
        "spillover modes 0": (["spillover", "--modes", "0", "--out", d / "s"], "positive integers"),
        "spillover intervals 3": (["spillover", "--intervals", "3", "--out", d / "s"], "at least 4"),
        "spillover modal truth above the solver's": (["spillover", "--modal-truth", "100000", "--out", d / "s"],
                                                     f"from 1 to {modal.MAX_MODES}"),
        "spillover patches not dividing N": (["spillover", "--patches", "3", "--out", d / "s"], "divide"),
        "sweep missing spec": (["sweep", d / "nowhere.toml", "--out", d / "w"], "does not exist"),
        "sweep unknown key": (["sweep", spec, "--out", d / "w", "--serial"], "unknown key"),
        "sweep workers 0": (["sweep", spec, "--out", d / "w", "--workers", "0"], "positive integer"),
        "report unknown": (["report", "--only", "nonsense", "--out", d / "r"], "unknown report 'nonsense'"),
        "report out is a file": (["report", "--only", "paper", "--out", spec], "not a directory"),
        "params out is a directory": (["params", "--out", d], "is a directory"),
        "bench unknown option": (["bench", "--fast"], "unrecognized arguments"),
        "unknown command": (["simulat"], "invalid choice: 'simulat'"),
    }


@pytest.mark.parametrize("what", list(_other_commands(Path("/nonexistent"))))
def test_every_command_refuses_bad_input_in_one_line(cli, tmp_path, what):
    (tmp_path / "spec.toml").write_text("[sweep]\ncase = 'proposed'\nnonsense = 1\n")
    argv, fragment = _other_commands(tmp_path)[what]
    before = listing(tmp_path)
    code, out, err = cli(*argv)
    assert_refused(code, out, err, fragment)
    assert listing(tmp_path) == before


def test_convergence_refuses_modes_above_the_solver_at_once(cli, tmp_path):
    code, out, err = cli("convergence", "--modal-sizes", f"2,{modal.MAX_MODES + 1}", "--out", tmp_path / "c")
    assert_refused(code, out, err, str(modal.MAX_MODES))


@pytest.mark.parametrize("command", [
    ["simulate", "--case", "open", "--out", "{d}/o"], ["figures", "--out", "{d}/f"], ["eig", "--case", "plant"],
    ["bode", "--case", "plant", "--input", "tau", "--output", "theta", "--out", "{d}/b"],
    ["convergence", "--out", "{d}/c"], ["spillover", "--out", "{d}/s"],
])
def test_a_config_that_is_a_directory_is_refused_by_every_command(cli, tmp_path, command):
    argv = [a.format(d=tmp_path) for a in command] + ["--config", tmp_path]
    code, out, err = cli(*argv)
    assert_refused(code, out, err, "is a directory, not a TOML file")
    assert listing(tmp_path) == []


# ------------------------------------------------------------- Python API


@pytest.mark.parametrize("kwargs, fragment", [
    ({"intervals": True}, "intervals must be an integer"),
    ({"intervals": 10.0}, "intervals must be an integer"),
    ({"dt": float("nan")}, "dt must be positive"),
    ({"t_end": float("nan")}, "t_end must be positive"),
    ({"t_end": -1.0}, "t_end must be positive"),
    ({"dt": 2e-4, "sample_rate": 5000.0 * (1 + 1e-6)}, "above 1/dt"),
    ({"sample_rate": float("inf")}, "sample_rate must be positive"),
])
def test_simulate_api_refuses_with_one_line(kwargs, fragment):
    with pytest.raises(ValueError) as info:
        simulate("proposed", paper(), **kwargs)
    assert fragment in str(info.value) and len(str(info.value).splitlines()) == 1


def test_simulate_api_refuses_what_is_not_params():
    with pytest.raises(ValueError, match="params must be a Params, got dict"):
        simulate("open", {"plant": {"L": 0.6}})


@pytest.mark.parametrize("kwargs, fragment", [
    ({"model": "pod"}, "unknown model 'pod'; allowed: fd, modal"),
    ({"model": "modal", "modes": 0}, f"from 1 to {modal.MAX_MODES}"),
    ({"model": "modal", "modes": modal.MAX_MODES + 1}, f"from 1 to {modal.MAX_MODES}"),
    ({"model": "modal", "modes": 2.0}, "modes must be an integer"),
    ({"model": "fd", "intervals": 3}, "at least 4"),
    ({"model": "fd", "modes": 3}, "modal model only"),
    ({"model": "modal", "intervals": 10}, "fd model only"),
])
def test_linear_models_refuse_sizes_the_solvers_cannot_take(kwargs, fragment):
    with pytest.raises(ValueError) as info:
        models.state_space("proposed", params=paper(), **kwargs)
    assert fragment in str(info.value)


def test_linear_models_refuse_an_unknown_case():
    with pytest.raises(ValueError, match="unknown case 'cart'"):
        models.state_space("cart", "fd", paper())


def test_check_run_accepts_the_papers_runs_and_refuses_impossible_ones():
    p = paper()
    for n in (4, 10, 40):
        cli_sim.check_run(p.replace(numerics={"intervals": n}))
    # 1/t_end is the lowest rate that gives a sample after t = 0: exactly it is accepted.
    cli_sim.check_run(p.replace(numerics={"t_end": 0.5, "sample_rate": 2.0}))
    with pytest.raises(ValueError, match="at least 1/t_end"):
        cli_sim.check_run(p.replace(numerics={"t_end": 0.5, "sample_rate": 1.999}))
    with pytest.raises(ValueError, match="time steps, more than"):
        cli_sim.check_run(p.replace(numerics={"dt": 4.0 / (cli_sim.MAX_STEPS * 1.01)}))


def test_check_destination_refuses_what_cannot_be_written(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="is not a directory"):
        files.check_destination(tmp_path / "file" / "deeper" / "run")
    with pytest.raises(ValueError, match="exists and is not a directory"):
        files.check_destination(tmp_path / "file", force=True)
    # A missing chain of folders is fine: it is created next to the nearest existing one.
    assert files.check_destination(tmp_path / "a" / "b" / "run") == tmp_path / "a" / "b" / "run"
    assert listing(tmp_path) == ["file"]


def test_one_line_names_the_file_of_an_os_error():
    import errno

    assert one_line(OSError(errno.EACCES, "Permission denied", "/x/y")) == "/x/y: Permission denied"
    assert one_line(OSError(errno.EXDEV, "Invalid cross-device link", "/a", None, "/b")) == \
        "/a -> /b: Invalid cross-device link"
    assert one_line(MemoryError()) == "MemoryError"
    assert one_line(ValueError("")) == "ValueError"  # never an empty message


def test_numerical_warnings_are_summarised_in_one_line_each(cli, tmp_path, monkeypatch):
    real = simulate("open", paper(), t_end=0.01)

    def noisy(*args, **kwargs):
        for _ in range(3):  # the same warning three times is reported once
            np.float64(1e308) * np.float64(10.0)
        return real

    monkeypatch.setattr(cli_sim, "simulate", noisy)
    code, out, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", tmp_path / "run")
    assert code == 0 and "saved to" in out
    assert err.splitlines() == [f"vfm: warning: RuntimeWarning: overflow encountered in scalar multiply "
                                f"({Path(__file__).name}:{noisy.__code__.co_firstlineno + 2})"]
