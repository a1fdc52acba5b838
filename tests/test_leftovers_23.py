"""Leftovers of issue 23: each test fails without its fix (the fault-test style of tests/helpers_faults.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

# ---------------------------------------------------------------- a Ctrl-C while the command loads

_LANDS_IN = {
    # The handler runs inside the finalizer: an exception raised there is printed and dropped by Python.
    "a finalizer": ("class F:\n"
                    "    def __del__(self):\n"
                    "        os.kill(os.getpid(), signal.SIGINT)\n"
                    "        for _ in range(1000):\n"
                    "            pass\n"
                    "F()\n"),
    # As importlib's module-lock callback after every import: a weak-reference callback, dropped likewise.
    "a weakref callback": ("class O:\n"
                           "    pass\n"
                           "o = O()\n"
                           "r = weakref.ref(o, lambda ref: [os.kill(os.getpid(), signal.SIGINT), sum(range(1000))])\n"
                           "del o\n"),
}


@pytest.mark.parametrize("where", list(_LANDS_IN))
def test_a_ctrl_c_at_start_up_landing_where_exceptions_are_dropped_still_stops_the_command(where):
    # The command's modules are loading (the early handler of cli/_early.py is installed, main() has not
    # run): the signal must end the process with one line, not be dropped and leave the command running.
    script = ("import os, signal, sys, time, weakref; sys.argv[0] = 'vfm'; import vfm_analysis.cli\n"
              + _LANDS_IN[where]
              + "sys.stderr.write('the command ran on\\n')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert (done.returncode, done.stderr) == (130, "vfm: interrupted\n")


# ---------------------------------------------------------------- SuperLU and ARPACK reaching the user


def test_eig_slowest_on_a_singular_model_is_one_line_exit_2(tmp_path, capsys):
    # A massless link (rho = 1e-300) makes the pencil singular at the shift: SuperLU's "Factor is exactly
    # singular" is a RuntimeError deep in scipy; the user gets one line naming the model, and the way out.
    from helpers_faults import run_cli

    config = tmp_path / "massless.toml"
    config.write_text("[plant]\nrho = 1e-300\n")
    code, out, err = run_cli(capsys, "eig", "--config", config, "--case", "proposed", "--slowest", "4",
                             "--intervals", "400")
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "proposed FD model at N = 400" in err and "singular" in err and "without --slowest" in err
    assert out == ""


def test_an_arpack_failure_is_not_called_a_failed_factorisation(monkeypatch):
    # Reproduced with EI = 0.0800000000001 (EI_eff = 1e-13): "ARPACK error -1: No convergence (4041 iterations,
    # 0/6 eigenvectors converged)" at N = 200, after 30 s; planted here to take no time.
    import scipy.sparse.linalg as spla

    from vfm_analysis.linear import eigen

    def no_convergence(*args, **kwargs):
        raise spla.ArpackNoConvergence("ARPACK error -1: No convergence (4041 iterations, 0/6 eigenvectors "
                                       "converged)", [], [])

    monkeypatch.setattr(eigen, "_nearest", no_convergence)
    with pytest.raises(ValueError) as info:
        eigen.slowest_eigenvalues("plant", intervals=200, count=4)
    assert "cannot be factored" not in str(info.value)
    assert "eigensolver failed" in str(info.value)


# ---------------------------------------------------------------- an overflow only the finest grid shows


def test_spillover_refuses_a_constant_that_overflows_only_on_the_finest_grid(tmp_path, capsys, monkeypatch):
    # omega_top^2 T grows as N^4: EI = 1e30 gives 6.3e33 on N = 8 at 1 kHz (computed) and 1.6e40 on N = 320,
    # where the map is measured to overflow from 1.5e40 on (settings.MAX_SAMPLED_SCALE): refused at once,
    # before the study, naming the grid.
    from helpers_faults import run_cli

    from vfm_analysis.cli import spillover as cli_spillover
    from vfm_analysis.spillover import study

    def forbidden(*args, **kwargs):
        raise AssertionError("computed before the refusal")

    monkeypatch.setattr(study, "run", forbidden)
    monkeypatch.setattr(cli_spillover, "check_computable", forbidden)
    config = tmp_path / "stiff.toml"
    config.write_text("[plant]\nEI = 1e30\n")
    code, out, err = run_cli(capsys, "spillover", "--config", config, "--out", tmp_path / "sp")
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "plant.EI = 1e+30" in err and "N = 320 grid" in err and "1000 Hz" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stiff.toml"]
    # The grid decides: the same constant on N = 8 only passes the scale check.
    code, _, err = run_cli(capsys, "spillover", "--config", config, "--out", tmp_path / "sp", "--intervals", "8",
                           "--paper-intervals", "8", "--convergence-intervals", "none", "--sample-rates", "1e3")
    assert "computed before the refusal" in err  # past the scale check, on to the next one


def test_the_shipped_parameter_sets_pass_the_scale_check_far_from_its_bound():
    from vfm_analysis.model.params import paper, physical
    from vfm_analysis.spillover import settings

    for p in (paper(), physical()):
        settings.check_sampled_scale(p.plant, (10, 80, 320, 1000), (1e3,))
        dx = p.plant.L / 320
        assert 16 * p.plant.EI / (p.plant.rho * dx**4) / 1e3 < settings.MAX_SAMPLED_SCALE * 1e-20


# ---------------------------------------------------------------- a Ctrl-C while the supervised child exits


def test_a_ctrl_c_while_the_supervised_child_exits_prints_no_traceback(tmp_path):
    # The command has finished in the child and its handlers are restored; the signal comes while the
    # child runs its exit handlers (here an atexit function that signals itself and waits, as a Dask
    # cluster's teardown may take a moment): no "Exception ignored ... KeyboardInterrupt" traceback.
    script = ("import atexit, os, signal, sys, time; sys.argv[0] = 'vfm'\n"
              "import vfm_analysis.cli as cli\n"
              "real = cli._in_process\n"
              "def then_signal(argv):\n"
              "    atexit.register(lambda: [os.kill(os.getpid(), signal.SIGINT), time.sleep(0.5)])\n"
              "    return real(argv)\n"
              "cli._in_process = then_signal\n"
              "sys.exit(cli.main())\n")
    done = subprocess.run([sys.executable, "-c", script, "params"], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in done.stderr and "KeyboardInterrupt" not in done.stderr, done.stderr
    assert done.returncode == 0 and done.stderr == ""
    assert "[plant]" in done.stdout  # the command's output is complete
