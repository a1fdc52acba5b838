"""Faults during and after a run: Ctrl-C, divergence, damaged files, read-only folders, full disks.

The rule under test: a result directory is either complete (``summary.json``
says how the run ended) or absent, and every failure is one line on stderr.

Ctrl-C, as implemented and documented in :mod:`vfm_analysis.cli.sim`:

* inside the time loop of a simulation: the run stops, the samples computed
  so far are saved with status ``interrupted`` and the stop time, exit 3;
* at any other moment (start-up, assembling, writing): nothing is left
  behind, exit 130 and ``vfm: interrupted``.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.cli import EXIT_INTERRUPTED
from vfm_analysis.cli import sim as cli_sim
from vfm_analysis.results import files
from vfm_analysis.results.files import RESULT_FILES, load_result


def listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def one_error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A complete result directory of a short Case 3 run."""
    out = tmp_path_factory.mktemp("stored") / "run"
    files.save_result(simulate("proposed", paper(), t_end=0.02), out, argv=["vfm", "simulate"])
    return out


# ------------------------------------------------------------------ Ctrl-C

LONG_RUN = ["--case", "proposed", "--intervals", "100", "--t-end", "200", "--sample-rate", "10", "--progress"]


def test_ctrl_c_in_a_subprocess_saves_the_partial_result(tmp_path):
    # The same compiled kernel in this process first, so that the child loads it from numba's
    # cache instead of compiling while the test waits.
    simulate("proposed", paper(), intervals=100, t_end=1e-3)
    out = tmp_path / "run"
    argv = ["simulate", *LONG_RUN, "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "vfm_analysis", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    chunks = []
    reader = threading.Thread(target=lambda: chunks.extend(iter(lambda: proc.stderr.read1(4096), b"")), daemon=True)
    reader.start()
    # Interrupt once the progress bar shows simulated time, i.e. inside the time loop.
    progressed = re.compile(rb"(\d+\.\d\d)/200\.00 s")
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if any(float(m) > 0 for m in progressed.findall(b"".join(chunks))):
            break
        time.sleep(0.05)
    assert proc.poll() is None, b"".join(chunks).decode()
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=240)
    reader.join(timeout=10)
    err = b"".join(chunks).decode()
    assert code == cli_sim.EXIT_STOPPED, err
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert last.startswith("vfm: run stopped (status interrupted): interrupted at t = "), err

    stored = load_result(out)  # complete and consistent, though the run was not
    summary = json.loads((out / "summary.json").read_text())  # with the command line
    assert summary["status"] == "interrupted"
    stop = summary["stop_time"]
    assert 0 < stop < 200 and f"{stop:.6g}" in last
    t = stored.arrays()["t"]
    # Every sample up to the stop (10 Hz); t and the stop time are rounded differently (k * (m dt) vs (k m) dt).
    assert t[-1] <= stop * (1 + 1e-12) and stop < t[-1] + 0.1 + 1e-9
    assert all(np.all(np.isfinite(a)) for name, a in stored.arrays().items() if name != "lyapunov")
    assert summary["argv"] == ["vfm", *argv]
    assert stored.params.numerics.t_end == 200.0  # the configured run, which params.toml would repeat
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary sibling left


def test_ctrl_c_before_the_time_loop_leaves_nothing(cli, tmp_path, monkeypatch):
    def interrupted_at_start_up(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli_sim, "simulate", interrupted_at_start_up)
    code, out, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", tmp_path / "run")
    assert code == EXIT_INTERRUPTED and one_error_line(err) == "vfm: interrupted"
    assert listing(tmp_path) == []


def test_ctrl_c_while_writing_leaves_nothing_and_keeps_the_old_result(cli, tmp_path, monkeypatch, stored):
    old = tmp_path / "old"
    shutil.copytree(stored, old)
    before = {name: (old / name).read_bytes() for name in RESULT_FILES}
    real = files.write_result_files

    def interrupted_half_way(result, directory, **kwargs):
        real(result, directory, **kwargs)
        (Path(directory) / "summary.json").unlink()
        raise KeyboardInterrupt

    monkeypatch.setattr(files, "write_result_files", interrupted_half_way)
    for out, force in ((tmp_path / "new", []), (old, ["--force"])):
        code, _, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", out, *force)
        assert code == EXIT_INTERRUPTED and one_error_line(err) == "vfm: interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]
    assert {name: (old / name).read_bytes() for name in RESULT_FILES} == before


def test_ctrl_c_in_figures_stops_the_remaining_cases_and_draws_what_was_computed(cli, tmp_path, monkeypatch):
    ran = []

    def fake(case, params, **kwargs):
        ran.append(case)
        res = simulate(case, params, t_end=0.05)
        if case == "pid":  # Ctrl-C during the Case 2 run
            return dataclasses.replace(res, status="interrupted", stop_time=0.05, message="interrupted at t = 0.05 s")
        return res

    monkeypatch.setattr(cli_sim, "simulate", fake)
    out = tmp_path / "figs"
    code, _, err = cli("figures", "--out", out)
    assert code == cli_sim.EXIT_STOPPED and "interrupted" in one_error_line(err) and "not run: proposed" in err
    assert ran == ["open", "pid"]
    manifest = json.loads((out / "figures.json").read_text())
    assert manifest["not_run"] == ["proposed"] and manifest["runs"]["pid"]["status"] == "interrupted"
    assert sorted(manifest["figures"]) == sorted(p.name for p in out.glob("fig*.png"))


