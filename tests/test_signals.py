"""Signals at every stage: Ctrl-C, SIGTERM (batch schedulers) and SIGHUP (a closed terminal).

The rule: during the time stepping the partial result is saved with status
``interrupted`` and the exit code is 3; at any other moment nothing is left
behind (no hidden temporary folder, no half of a set of files) and the exit
code is 128 + the signal (130, 143, 129), with one quiet line. The signals
are real: sent to a subprocess, or to this process from inside the stage
under test (the handler then raises where the signal lands).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers_faults import gated_sweep_process, listing, run_cli, signal_when, snapshot, strict_json, vfm_process

from vfm_analysis import paper, simulate
from vfm_analysis.results import files
from vfm_analysis.results.files import load_result
from vfm_analysis.studies import sweep

SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGHUP": signal.SIGHUP}
LONG_RUN = ["--case", "proposed", "--intervals", "100", "--t-end", "200", "--sample-rate", "10", "--progress"]


def _to_self(signum):
    """A callable that sends ``signum`` to this process (the handler raises at the next bytecode)."""
    def send(*args, **kwargs):
        os.kill(os.getpid(), signum)
        time.sleep(1)  # the handler runs before this returns
        raise AssertionError("the signal was not handled")

    return send


@pytest.fixture(scope="module")
def compiled():
    simulate("proposed", paper(), intervals=100, t_end=1e-3)  # the child then loads the kernel from the cache


@pytest.mark.parametrize("name", list(SIGNALS))
def test_a_signal_in_the_time_loop_saves_the_partial_result_exit_3(tmp_path, compiled, name):
    out = tmp_path / "run"
    proc = vfm_process("simulate", *LONG_RUN, "--out", out)
    progressed = re.compile(r"(\d+\.\d\d)/200\.00 s")
    code = signal_when(proc, lambda: any(float(m) > 0 for m in progressed.findall(proc.err())), SIGNALS[name])
    assert code == 3, proc.err()
    stored = load_result(out)
    assert stored.summary()["status"] == "interrupted"
    assert 0 < stored.summary()["stop_time"] < 200
    assert set(stored.summary()["funnel_held"].values()) <= {None, False}  # undecided: it did not finish
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_a_signal_while_writing_leaves_nothing_and_keeps_the_old_result(tmp_path, capsys, monkeypatch, name):
    old = tmp_path / "run"
    files.save_result(simulate("open", paper(), t_end=0.01), old)
    before = snapshot(tmp_path)
    real = np.savez

    def savez_then_signal(*args, **kwargs):
        real(*args, **kwargs)  # result.npz is complete in the temporary folder
        _to_self(SIGNALS[name])()

    monkeypatch.setattr(np, "savez", savez_then_signal)
    for out, force in ((tmp_path / "new", []), (old, ["--force"])):
        code, _, err = run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.01", "--out", out, *force)
        assert code == 128 + SIGNALS[name], err
        assert err.strip().splitlines()[-1] in ("vfm: interrupted", f"vfm: stopped by {name}")
        assert "Traceback" not in err
        assert snapshot(tmp_path) == before  # no .run.*.tmp/, no new folder, the old result intact


@pytest.mark.parametrize("stage", ["start-up", "before the time loop"])
@pytest.mark.parametrize("name", list(SIGNALS))
def test_a_signal_outside_the_time_loop_is_quiet_and_leaves_nothing(tmp_path, capsys, monkeypatch, stage, name):
    from vfm_analysis import cli
    from vfm_analysis.cli import sim as cli_sim

    if stage == "start-up":
        monkeypatch.setattr(cli, "build_parser", _to_self(SIGNALS[name]))
    else:
        monkeypatch.setattr(cli_sim, "check_run", _to_self(SIGNALS[name]))
    code, out, err = run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.01", "--out", tmp_path / "run")
    assert code == 128 + SIGNALS[name]
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert listing(tmp_path) == []


@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_bode_interrupted_while_writing_leaves_none_of_its_files(tmp_path, capsys, monkeypatch, name):
    from vfm_analysis.linear import analysis

    real = analysis.FrequencyData.csv_text

    def csv_then_signal(self):
        if self.model == "modal":  # the PNG and the fd CSV are written by now
            _to_self(SIGNALS[name])()
        return real(self)

    monkeypatch.setattr(analysis.FrequencyData, "csv_text", csv_then_signal)
    out = tmp_path / "b"
    out.mkdir()
    code, _, err = run_cli(capsys, "bode", "--case", "plant", "--input", "tau", "--output", "w_L", "--intervals", "6",
                           "--modes", "3", "--points", "20", "--out", out)
    assert code == 128 + SIGNALS[name], err
    assert listing(out) == []


def test_ctrl_c_between_two_runs_of_figures_keeps_the_finished_run(tmp_path, capsys, monkeypatch):
    from vfm_analysis.cli import sim as cli_sim

    real = cli_sim.simulate
    calls = []

    def second_interrupted(case, params, **kwargs):
        calls.append(case)
        if len(calls) == 2:  # after the first run returned, before the second's time loop
            raise KeyboardInterrupt
        return real(case, params.replace(numerics={"t_end": 0.05}), **kwargs)

    monkeypatch.setattr(cli_sim, "simulate", second_interrupted)
    out = tmp_path / "figs"
    code, _, err = run_cli(capsys, "figures", "--out", out)
    assert code == 3, err
    manifest = strict_json((out / "figures.json").read_text())
    assert list(manifest["runs"]) == ["open"] and manifest["not_run"] == ["pid", "proposed"]
    assert manifest["figures"]  # the open-loop figures were drawn


@pytest.mark.slow  # draws Figs. 3-18 (about 12 s)
def test_figures_with_a_diverging_case_draws_the_others_and_exits_3(tmp_path, capsys, monkeypatch):
    from vfm_analysis.cli import sim as cli_sim

    config = tmp_path / "c.toml"
    config.write_text("[pid]\nk1 = 1e300\n[numerics]\nt_end = 0.05\n")
    real = cli_sim.nonfinite_arrays
    # The saved part of a diverged run is finite by construction; a case whose arrays are not is left undrawn.
    monkeypatch.setattr(cli_sim, "nonfinite_arrays", lambda r: ["w"] if r.case == "pid" else real(r))
    out = tmp_path / "figs"
    code, _, err = run_cli(capsys, "figures", "--config", config, "--out", out)
    assert code == 3, err
    manifest = strict_json((out / "figures.json").read_text())
    assert manifest["not_drawn"] == {"pid": "non-finite values in w"}
    assert manifest["runs"]["pid"]["status"] == "diverged" and manifest["figures"]
    assert "pid not drawn" in err


SWEEP_SPEC = """
[sweep]
case = "proposed"
runs = 40
seed = 3
metrics = ["funnel_held", "final_errors"]
[fixed.numerics]
t_end = 0.6
[distributions]
plant.M = { distribution = "uniform", relative = 0.2 }
"""


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP"])
def test_a_signal_to_a_serial_sweep_keeps_its_rows_and_resume_completes_it(tmp_path, name):
    # Runs 0-2 run, run 3 creates the gate file and waits (tests/gated_sweep.py): the signal always reaches
    # a running sweep with exactly 3 rows stored, however loaded the machine is.
    runs, free = 40, 3
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SWEEP_SPEC)
    out = tmp_path / "s"
    table = out / sweep.TABLE_FILE
    gate = tmp_path / "gate"
    proc = gated_sweep_process(gate, free, "sweep", spec_path, "--out", out, "--serial", "--no-progress")
    code = signal_when(proc, gate.exists, SIGNALS[name])
    assert code == 128 + SIGNALS[name], proc.err()
    assert f"stopped by {name}" in proc.err() and "Traceback" not in proc.err()
    stored = len(table.read_text().splitlines()) - 1
    assert stored == free
    spec = sweep.load_spec(spec_path)
    resumed = sweep.run(spec, out, resume=True, serial=True, progress=False, log=None)
    assert resumed.reused == stored and len(resumed.ran) == runs - stored
    fresh = sweep.run(spec, tmp_path / "fresh", serial=True, progress=False, log=None)
    assert table.read_bytes() == fresh.table.read_bytes()


def test_ctrl_c_on_a_dask_sweep_stops_quickly_and_quietly(tmp_path):
    pytest.importorskip("distributed")
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SWEEP_SPEC.replace("runs = 40", "runs = 400"))
    out = tmp_path / "s"
    table = out / sweep.TABLE_FILE
    gate = tmp_path / "gate"
    # The first chunk (runs 0-49: 400 runs in 8 chunks on 2 workers) runs; every later chunk waits at its
    # first run, so the sweep is always running when Ctrl-C comes: the test waits for the stored rows and the
    # gate file, events both.
    proc = gated_sweep_process(gate, 50, "sweep", spec_path, "--out", out, "--workers", "2", "--no-progress")
    # Ctrl-C in a terminal goes to the whole process group, workers included. Bounded wait: 60 s, not a timing.
    code = signal_when(proc, lambda: gate.exists() and table.exists() and table.read_text().count("\n") >= 51,
                       signal.SIGINT, group=True, wait=60)
    err = proc.err()
    assert code == 130, err
    assert "Traceback" not in err and len(err) < 2000 and len(err.strip().splitlines()) <= 3, err
    assert "continue with --resume" in err
    rows = len(table.read_text().splitlines()) - 1
    assert rows == 50, rows


@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_bode_interrupted_leaves_no_folder_it_made(tmp_path, capsys, monkeypatch, name):
    from vfm_analysis.linear import analysis

    real = analysis.FrequencyData.csv_text

    def csv_then_signal(self):
        if self.model == "modal":
            _to_self(SIGNALS[name])()
        return real(self)

    monkeypatch.setattr(analysis.FrequencyData, "csv_text", csv_then_signal)
    code, _, err = run_cli(capsys, "bode", "--case", "plant", "--input", "tau", "--output", "w_L", "--intervals", "6",
                           "--modes", "3", "--points", "20", "--out", tmp_path / "new" / "b")
    assert code == 128 + SIGNALS[name], err
    assert listing(tmp_path) == []


def native_process(gate, kind, where, *argv):
    """``vfm ARGV`` supervised, entering native code at WHERE (see ``tests/native_gate.py``)."""
    script = Path(__file__).with_name("native_gate.py")
    one_thread = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    return vfm_process(gate, kind, where, *argv, launcher=[sys.executable, str(script)], env=one_thread)


_NATIVE = [(name, kind, where) for name in ("SIGINT", "SIGTERM") for kind in ("lapack", "numba")
           for where in ("compute", "write")]
_NATIVE_QUICK = {("SIGINT", "numba", "compute"), ("SIGTERM", "lapack", "write")}


@pytest.mark.parametrize(("name", "kind", "where"), [
    case if case in _NATIVE_QUICK else pytest.param(*case, marks=pytest.mark.slow) for case in _NATIVE])
def test_a_signal_inside_native_code_ends_the_command_and_leaves_nothing(tmp_path, name, kind, where):
    # The command holds the interpreter lock inside a native call that never returns (numba) or takes
    # minutes (LAPACK): the supervisor ends it (the gate file is the event; the ".returned" marker proves
    # the native call was cut short, not waited for).
    gate = tmp_path / "gate"
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("a user's file")
    before = snapshot(work)
    proc = native_process(gate, kind, where, "simulate", "--case", "open", "--t-end", "0.01",
                          "--out", work / "new" / "run")
    code = signal_when(proc, gate.exists, SIGNALS[name], group=True, wait=120)
    err = proc.err()
    assert code == 128 + SIGNALS[name], err
    assert err.strip().splitlines() == [f"vfm: {'interrupted' if name == 'SIGINT' else 'stopped by ' + name}"], err
    assert not Path(f"{gate}.returned").exists()
    assert snapshot(work) == before  # no new/, no .run.*.tmp/: what the child made is removed


def test_a_child_killed_from_outside_is_one_line_and_leaves_no_temporary_folder(tmp_path):
    # SIGKILL to the child alone (as the kernel's out-of-memory killer sends it) while result.npz is written.
    gate = tmp_path / "gate"
    work = tmp_path / "work"
    work.mkdir()
    proc = native_process(gate, "numba", "write", "simulate", "--case", "open", "--t-end", "0.01",
                          "--out", work / "run")
    try:
        deadline = time.monotonic() + 240
        while not gate.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert gate.exists(), proc.err()
        assert [p.name for p in work.iterdir() if p.name.endswith(".tmp")]  # the temporary folder exists now
        child = int(Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()[0])
        os.kill(child, signal.SIGKILL)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        for t in proc.readers:
            t.join(timeout=10)
    assert code == 128 + signal.SIGKILL
    assert proc.err().strip().splitlines() == ["vfm: the command was killed by SIGKILL (out of memory?)"]
    assert listing(work) == []


def _interrupt_self():
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(1)  # the handler raises before this returns


class _SignalsWhenCollected:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs inside this finalizer
        for _ in range(1000):
            pass


def test_a_ctrl_c_landing_in_a_finalizer_is_not_lost(tmp_path, capsys, monkeypatch):
    from vfm_analysis.cli import sim as cli_sim

    def collects(*args, **kwargs):
        _SignalsWhenCollected()  # collected at once: its __del__ runs here
        time.sleep(30)  # the signal, sent again once outside the finalizer, ends this wait
        raise AssertionError("the Ctrl-C was lost")

    monkeypatch.setattr(cli_sim, "check_run", collects)
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.01", "--out", tmp_path / "run")
    assert (code, err) == (130, "vfm: interrupted\n")
    assert listing(tmp_path) == []


def test_a_ctrl_c_turned_into_another_error_is_still_an_interruption(tmp_path, capsys, monkeypatch):
    from vfm_analysis import cli

    def import_interrupted():
        try:
            _interrupt_self()
        except KeyboardInterrupt:  # as numpy does when Ctrl-C lands in its import
            raise ImportError("numpy failed to import") from None

    monkeypatch.setattr(cli, "build_parser", import_interrupted)
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--out", tmp_path / "run")
    assert (code, err) == (130, "vfm: interrupted\n")


def test_a_ctrl_c_caught_by_the_code_it_interrupted_never_gives_exit_0(tmp_path, capsys, monkeypatch):
    from vfm_analysis.cli import sim as cli_sim

    real = cli_sim.check_run

    def swallows(*args, **kwargs):
        try:
            _interrupt_self()
        except KeyboardInterrupt:
            pass
        return real(*args, **kwargs)

    monkeypatch.setattr(cli_sim, "check_run", swallows)
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.01", "--out", tmp_path / "run")
    assert code == 130, err
    assert err.strip().splitlines()[-1].startswith("vfm: interrupted, but the signal was caught")


def test_a_ctrl_c_while_the_command_loads_is_one_line(tmp_path):
    # The command's first module installs the quiet handler; the signal comes right after its import.
    script = ("import os, signal, sys, time; sys.argv[0] = 'vfm'; import vfm_analysis.cli; "
              "os.kill(os.getpid(), signal.SIGINT); time.sleep(30)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert (done.returncode, done.stderr) == (130, "vfm: interrupted\n")


def test_the_supervisor_and_the_writers_name_the_same_pipe():
    from vfm_analysis.cli import _supervisor

    assert _supervisor.TEMPORARY_FD_ENV == files.TEMPORARY_FD_ENV  # the parent reads what results.files reports
