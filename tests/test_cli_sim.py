"""``vfm simulate``, ``vfm params``, ``vfm figures`` and ``vfm report`` on the command line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from vfm_analysis import paper
from vfm_analysis.cli import main
from vfm_analysis.model.params import from_toml, load
from vfm_analysis.plotting.paper import FIGURE_NUMBERS, numbers_for
from vfm_analysis.results.files import RESULT_ARRAYS, load_result
from vfm_analysis.simulation.simulate import stable_dt

SUMMARY_FIELDS = (
    "case", "status", "stop_time", "intervals", "dt", "t_end", "wall_s", "steps_per_second", "final_errors",
    "max_abs_errors", "funnel_held", "inputs", "version", "params", "argv", "sample_rate",
)



def assert_no_output(tmp_path, name="out"):
    # Neither the directory nor a temporary sibling of it.
    assert [p.name for p in tmp_path.iterdir() if name in p.name] == []


def test_simulate_writes_the_documented_files(cli, tmp_path):
    out = tmp_path / "out"
    code, stdout, err = cli("simulate", "--case", "proposed", "--t-end", "0.05", "--out", out)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["params.toml", "result.npz", "summary.json"]
    with np.load(out / "result.npz") as npz:
        assert tuple(npz.files) == RESULT_ARRAYS
        t, x = npz["t"], npz["x"]
        assert t.shape == (51,) and np.allclose(t, np.arange(51) * 1e-3)
        assert np.allclose(x, np.linspace(0.0, paper().plant.L, 11))
        for name in ("w", "w_t", "v"):
            assert npz[name].shape == (t.size, x.size), name
        for name in set(RESULT_ARRAYS) - {"x", "w", "w_t", "v"}:
            assert npz[name].shape == t.shape, name
        # The clamp does not move, and e3 is the tip deflection.
        assert np.all(npz["w"][:, 0] == 0.0)
        assert np.array_equal(npz["e3"], npz["w"][:, -1])
    summary = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY_FIELDS) <= set(summary)
    assert summary["status"] == "completed" and summary["stop_time"] is None
    assert summary["case"] == "proposed" and summary["t_end"] == 0.05 and summary["dt"] == 2e-4
    assert summary["argv"][:2] == ["vfm", "simulate"] and "--t-end" in summary["argv"]
    assert summary["funnel_held"] == {"e1": True, "e2": True, "e3": True}
    # At t = 0 the proposed torque is kp1 (theta_d - 0) + the gravity torque + Pi(e1, lambda1_0) (23),
    # computed here by hand from Tables 1-3; it is the largest torque of the transient.
    p = paper()
    e1, lam = -0.2, 0.4
    eps = 0.5 * np.log((lam + e1) / (lam - e1))
    pi = 1.5 * e1**2 * eps - 1.5 * lam * e1 - 0.5 * lam**2 * eps
    gravity = p.plant.g * p.plant.rho * p.plant.L**2 / 2 + p.plant.M * p.plant.g * p.plant.L
    assert summary["inputs"]["tau"]["max"] == pytest.approx(-p.proposed.kp1 * e1 + gravity + pi, rel=1e-12)
    params = load(out / "params.toml")
    assert params.numerics.t_end == 0.05 and params.numerics.dt == 2e-4 and params.numerics.intervals == 10
    assert "saved to" in stdout


def test_round_trip_through_params_toml_is_bit_for_bit(cli, tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    # N = 30 needs a step below the paper's 2e-4 s: the automatic one must be recorded exactly.
    code, _, err = cli("simulate", "--case", "pid", "--intervals", "30", "--t-end", "0.04",
                       "--sample-rate", "2500", "--out", first)
    assert code == 0, err
    code, _, err = cli("simulate", "--case", "pid", "--config", first / "params.toml", "--out", second)
    assert code == 0, err
    a, b = load_result(first), load_result(second)
    for name in RESULT_ARRAYS:
        assert a.arrays()[name].tobytes() == b.arrays()[name].tobytes(), name
    assert a.params == b.params
    assert a.params.numerics.dt < 2e-4 and a.params.numerics.dt <= stable_dt(paper(), 30)
    assert a.params.numerics.sample_rate == 2500.0


def test_existing_out_is_refused_without_force(cli, tmp_path):
    out = tmp_path / "out"
    assert cli("simulate", "--case", "open", "--t-end", "0.01", "--out", out)[0] == 0
    before = (out / "summary.json").read_text()
    code, _, err = cli("simulate", "--case", "open", "--t-end", "0.02", "--out", out)
    assert code == 2 and len(err.splitlines()) == 1 and "--force" in err
    assert (out / "summary.json").read_text() == before
    code, _, err = cli("simulate", "--case", "open", "--t-end", "0.02", "--out", out, "--force")
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["t_end"] == 0.02
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _config(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return ["--config", path]


BAD_INPUTS = {
    "malformed TOML": (lambda d: _config(d, "[plant\nL = 0.6\n"), "malformed TOML"),
    "unknown key": (lambda d: _config(d, "[plant]\nLength = 0.6\n"), "unknown key"),
    "wrong type": (lambda d: _config(d, '[plant]\nL = "long"\n'), "plant.L must be a number"),
    "negative L": (lambda d: _config(d, "[plant]\nL = -0.6\n"), "plant.L must be positive"),
    "lambda1_0 <= lambda1_inf": (lambda d: _config(d, "[performance]\nlambda1_0 = 0.002\n"), "must exceed"),
    "initial error outside bound": (lambda d: _config(d, "[initial]\nw_L = 0.003\n"), "outside its performance"),
    "dt above bound": (lambda d: ["--dt", "0.01"], "stability bound"),
    "intervals 3": (lambda d: ["--intervals", "3"], "intervals"),
    "t_end 0": (lambda d: ["--t-end", "0"], "t_end must be positive"),
    "sample rate above 1/dt": (lambda d: ["--sample-rate", "10000"], "above 1/dt"),
    "unknown case": (lambda d: ["--case", "lqr"], "invalid choice"),
    "missing config": (lambda d: ["--config", d / "nowhere.toml"], "does not exist"),
}


@pytest.mark.parametrize("what", list(BAD_INPUTS))
def test_bad_input_exits_2_with_one_line_and_no_output(cli, tmp_path, what):
    make, fragment = BAD_INPUTS[what]
    extra = [str(a) for a in make(tmp_path)]
    case = [] if "--case" in extra else ["--case", "proposed"]
    t_end = [] if "--t-end" in extra else ["--t-end", "0.01"]
    code, stdout, err = cli("simulate", *case, *extra, *t_end, "--out", tmp_path / "out")
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("vfm: error:"), err
    assert fragment in lines[0]
    assert "Traceback" not in err and stdout == ""
    assert_no_output(tmp_path)


def test_funnel_breach_exits_3_and_keeps_the_partial_result(cli, tmp_path):
    # Without its PD gains the proposed law cannot hold the cart inside lambda2 for long.
    config = tmp_path / "weak.toml"
    config.write_text("[proposed]\nkp1 = 0.0\nkd1 = 0.0\nkp2 = 0.0\nkd2 = 0.0\nkp3 = 0.0\nkd3 = 0.0\n")
    out = tmp_path / "out"
    code, _, err = cli("simulate", "--case", "proposed", "--config", config, "--t-end", "1", "--out", out)
    assert code == 3
    lines = err.splitlines()
    assert len(lines) == 1 and "funnel_breach" in lines[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "funnel_breach"
    stop = summary["stop_time"]
    assert 0 < stop < 1 and f"{stop:.6g}" in lines[0]
    stored = load_result(out)
    t = stored.arrays()["t"]
    assert t[-1] <= stop < t[-1] + 1e-3 + 1e-12  # saved up to the last sample before the breach
    i = [k for k, held in summary["funnel_held"].items() if held is False]  # crossed; the others undecided
    assert i, summary["funnel_held"]
    assert summary["first_crossing_s"][i[0]] == pytest.approx(stop)
    assert summary["t_end"] == 1.0  # the configured time, not the stop time


def test_params_prints_and_writes_the_defaults(cli, tmp_path):
    code, out, err = cli("params")
    assert code == 0 and err == ""
    assert from_toml(out) == paper()
    tomllib.loads(out)
    target = tmp_path / "p.toml"
    assert cli("params", "--out", target)[0] == 0
    assert from_toml(target.read_text()) == paper()
    assert target.read_text() == out  # the same annotated text as on stdout
    code, _, err = cli("params", "--out", target)
    assert code == 2 and len(err.splitlines()) == 1


def test_plot_adds_the_figures_of_the_case(cli, tmp_path):
    out = tmp_path / "out"
    code, _, err = cli("simulate", "--case", "proposed", "--t-end", "0.3", "--out", out, "--plot")
    assert code == 0, err
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == [f"fig{n:02d}.png" for n in numbers_for("proposed")]
    assert all((out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for name in pngs)


def test_figures_command_draws_figs_3_to_18(cli, tmp_path):
    config = tmp_path / "short.toml"
    config.write_text("[numerics]\nt_end = 0.5\n")
    out = tmp_path / "figs"
    code, _, err = cli("figures", "--out", out, "--config", config)
    assert code == 0, err
    names = sorted(p.name for p in out.glob("fig*.png"))
    assert names == [f"fig{n:02d}.png" for n in FIGURE_NUMBERS]
    manifest = json.loads((out / "figures.json").read_text())
    assert sorted(manifest["figures"]) == names
    assert {r["status"] for r in manifest["runs"].values()} == {"completed"}
    # Refused without --force, replaced with it.
    assert cli("figures", "--out", out, "--config", config)[0] == 2


def test_report_writes_markdown_whose_links_exist(cli, tmp_path):
    code, out, err = cli("report", "--only", "paper", "--out", tmp_path, "--no-progress")
    assert code == 0, err
    md = tmp_path / "paper_reproduction.md"
    assert out.strip() == f"paper: {md}"
    text = md.read_text()
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert sorted(links) == [f"figures/paper/fig{n:02d}.png" for n in FIGURE_NUMBERS]
    for link in links:
        assert (tmp_path / link).is_file(), link
    assert "`vfm report`" in text
    # Every figure appears in the figure-by-figure table, and the claims of the paper are checked.
    table = [line for line in text.splitlines() if re.match(r"^\| \d+ \|", line)]
    assert {int(line.split("|")[1]) for line in table} == set(FIGURE_NUMBERS)
    funnels = [line for line in table if "vs +/-lambda" in line]
    assert len(funnels) == 6 and all(line.rstrip().endswith("| agrees |") for line in funnels)


def test_report_rejects_an_unknown_writer(cli, tmp_path):
    code, _, err = cli("report", "--only", "nonsense", "--out", tmp_path)
    assert code == 2 and len(err.splitlines()) == 1 and "paper" in err
    assert list(tmp_path.iterdir()) == []


def test_console_script_in_a_subprocess(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "vfm_analysis", "simulate", "--case", "open", "--t-end", "0.01", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["argv"][:4] == ["vfm", "simulate", "--case", "open"]
    assert summary["status"] == "completed"
    bad = subprocess.run(
        [sys.executable, "-m", "vfm_analysis", "simulate", "--case", "open", "--intervals", "3", "--out",
         str(tmp_path / "bad")], capture_output=True, text=True, timeout=300,
    )
    assert bad.returncode == 2 and len(bad.stderr.splitlines()) == 1 and not (tmp_path / "bad").exists()


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert "vfm_analysis" in capsys.readouterr().out