# --------------------------------------------------- funnel breach, divergence


def test_divergence_exits_3_with_the_finite_part_saved(cli, tmp_path):
    # k1 = 1e9 makes the joint far too stiff for the explicit step: the state overflows.
    config = tmp_path / "stiff.toml"
    config.write_text("[pid]\nk1 = 1e9\nk2 = 0.0\nk3 = 0.0\n")
    out = tmp_path / "run"
    code, _, err = cli("simulate", "--case", "pid", "--config", config, "--t-end", "1", "--out", out)
    assert code == cli_sim.EXIT_STOPPED and "status diverged" in one_error_line(err)
    stored = load_result(out)
    assert stored.status == "diverged" and 0 < stored.stop_time < 1
    assert all(np.all(np.isfinite(a)) for a in stored.arrays().values())


# ------------------------------------------------------------- damaged files


def _truncate(path: Path, keep: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


@pytest.mark.parametrize("name", RESULT_FILES)
@pytest.mark.parametrize("keep", [0.0, 0.02, 0.5, 0.98])
def test_a_truncated_result_file_is_refused_naming_it(tmp_path, stored, name, keep):
    damaged = tmp_path / "run"
    shutil.copytree(stored, damaged)
    _truncate(damaged / name, keep)
    with pytest.raises(ValueError) as info:
        load_result(damaged)
    message = str(info.value)
    assert name in message and len(message.splitlines()) == 1


def test_files_from_different_runs_are_refused(tmp_path, stored):
    other = tmp_path / "other"
    files.save_result(simulate("proposed", paper(), t_end=0.03), other)
    mixed = tmp_path / "mixed"
    shutil.copytree(stored, mixed)
    shutil.copy(other / "result.npz", mixed / "result.npz")
    with pytest.raises(ValueError, match="files from different runs"):
        load_result(mixed)


def test_a_result_with_missing_or_misshapen_arrays_is_refused(tmp_path, stored):
    damaged = tmp_path / "run"
    shutil.copytree(stored, damaged)
    data = load_result(stored).arrays()
    data["w"] = data["w"][:, :-1]
    np.savez(damaged / "result.npz", **data)
    with pytest.raises(ValueError, match=r"w has shape .* expected"):
        load_result(damaged)
    del data["w"]
    np.savez(damaged / "result.npz", **data)
    with pytest.raises(ValueError, match="expected"):
        load_result(damaged)
    np.save(damaged / "result.npz", np.zeros(3))  # a plain .npy under the archive's name
    os.replace(damaged / "result.npz.npy", damaged / "result.npz")
    with pytest.raises(ValueError, match="not an .npz archive"):
        load_result(damaged)


def test_an_edited_summary_status_is_refused(tmp_path, stored):
    damaged = tmp_path / "run"
    shutil.copytree(stored, damaged)
    summary = json.loads((damaged / "summary.json").read_text())
    summary["status"] = "done"
    (damaged / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ValueError, match="status 'done' is not one of completed"):
        load_result(damaged)


# ----------------------------------------------------- read-only, full disk


def _read_only(folder: Path, monkeypatch) -> None:
    """Make ``folder`` read-only; as root (permission bits do not bind) deny access as the kernel would."""
    folder.mkdir()
    folder.chmod(0o555)
    if os.access(folder, os.W_OK):
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **k: False if Path(p) == folder and mode & os.W_OK
                            else real(p, mode, **k))


def test_a_read_only_folder_is_refused_before_the_run(cli, tmp_path, monkeypatch):
    folder = tmp_path / "ro"
    _read_only(folder, monkeypatch)
    monkeypatch.setattr(cli_sim, "simulate", lambda *a, **k: pytest.fail("simulated into a read-only folder"))
    try:
        for argv in (["simulate", "--case", "open", "--t-end", "0.01", "--out", folder / "run"],
                     ["params", "--out", folder / "p.toml"],
                     ["figures", "--out", folder / "figs"]):
            code, out, err = cli(*argv)
            assert code == 2 and "is not writable" in one_error_line(err) and str(folder) in err
        assert listing(folder) == []
    finally:
        folder.chmod(0o755)


