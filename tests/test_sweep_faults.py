"""Sweeps under faults: full disks, dead workers, concurrent writers, real command-line clusters.

References: a row is a fact about a run, so a run that could not be
stored because of the machine (a full disk, a worker that died) must not
appear as a row at all (the next ``--resume`` repeats it), and the table of
a sweep must be the same bytes whatever executed it (serial, a
LocalCluster, a cluster started as ``dask scheduler`` + ``dask worker``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers_faults import ENOSPC_MESSAGE, full_disk, gated_sweep_process, run_cli, signal_when, strict_json

from vfm_analysis.studies import sweep

SPEC = """
[sweep]
case = "proposed"
runs = {runs}
seed = 9
metrics = ["funnel_held", "final_errors"]
[fixed.numerics]
t_end = {t_end}
[distributions]
plant.M = {{ distribution = "uniform", relative = 0.2 }}
plant.EI = {{ distribution = "uniform", relative = 0.1 }}
"""


def write_spec(folder: Path, runs: int = 6, t_end: float = 0.05) -> Path:
    path = folder / f"spec_{runs}_{t_end}.toml"
    path.write_text(SPEC.format(runs=runs, t_end=t_end))
    return path


def rows(out: Path) -> list[str]:
    return (out / sweep.TABLE_FILE).read_text().splitlines()[1:]


@pytest.fixture(scope="module")
def threaded_cluster():
    """A dask cluster of two worker threads in this process: the test's patches reach the workers."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0") as c:
        yield c.scheduler_address


# ------------------------------------------------------------------ full disk


@pytest.mark.parametrize("executor", ["serial", "dask"])
def test_a_full_disk_under_save_runs_stores_no_false_row_and_resume_repairs_it(tmp_path, capsys, monkeypatch,
                                                                               executor, request):
    spec = write_spec(tmp_path)
    out = tmp_path / "s"
    where = ["--serial"] if executor == "serial" else ["--scheduler", request.getfixturevalue("threaded_cluster")]
    with monkeypatch.context() as patch:
        hit = full_disk(patch, lambda name: f"{os.sep}runs{os.sep}" in name and name.endswith("result.npz"))
        code, _, err = run_cli(capsys, "sweep", spec, "--out", out, "--save-runs", "--no-progress", *where)
    assert hit, "the fault was not injected"
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "result.npz" in err and ENOSPC_MESSAGE in err and "--resume" in err  # names the file, says what to do
    assert rows(out) == []  # no row claims an error for runs that did not fail
    strict_json((out / "sweep.json").read_text())
    code, _, err = run_cli(capsys, "sweep", spec, "--out", out, "--save-runs", "--no-progress", "--resume", *where)
    assert code == 0, err
    fresh = tmp_path / "fresh"
    assert run_cli(capsys, "sweep", spec, "--out", fresh, "--save-runs", "--no-progress", "--serial")[0] == 0
    assert (out / "runs.csv").read_bytes() == (fresh / "runs.csv").read_bytes()


