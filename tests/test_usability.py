"""Friction points a new user met: progress, hints, help texts, parameter notes, signal names."""

import tomllib

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.cli import main
from vfm_analysis.cli.sim import PARAM_NOTES
from vfm_analysis.model.params import from_toml


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def help_text(capsys, *argv):
    with pytest.raises(SystemExit):
        main([*argv, "--help"])
    return capsys.readouterr().out


# ------------------------------------------------------------------ funnel breach hint


def test_funnel_breach_names_the_setting_and_following_it_completes_the_run():
    # A heavier payload (M = 0.1) stops at 0.03 s: the message names performance.lambda3_0.
    heavy = paper().replace(plant={"M": 0.1})
    res = simulate("proposed", heavy, t_end=0.5)
    assert res.status == "funnel_breach"
    assert "performance.lambda3_0 (now 0.002 m)" in res.message and "performance.l3 (now 2 1/s)" in res.message
    # The hint is the right one: ten times the initial bound lets the run complete.
    assert simulate("proposed", heavy.replace(performance={"lambda3_0": 0.02}), t_end=0.5).status == "completed"


# ------------------------------------------------------------------ progress bars


def test_simulate_plot_shows_a_progress_bar_over_the_figures(tmp_path, capsys):
    code, _, err = run(capsys, "simulate", "--case", "open", "--t-end", "0.05", "--out", tmp_path / "r",
                       "--plot", "--progress")
    assert code == 0
    assert "figures" in err and "4/4" in err  # Figs. 3-6 of Case 1
    code, _, err = run(capsys, "simulate", "--case", "open", "--t-end", "0.05", "--out", tmp_path / "q",
                       "--plot", "--no-progress")
    assert code == 0 and "figures" not in err


def test_figures_shows_progress_bars(tmp_path, capsys, monkeypatch):
    # Short runs: vfm figures simulates with the config's numerics.
    config = tmp_path / "short.toml"
    from vfm_analysis.model.params import to_toml

    config.write_text(to_toml(paper().replace(numerics={"t_end": 0.05})))
    from vfm_analysis.plotting import paper as paper_figures

    monkeypatch.setattr(paper_figures, "FIGURE_NUMBERS", (3, 7))  # two figures keep the test short
    code, _, err = run(capsys, "figures", "--config", config, "--out", tmp_path / "f", "--progress")
    assert code == 0
    assert "simulations" in err and "3/3" in err and "figures" in err and "2/2" in err


# ------------------------------------------------------------------ help texts and parameter notes


def test_report_help_lists_the_report_names_and_says_what_full_reruns(capsys):
    text = " ".join(help_text(capsys, "report").split())
    assert "paper, linear, spillover, performance, robustness, hardware" in text
    assert "benchmarks/results.json" in text and "robustness sweeps" in text
    # every name the help offers is one --only accepts (reporting.figures serves the writers, writes nothing)
    from vfm_analysis.cli.report import report_names
    from vfm_analysis.reporting import writers

    assert report_names() == [name for name, _ in writers()]
    assert "figures" not in report_names()


@pytest.mark.parametrize("command, option, default", [
    ("convergence", "--fd-sizes", "10,20,40,80,160,320"),
    ("convergence", "--modal-sizes", "2,4,8,16,32,64"),
    ("convergence", "--distance-modes", "1,2,3,4,6,8,12,16,24,32"),
    ("spillover", "--sample-rates", "1000,10000,100000"),
])
def test_help_shows_the_defaults_of_list_options(capsys, command, option, default):
    text = " ".join(help_text(capsys, command).split("options:", 1)[1].split())
    after = text.split(option, 1)[1]
    assert f"(default {default})" in after[:400] or f"(default: {default})" in after[:400]


def test_params_gives_every_key_a_unit_and_meaning_and_still_loads(capsys):
    code, out, _ = run(capsys, "params")
    assert code == 0
    assert from_toml(out) == paper()
    table = None
    for line in out.splitlines():
        stripped = line.strip()
        if stripped.startswith("["):
            table = stripped.strip("[]")
        elif "=" in stripped and not stripped.startswith("#"):
            key = stripped.split("=", 1)[0].strip()
            assert "  # " in line, f"[{table}] {key} has no note"
            assert line.split("  # ", 1)[1] == PARAM_NOTES[table][key]
    # Every key the file holds has a note, and the notes name no key the file lacks.
    from dataclasses import asdict

    tables = asdict(paper())  # every field, also those the file omits (dt = None)
    assert {t: set(v) for t, v in tables.items()} == {t: set(v) for t, v in PARAM_NOTES.items()}
    tomllib.loads(out)
    assert "[m] link length" in out and "[1/s] decay rate of lambda3(t)" in out


# ------------------------------------------------------------------ signal names across model families


def test_fd_and_modal_models_share_the_piezo_input_v_xx_and_agree_on_it():
    from vfm_analysis.linear import analysis, models

    fd = models.state_space("plant", "fd", intervals=12)
    modal = models.state_space("plant", "modal", modes=4)
    shared = set(fd.input_labels) & set(modal.input_labels)
    assert shared == {"tau", "u_m", "u_L", "v_xx"}
    # Independent check of the new column: a fine FD grid and a modal model are two discretisations
    # of one PDE, so their responses to v_xx agree at low frequency. The difference is the FD grid's
    # O(dx^2) error (measured: 1e-2 at N = 10, 8e-5 at N = 160, 2e-5 at N = 320; the same with n = 4
    # or 12 modes), so 1e-4 bounds it at N = 160.
    omega = np.array([0.5, 5.0])
    fd_r, modal_r = analysis.bode_data("plant", ("fd", "modal"), input="v_xx", output="w_L", intervals=160,
                                       modes=12, omega=omega)
    np.testing.assert_allclose(fd_r.response, modal_r.response, rtol=1e-4)


def test_subsystem_has_a_clean_name_for_bode_plot_titles():
    import matplotlib

    matplotlib.use("Agg")
    import control as ct
    import matplotlib.pyplot as plt

    from vfm_analysis.linear import models

    sys = models.state_space("proposed", "fd", intervals=6)
    part = models.subsystem(sys, "tau", "w_L")
    assert part.name == "proposed_fd_6 tau->w_L" and "$" not in part.name
    np.testing.assert_array_equal(part.B[:, 0], sys.B[:, 0])
    cplt = ct.bode_plot(part, omega=np.logspace(0, 2, 20))
    title = cplt.figure._suptitle.get_text()
    assert "$" not in title and "proposed_fd_6 tau->w_L" in title
    plt.close("all")
    with pytest.raises(ValueError, match="unknown input 'torque'"):
        models.subsystem(sys, "torque", "w_L")


def test_commands_that_need_neither_python_control_nor_matplotlib_do_not_load_them():
    # Start-up: python-control (with scipy.signal) and matplotlib cost seconds to import; a paper-case
    # run, `vfm params` and the dense `vfm eig` use neither, so neither is loaded (a user's control
    # system still runs: tests/test_controllers.py). Checked by what is loaded, not by timing.
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from vfm_analysis import paper, simulate\n"
        "simulate('proposed', paper(), t_end=0.01)\n"
        "from vfm_analysis.cli import main\n"
        "import contextlib, io\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['params']) == 0\n"
        "    assert main(['eig', '--case', 'proposed', '--model', 'fd', '--intervals', '20']) == 0\n"
        "print(sorted(m for m in ('control', 'matplotlib', 'scipy.signal') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