def test_a_folder_refusing_the_write_at_mkdir_leaves_nothing(cli, tmp_path, monkeypatch):
    # Permission bits say yes, the file system says no (root-squashed NFS, a read-only mount).
    folder = tmp_path / "nfs"
    folder.mkdir()
    real = Path.mkdir

    def refuse(self, *args, **kwargs):
        if self.parent == folder:
            raise PermissionError(errno.EROFS, "Read-only file system", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", refuse)
    code, _, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", folder / "run")
    line = one_error_line(err)
    assert code == 2 and f"cannot create a directory in {folder}: Read-only file system" in line
    assert listing(folder) == []


def _enospc(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize("failing", ["result.npz", "params.toml", "summary.json"])
def test_a_full_disk_leaves_nothing_half_written(cli, tmp_path, monkeypatch, stored, failing):
    if failing == "result.npz":
        monkeypatch.setattr(np, "savez", _enospc)
    else:
        real = Path.write_text
        monkeypatch.setattr(Path, "write_text", lambda self, *a, **k: _enospc() if self.name == failing
                            else real(self, *a, **k))
    for out in (tmp_path / "run", tmp_path / "new" / "folders" / "run"):  # folders made for it go too
        code, _, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", out)
        assert code == 2
        assert one_error_line(err) == f"vfm: error: {out / failing}: No space left on device"
        assert listing(tmp_path) == []
    # Replacing an existing result: the old one stays, byte for byte.
    old = tmp_path / "old"
    shutil.copytree(stored, old)
    before = listing(old), [(old / n).read_bytes() for n in RESULT_FILES]
    code, _, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--out", old, "--force")
    assert code == 2 and "No space left on device" in one_error_line(err)
    assert (listing(old), [(old / n).read_bytes() for n in RESULT_FILES]) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]


def test_a_full_disk_leaves_no_temporary_text_file(cli, tmp_path, monkeypatch):
    real = Path.write_text

    def half_then_full(self, text, *args, **kwargs):
        real(self, text[: len(text) // 2], *args, **kwargs)  # part of the file reaches the disk
        _enospc()

    monkeypatch.setattr(Path, "write_text", half_then_full)
    code, _, err = cli("params", "--out", tmp_path / "p.toml")
    assert code == 2 and one_error_line(err) == f"vfm: error: {tmp_path / 'p.toml'}: No space left on device"
    assert listing(tmp_path) == []


def test_save_result_api_leaves_nothing_on_a_full_disk(tmp_path, monkeypatch, stored):
    monkeypatch.setattr(np, "savez", _enospc)
    result = simulate("open", paper(), t_end=0.01)
    with pytest.raises(OSError) as info:
        files.save_result(result, tmp_path / "run")
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(tmp_path / "run" / "result.npz")
    assert listing(tmp_path) == []


# ------------------------------------------------------------------ NetCDF results of early stops and full disks


def _netcdf():
    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")


def test_netcdf_keeps_a_run_that_stopped_early(cli, tmp_path, monkeypatch):
    # A run stopped by Ctrl-C before its funnels were decided (None each): NetCDF writes them as -1.
    _netcdf()
    import xarray as xr

    real = simulate("proposed", paper(), t_end=0.02)
    stopped = dataclasses.replace(real, status="interrupted", message="interrupted by the user",
                                  stop_time=float(real.t[-1]), funnel_held=(None, True, None))
    monkeypatch.setattr(cli_sim, "simulate", lambda *args, **kwargs: stopped)
    out = tmp_path / "run"
    code, _, err = cli("simulate", "--case", "proposed", "--t-end", "0.02", "--format", "netcdf", "--out", out)
    assert code == cli_sim.EXIT_STOPPED and "status interrupted" in one_error_line(err)
    stored = load_result(out)
    assert stored.summary()["funnel_held"] == {"e1": None, "e2": True, "e3": None}
    with xr.open_dataset(out / "result.nc", engine="h5netcdf") as ds:
        assert ds.attrs["status"] == "interrupted"
        assert list(np.atleast_1d(ds.attrs["funnel_held"])) == [-1, 1, -1]
        assert np.array_equal(ds["w"].values, stored.w)


def test_netcdf_on_a_full_disk_is_one_line_and_leaves_nothing(cli, tmp_path, monkeypatch):
    _netcdf()
    from helpers_faults import full_disk

    hit = full_disk(monkeypatch, lambda name: name.endswith("result.nc"), allow=1000)
    out = tmp_path / "run"
    code, _, err = cli("simulate", "--case", "open", "--t-end", "0.01", "--format", "netcdf", "--out", out)
    assert hit, "result.nc was not written through Python's open (the HDF5 library wrote it by itself)"
    assert code == 2 and one_error_line(err) == f"vfm: error: {out / 'result.nc'}: No space left on device"
    assert listing(tmp_path) == []


@pytest.mark.parametrize("command", ["simulate", pytest.param("figures", marks=pytest.mark.slow)])  # figures: 40 s
def test_a_stop_in_the_first_step_is_never_said_at_t_0(cli, tmp_path, command):
    config = tmp_path / "c.toml"
    config.write_text("[pid]\nk1 = 1e300\n[numerics]\nt_end = 0.05\n")
    argv = ["--case", "pid"] if command == "simulate" else []
    code, _, err = cli(command, *argv, "--config", config, "--out", tmp_path / "out")
    assert code == 3, err
    assert "within the first step" in err and "t = 0 s" not in err, err