def test_a_full_disk_while_writing_the_table_names_it(tmp_path, capsys, monkeypatch):
    spec = write_spec(tmp_path)
    out = tmp_path / "s"
    real = open

    class Full:
        def __init__(self, handle):
            self.handle = handle

        def write(self, text):
            raise OSError(28, ENOSPC_MESSAGE)

        def __getattr__(self, name):
            return getattr(self.handle, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.handle.close()

    def table_full(file, mode="r", *args, **kwargs):
        handle = real(file, mode, *args, **kwargs)
        return Full(handle) if str(file).endswith("runs.csv") and mode == "a" else handle

    monkeypatch.setattr("builtins.open", table_full)
    code, _, err = run_cli(capsys, "sweep", spec, "--out", out, "--serial", "--no-progress")
    assert code == 2 and err.strip() == f"vfm: error: {out / 'runs.csv'}: {ENOSPC_MESSAGE}"


# ------------------------------------------------------------------ dead workers


def test_a_lost_worker_leaves_its_runs_for_resume_and_says_so_in_one_line(tmp_path, capsys, monkeypatch,
                                                                          threaded_cluster):
    from distributed.comm.core import CommClosedError

    spec = write_spec(tmp_path, runs=16)
    out = tmp_path / "s"
    real = sweep.run_chunk

    def dies_on_run_3(spec_, items):
        if any(i == 3 for i, _, _ in items):
            raise CommClosedError("worker tcp://127.0.0.1:4242 died")
        return real(spec_, items)

    with monkeypatch.context() as patch:
        patch.setattr("vfm_analysis.studies.sweep.execution.run_chunk", dies_on_run_3)
        code, _, err = run_cli(capsys, "sweep", write_spec(tmp_path, runs=16), "--out", out, "--scheduler",
                               threaded_cluster, "--no-progress")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "CommClosedError" in err and "could not be stored" in err
    stored = {int(r.split(",")[0]) for r in rows(out)}
    assert 3 not in stored and stored  # the dead worker's runs are missing, not rows with status "error"
    assert all(",error," not in r for r in rows(out))
    assert run_cli(capsys, "sweep", spec, "--out", out, "--scheduler", threaded_cluster, "--no-progress",
                   "--resume")[0] == 0
    assert {int(r.split(",")[0]) for r in rows(out)} == set(range(16))


@pytest.mark.slow  # dask retries the connection for its 15 s timeout
def test_an_unreachable_scheduler_is_one_line_and_leaves_nothing(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "s"
    code, _, err = run_cli(capsys, "sweep", write_spec(tmp_path), "--out", out, "--scheduler", "tcp://127.0.0.1:9",
                           "--no-progress")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "cannot connect" in err
    assert not out.exists()


# ------------------------------------------------------------------ concurrent writers


def test_two_concurrent_sweeps_on_one_folder_one_refused_the_other_complete(tmp_path):
    # The first sweep stores run 0, then waits at run 1 (tests/gated_sweep.py): the second command always
    # meets it writing, however long either takes to start (an event, not a race). The first is then stopped
    # and resumed to completion.
    spec = write_spec(tmp_path, runs=20, t_end=0.6)
    out = tmp_path / "s"
    gate = tmp_path / "gate"
    first = gated_sweep_process(gate, 1, "sweep", spec, "--out", out, "--serial", "--no-progress")
    argv = [sys.executable, "-m", "vfm_analysis", "sweep", str(spec), "--out", str(out), "--serial", "--no-progress"]
    seconds = []

    def second_refused():
        if gate.exists() and not seconds:
            seconds.append(subprocess.run(argv, capture_output=True, text=True, timeout=300))
        return bool(seconds)

    code = signal_when(first, second_refused, signal.SIGTERM)
    second = seconds[0]
    assert second.returncode == 2 and len(second.stderr.strip().splitlines()) == 1, second.stderr
    assert "another sweep is writing to" in second.stderr, second.stderr
    assert code == 128 + signal.SIGTERM, first.err()
    assert len(rows(out)) == 1  # the second sweep wrote nothing
    resumed = sweep.run(sweep.load_spec(spec), out, resume=True, serial=True, progress=False, log=None)
    assert resumed.reused == 1
    assert {int(r.split(",")[0]) for r in rows(out)} == set(range(20)) and len(rows(out)) == 20


def test_two_sweeps_started_together_on_a_new_folder_never_mix_their_rows(tmp_path):
    spec = write_spec(tmp_path, runs=30, t_end=0.6)
    out = tmp_path / "s"
    argv = [sys.executable, "-m", "vfm_analysis", "sweep", str(spec), "--out", str(out), "--serial", "--no-progress"]
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    # Whichever starts second is refused: by the lock while the first runs, or as a finished sweep after it.
    assert codes == [0, 2], results
    refused = next(err for p, (_, err) in zip(procs, results) if p.returncode == 2)
    assert ("another sweep is writing to" in refused or "already holds a sweep" in refused), refused
    assert len(rows(out)) == 30 and {int(r.split(",")[0]) for r in rows(out)} == set(range(30))


def test_a_held_lock_refuses_a_resume_and_touches_nothing(tmp_path):
    spec = sweep.load_spec(write_spec(tmp_path))
    out = tmp_path / "s"
    sweep.run(spec, out, serial=True, progress=False, log=None)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    lock = sweep.folder.FolderLock(out)
    lock.acquire()
    try:
        with pytest.raises(ValueError, match=f"another sweep is writing to {out}"):
            sweep.run(spec, out, resume=True, serial=True, progress=False, log=None)
    finally:
        lock.release()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _state(pid: str) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


def test_a_killed_sweep_leaves_no_stale_lock(tmp_path):
    spec = write_spec(tmp_path, runs=30, t_end=0.6)
    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "vfm_analysis", "sweep", str(spec), "--out", str(out), "--serial",
                             "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ((out / "runs.csv").exists() and len(rows(out)) >= 2):
        time.sleep(0.02)
    # The command runs in a child of the process started (vfm's supervisor), which dies with it: wait
    # for the child's end too (an event: its /proc entry gone) before resuming.
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 30
    while any(Path(f"/proc/{c}").exists() and "Z" not in _state(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.01)
    resumed = sweep.run(sweep.load_spec(spec), out, resume=True, serial=True, progress=False, log=None)
    assert resumed.total == 30 and len(rows(out)) == 30


# ------------------------------------------------------------------ executors give the same table


def test_statistics_are_printed_and_stored(tmp_path, capsys):
    out = tmp_path / "s"
    code, stdout, _ = run_cli(capsys, "sweep", write_spec(tmp_path), "--out", out, "--serial", "--no-progress")
    assert code == 0
    assert "were stored" not in stdout and "6 run now" in stdout
    stats = strict_json((out / "sweep.json").read_text())["statistics"]
    table = sweep.read_table(out / "runs.csv")
    e1 = [float(v) for v in table["final_e1"]]
    assert stats["runs"] == 6 and stats["status"] == {"completed": 6}
    assert stats["metrics"]["final_e1"]["min"] == float(f"{min(e1):.10g}")
    assert stats["metrics"]["final_e1"]["max"] == float(f"{max(e1):.10g}")
    assert f"{stats['metrics']['final_e1']['median']:.4g}" in stdout
    assert "funnels held" in stdout


def _start(argv, log: Path) -> subprocess.Popen:
    return subprocess.Popen(argv, stdout=open(log, "wb"), stderr=subprocess.STDOUT, start_new_session=True)


@pytest.mark.slow  # starts a scheduler and two worker processes (about 15 s on two shared cores)
def test_a_command_line_cluster_gives_the_serial_table(tmp_path, capsys):
    pytest.importorskip("distributed")
    dask = shutil.which("dask")
    if dask is None:
        pytest.skip("the dask command is not installed")
    spec = write_spec(tmp_path, runs=24, t_end=0.2)
    address_file = tmp_path / "scheduler.json"
    procs = [_start([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--dashboard-address", "127.0.0.1:0", "--scheduler-file",
                     str(address_file)], tmp_path / "scheduler.log")]
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not address_file.exists():
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for k in range(2):
            procs.append(_start([dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                                 "--no-dashboard"], tmp_path / f"worker{k}.log"))
        code, stdout, err = run_cli(capsys, "sweep", spec, "--out", tmp_path / "cluster", "--scheduler", address,
                                    "--workers", "2", "--no-progress")
        assert code == 0, err
        assert f"dask scheduler {address}" in stdout
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=30)
    assert run_cli(capsys, "sweep", spec, "--out", tmp_path / "serial", "--serial", "--no-progress")[0] == 0
    assert (tmp_path / "cluster" / "runs.csv").read_bytes() == (tmp_path / "serial" / "runs.csv").read_bytes()


def test_runs_are_grouped_into_a_few_tasks_per_worker_in_order():
    pending = list(range(200))
    chunks = sweep.cluster.chunks(pending, workers=2)
    assert [i for c in chunks for i in c] == pending  # every run once, in order
    assert len(chunks) == 2 * sweep.cluster.TASKS_PER_WORKER and len({len(c) for c in chunks}) == 1
    assert sweep.cluster.chunks([5, 7], workers=8) == [[5], [7]]


def test_a_sweep_large_enough_goes_to_dask_and_a_small_one_does_not(tmp_path, monkeypatch):
    called = []

    class Stop(Exception):
        pass

    def record(scheduler, workers, **options):
        called.append((scheduler, workers))
        raise Stop

    monkeypatch.setattr("vfm_analysis.studies.sweep.execution.start_client", record)
    monkeypatch.setattr("vfm_analysis.studies.sweep.execution.warm_up", lambda metrics=(): "ready")
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    big = sweep.load_spec(write_spec(tmp_path, runs=2000, t_end=4.0))  # ~60 s of runs by the estimate
    assert sweep.estimated_seconds(big) > 2 * sweep.STARTUP_S["local"]
    with pytest.raises(Stop):
        sweep.run(big, tmp_path / "big", progress=False, log=None)
    assert called == [(None, None)] and not (tmp_path / "big").exists()  # nothing left by a failed start
    small = sweep.load_spec(write_spec(tmp_path, runs=4, t_end=0.05))
    out = sweep.run(small, tmp_path / "small", progress=False, log=None)
    assert out.executor == "serial" and called == [(None, None)]
