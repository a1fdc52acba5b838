"""Hostile inputs: sizes refused before anything is allocated or read, files that are not files, API gaps.

Each refusal is checked the way a user meets it: one line, exit 2, nothing
written; and where the danger is memory or a hang, the allocation or the
read is made to fail loudly if it is reached (``np.linspace`` patched, a
FIFO with no writer run in a subprocess with a bound), so that the test
proves the check comes first.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers_faults import listing, run_cli

from vfm_analysis import paper, simulate
from vfm_analysis.model import params as params_module
from vfm_analysis.studies import sweep


def assert_one_line(code, err, fragment=None):
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("vfm: error: "), err
    if fragment is not None:
        assert fragment in lines[0], lines[0]


# ------------------------------------------------------------------ sizes

HUGE_SPECS = {
    "grid num = 1e8": {"grid": {"plant.M": {"start": 0.01, "stop": 0.05, "num": 100_000_000}}},
    "grid num = 1e9": {"grid": {"plant.M": {"start": 0.01, "stop": 0.05, "num": 1_000_000_000}}},
    "two ranges of 1e4 (1e8 points)": {"grid": {"plant.M": {"start": 0.01, "stop": 0.05, "num": 10_000},
                                                "plant.EI": {"start": 0.1, "stop": 0.3, "num": 10_000}}},
    "runs = 1e9": {"sweep": {"runs": 1_000_000_000, "seed": 1},
                   "distributions": {"plant.M": {"distribution": "uniform", "relative": 0.1}}},
    "uniform from -1e308 to 1e308": {"sweep": {"runs": 4, "seed": 1},
                                     "distributions": {"plant.M": {"distribution": "uniform", "low": -1e308,
                                                                   "high": 1e308}}},
    "grid of 0 points": {"grid": {"plant.M": {"start": 0.01, "stop": 0.05, "num": 0}}},
}


@pytest.mark.parametrize("name", list(HUGE_SPECS))
def test_huge_sweeps_are_refused_before_anything_is_allocated(monkeypatch, name):
    def no_allocation(*args, **kwargs):
        raise AssertionError("the grid was allocated before its size was checked")

    monkeypatch.setattr(np, "linspace", no_allocation)
    monkeypatch.setattr(np, "geomspace", no_allocation)
    tables = {k: dict(v) for k, v in HUGE_SPECS[name].items()}
    head = {"case": "proposed", **tables.pop("sweep", {})}
    with pytest.raises(ValueError) as info:
        sweep.parse_spec({"sweep": head, **tables})
    assert "\n" not in str(info.value)


CLI_SIZES = {
    "bode --points 1e7": (["bode", "--case", "plant", "--input", "tau", "--output", "theta", "--points", "10000000"],
                          "--points must be at most"),
    "bode --intervals 20000": (["bode", "--case", "plant", "--input", "tau", "--output", "theta", "--model", "fd",
                                "--intervals", "20000"], "--intervals must be at most"),
    "eig --intervals 20000": (["eig", "--case", "proposed", "--intervals", "20000"], "--intervals must be at most"),
    "convergence --fd-sizes 10,20000": (["convergence", "--fd-sizes", "10,20000"], "--fd-sizes must stay at or below"),
    "sweep --workers 10000": (["sweep", "SPEC", "--workers", "10000"], "at most"),
}


@pytest.mark.parametrize("name", list(CLI_SIZES))
def test_sizes_on_the_command_line_are_refused_at_once(tmp_path, capsys, monkeypatch, name):
    argv, fragment = CLI_SIZES[name]
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\ncase = "proposed"\n[grid]\n"proposed.kp1" = [30, 40]\n')
    argv = [str(spec) if a == "SPEC" else a for a in argv]

    def forbidden(*args, **kwargs):
        raise AssertionError("nothing should be computed")

    monkeypatch.setattr("vfm_analysis.linear.analysis.eigen_summary", forbidden)
    monkeypatch.setattr("vfm_analysis.linear.analysis.bode_data", forbidden)
    monkeypatch.setattr("vfm_analysis.linear.analysis.convergence_study", forbidden)
    monkeypatch.setattr("vfm_analysis.studies.sweep.execution.start_client", forbidden)
    out = [] if argv[0] == "eig" else ["--out", tmp_path / "out"]
    code, _, err = run_cli(capsys, *argv, *out)
    assert_one_line(code, err, fragment)
    assert listing(tmp_path) == ["spec.toml"]


CONFIG_SIZES = {
    "eig: [numerics] intervals = 20000": (["eig", "--case", "proposed"], "[numerics]\nintervals = 20000\n",
                                          "[numerics] intervals = 20000"),
    "bode: [numerics] intervals = 20000": (["bode", "--case", "plant", "--input", "tau", "--output", "theta",
                                            "--model", "fd", "--out", "OUT"], "[numerics]\nintervals = 20000\n",
                                           "[numerics] intervals = 20000"),
    "eig --slowest: [numerics] intervals = 1e5": (["eig", "--case", "proposed", "--slowest", "5"],
                                                  "[numerics]\nintervals = 100000\n", "at most 10000"),
    "eig --slowest --intervals 1e5": (["eig", "--case", "proposed", "--slowest", "5", "--intervals", "100000"], "",
                                      "--intervals must be at most 10000"),
    "simulate: modal damping at N = 5000": (["simulate", "--case", "open", "--t-end", "0.01", "--out", "OUT"],
                                            "[plant]\nzeta = 0.01\n[numerics]\nintervals = 5000\n",
                                            "dense 5000 x 5000"),
    "simulate: Kelvin-Voigt under RK4 at N = 5000": (["simulate", "--case", "open", "--t-end", "0.001",
                                                      "--integrator", "rk4", "--out", "OUT"],
                                                     "[plant]\neta = 1e-6\n[numerics]\nintervals = 5000\n",
                                                     "dense 5000 x 5000"),
}


@pytest.mark.parametrize("name", list(CONFIG_SIZES))
def test_sizes_from_a_config_are_bounded_before_any_matrix_is_built(tmp_path, capsys, monkeypatch, name):
    argv, config, fragment = CONFIG_SIZES[name]
    path = tmp_path / "big.toml"
    path.write_text(config)
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv] + (["--config", str(path)] if config else [])

    def forbidden(*args, **kwargs):
        raise AssertionError("a matrix was built before the size was checked")

    from vfm_analysis.linear import eigen
    from vfm_analysis.simulation import simulate as simulate_module

    monkeypatch.setattr("vfm_analysis.linear.analysis.eigen_summary", forbidden)
    monkeypatch.setattr("vfm_analysis.linear.analysis.bode_data", forbidden)
    monkeypatch.setattr(eigen, "sparse_second_order", forbidden)
    monkeypatch.setattr(simulate_module, "damping_matrix", forbidden)
    monkeypatch.setattr(simulate_module, "_check_damping_step", forbidden)
    code, _, err = run_cli(capsys, *argv)
    assert_one_line(code, err, fragment)
    assert listing(tmp_path) == ["big.toml"]


def test_plant_system_bounds_its_grid_before_allocating_it(monkeypatch):
    from vfm_analysis.model import fd
    from vfm_analysis.simulation.plant import plant_system

    def forbidden(*args, **kwargs):
        raise AssertionError("the grid was allocated before its size was checked")

    monkeypatch.setattr(fd.Grid, "make", forbidden)
    # 0 and 2.5 are refused by plant_system's own check of N (an integer of at least 4), before the size guard.
    for intervals, fragment in ((10**9, "intervals = 1000000000 needs about"), (0, "integer of at least 4"),
                                (2.5, "integer of at least 4")):
        with pytest.raises(ValueError, match=fragment) as info:
            plant_system(intervals=intervals)
        assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="dense 5000 x 5000"):
        plant_system(paper().replace(plant={"zeta": 0.01}), intervals=5000)


def test_the_slowest_eigenvalues_api_bounds_its_size(monkeypatch):
    from vfm_analysis.linear import eigen

    monkeypatch.setattr(eigen, "sparse_second_order", lambda *a, **k: pytest.fail("assembled before the check"))
    with pytest.raises(ValueError, match="at most 10000 intervals"):
        eigen.slowest_eigenvalues("proposed", intervals=100_000)


# ------------------------------------------------------------------ files that are not TOML files


def _limit_memory() -> None:
    import resource

    limit = 3 * 1024**3
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _fifo(tmp_path: Path) -> Path:
    path = tmp_path / "fifo.toml"
    os.mkfifo(path)
    return path


NOT_FILES = {
    "/dev/zero": lambda tmp: Path("/dev/zero"),
    "/dev/urandom": lambda tmp: Path("/dev/urandom"),
    "a FIFO with no writer": _fifo,
    "a 2 MB file": lambda tmp: (tmp / "big.toml", (tmp / "big.toml").write_text("# x\n" * 500_000))[0],
    "a directory": lambda tmp: tmp,
}


@pytest.mark.parametrize("command", ["simulate", "sweep"])
@pytest.mark.parametrize("name", list(NOT_FILES))
def test_a_config_or_spec_that_is_not_a_small_regular_file_is_refused_at_once(tmp_path, name, command):
    if name.startswith("/dev/") and not Path(name).exists():
        pytest.skip(f"{name} is not available here")
    path = NOT_FILES[name](tmp_path)
    if command == "simulate":
        argv = ["simulate", "--case", "open", "--config", path, "--out", tmp_path / "never"]
    else:
        argv = ["sweep", path, "--out", tmp_path / "never"]
    # In a subprocess, bounded in time and memory: an unguarded read of a FIFO blocks for ever, of /dev/zero
    # grows until memory runs out (on a shared machine, everyone's); 3 GB of address space is plenty for a refusal.
    proc = subprocess.run([sys.executable, "-m", "vfm_analysis", *map(str, argv)], capture_output=True, text=True,
                          timeout=120, preexec_fn=_limit_memory)
    assert_one_line(proc.returncode, proc.stderr)
    assert not (tmp_path / "never").exists()


NESTED = {
    "arrays nested 10000 deep": "a = " + "[" * 10_000 + "]" * 10_000 + "\n",
    "inline tables nested 10000 deep": "a = " + "{b = " * 10_000 + "1" + "}" * 10_000 + "\n",
}


@pytest.mark.parametrize("name", list(NESTED))
def test_deeply_nested_toml_is_a_bad_input_not_an_internal_error(tmp_path, capsys, name):
    config = tmp_path / "deep.toml"
    config.write_text(NESTED[name])
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--config", config, "--out", tmp_path / "never")
    assert_one_line(code, err)
    spec = tmp_path / "spec.toml"
    spec.write_text(NESTED[name])
    code, _, err = run_cli(capsys, "sweep", spec, "--out", tmp_path / "never")
    assert_one_line(code, err)
    assert not (tmp_path / "never").exists()


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    config = tmp_path / "bom.toml"
    config.write_bytes("\ufeff[plant]\nM = 0.04\n".encode("utf-8"))
    assert params_module.load(config).plant.M == 0.04
    spec = tmp_path / "spec.toml"
    spec.write_bytes('\ufeff[sweep]\ncase = "pid"\n[grid]\n"pid.k1" = [30, 40]\n'.encode("utf-8"))
    assert sweep.load_spec(spec).runs == 2


def test_a_file_that_is_not_utf8_is_refused_in_one_line(tmp_path, capsys):
    config = tmp_path / "latin1.toml"
    config.write_bytes("[plant]\n# caf\xe9\nM = 0.04\n".encode("latin-1"))
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--config", config, "--out", tmp_path / "never")
    assert_one_line(code, err, "not UTF-8")


# ------------------------------------------------------------------ API gaps

BAD_T_END = {
    "t_end=True": (True, "t_end must be a number"),
    "t_end='4'": ("4", "t_end must be a number"),
    "t_end=1e-9 (fewer than one step)": (1e-9, "shorter than one time step"),
}


@pytest.mark.parametrize("name", list(BAD_T_END))
def test_simulate_refuses_a_t_end_it_cannot_honour(name):
    value, fragment = BAD_T_END[name]
    with pytest.raises(ValueError, match=fragment):
        simulate("proposed", paper(), t_end=value)


NUMPY_SCALARS = {
    "np.float64": ({"plant": {"M": np.float64(0.05)}}, ("plant", "M"), 0.05),
    "np.float32": ({"plant": {"M": np.float32(0.5)}}, ("plant", "M"), 0.5),  # 0.5 is exact in float32
    "np.int64 for a real value": ({"plant": {"M": np.int64(1)}}, ("plant", "M"), 1.0),
    "np.int64 for intervals": ({"numerics": {"intervals": np.int64(20)}}, ("numerics", "intervals"), 20),
}


@pytest.mark.parametrize("name", list(NUMPY_SCALARS))
def test_params_replace_accepts_numpy_scalars(name):
    groups, (table, key), expected = NUMPY_SCALARS[name]
    p = paper().replace(**groups)
    value = getattr(getattr(p, table), key)
    assert value == expected and type(value) is type(expected)


@pytest.mark.parametrize("value", [np.bool_(True), np.float64("nan")])
def test_params_replace_still_refuses_numpy_bools_and_nan(value):
    with pytest.raises(ValueError, match="plant.M"):
        paper().replace(plant={"M": value})


@pytest.mark.parametrize("value", [123, b"[plant]\nM = 0.04\n", None])
def test_from_toml_of_something_else_than_text_is_a_value_error(value):
    with pytest.raises(ValueError, match="must be text"):
        params_module.from_toml(value)


# ------------------------------------------------------------------ messages and exit codes

CORRUPT_SWEEP_JSON = {
    "truncated": "{",
    "an array": "[]",
    "spec not an object": '{"spec": 1}',
    "spec without parameters": '{"spec": {"kind": "grid", "case": "pid"}}',
    "grid not matching its parameters": '{"spec": {"kind": "grid", "case": "pid", "parameters": ["pid.k1"], '
                                        '"grid": []}}',
    "unknown kind": '{"spec": {"kind": "lattice", "case": "pid", "parameters": [], "grid": []}}',
}


@pytest.mark.parametrize("name", list(CORRUPT_SWEEP_JSON))
def test_plotting_a_sweep_with_a_corrupt_sweep_json_is_one_line(tmp_path, capsys, name):
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "sweep.json").write_text(CORRUPT_SWEEP_JSON[name])
    (folder / "runs.csv").write_text("run,case,status,message\n")
    code, _, err = run_cli(capsys, "sweep", "--plot", folder)
    assert_one_line(code, err, "sweep.json")


def test_a_closed_stdout_is_one_line_exit_2():
    # `vfm params >&-`: the interpreter starts without a standard output.
    command = f"exec {sys.executable} -m vfm_analysis params >&-"
    proc = subprocess.run(["sh", "-c", command], stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == ["vfm: error: <stdout>: standard output is closed"]


def test_a_bare_singular_matrix_is_explained(tmp_path, capsys, monkeypatch):
    def singular(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr("vfm_analysis.linear.analysis.eigen_summary", singular)
    code, _, err = run_cli(capsys, "eig", "--case", "proposed")
    assert_one_line(code, err, "a linear solve of the model failed (Singular matrix)")
    assert "[plant]" in err


def test_debug_keeps_exit_2_for_a_bad_input(tmp_path, capsys):
    code, _, err = run_cli(capsys, "--debug", "simulate", "--case", "open", "--intervals", "3", "--out", tmp_path / "r")
    assert code == 2 and "Traceback" in err and "numerics.intervals must be at least 4" in err
    assert listing(tmp_path) == []


# ------------------------------------------------------------------ --scheduler at something that is not a scheduler


@pytest.fixture
def loopback():
    """Start loopback TCP servers that are not dask schedulers: ``start(kind)`` returns a port.

    ``silent`` accepts and never answers, ``echo`` sends back what it gets, ``garbage`` sends bytes that
    are no dask message. Every socket is closed at the end of the test."""
    import socket
    import threading

    sockets, stop = [], threading.Event()

    def start(kind):
        server = socket.socket()
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        server.settimeout(0.2)
        sockets.append(server)

        def handle(conn):
            conn.settimeout(0.2)
            sockets.append(conn)
            if kind == "garbage":
                conn.sendall(b"\xff" * 64 + b"HTTP/1.1 200 OK\r\n\r\nhello")
            while not stop.is_set():
                try:
                    data = conn.recv(4096)
                except OSError:
                    continue
                if not data:
                    return
                if kind == "echo":
                    conn.sendall(data)

        def serve():
            while not stop.is_set():
                try:
                    conn, _ = server.accept()
                except OSError:
                    continue
                threading.Thread(target=handle, args=(conn,), daemon=True).start()

        threading.Thread(target=serve, daemon=True).start()
        return server.getsockname()[1]

    yield start
    stop.set()
    for s in sockets:
        s.close()


NOT_SCHEDULERS = {
    "a server that accepts and never answers": (lambda start: f"tcp://127.0.0.1:{start('silent')}", "handshake"),
    "an echo server": (lambda start: f"tcp://127.0.0.1:{start('echo')}", "not a dask scheduler"),
    "a server sending garbage": (lambda start: f"tcp://127.0.0.1:{start('garbage')}", "is it a dask scheduler"),
    "tls:// at a silent server": (lambda start: f"tls://127.0.0.1:{start('silent')}", "dask scheduler"),
    "ucx://": (lambda start: "ucx://127.0.0.1:1234", "ucx"),
    "port 99999": (lambda start: "tcp://127.0.0.1:99999", "port 99999 is not from 1 to 65535"),
    "port -5": (lambda start: "tcp://127.0.0.1:-5", "port -5 is not from 1 to 65535"),
    "garbage": (lambda start: "::garbage::", "expected tcp://HOST:PORT"),
}


@pytest.mark.parametrize("name", list(NOT_SCHEDULERS))
def test_scheduler_that_is_not_a_dask_scheduler_is_one_line(tmp_path, capsys, monkeypatch, loopback, name):
    address, fragment = NOT_SCHEDULERS[name]
    # A bound on the silent server, not a timing.
    monkeypatch.setattr("vfm_analysis.studies.sweep.cluster.HANDSHAKE_TIMEOUT_S", 1.0)
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\ncase = "proposed"\n[fixed.numerics]\nt_end = 0.01\n[grid]\n"proposed.kp1" = [30, 40]\n')
    monkeypatch.setattr("vfm_analysis.studies.sweep.execution.run_chunk", lambda *a, **k: pytest.fail("a run started"))
    code, _, err = run_cli(capsys, "sweep", spec, "--scheduler", address(loopback), "--no-progress",
                           "--out", tmp_path / "out")
    assert_one_line(code, err, fragment)
    assert listing(tmp_path) == ["spec.toml"]


# ------------------------------------------------------------------ bad input that was an internal error


def test_slowest_on_a_model_that_cannot_be_factored_is_one_line(tmp_path, capsys):
    config = tmp_path / "stiff.toml"
    config.write_text("[plant]\nEI = 1e300\n")
    code, _, err = run_cli(capsys, "eig", "--case", "proposed", "--slowest", "3", "--intervals", "40",
                           "--config", config)
    assert_one_line(code, err, "cannot be factored")


def _stored_sweep(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\ncase = "proposed"\nmetrics = ["funnel_held"]\n[fixed.numerics]\nt_end = 0.01\n'
                    '[grid]\n"proposed.kp1" = [30, 40]\n')
    out = tmp_path / "s"
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--out", out)[0] == 0
    return spec, out


@pytest.mark.parametrize("index", ["9" * 400, "-7", "2", "1e0", "٣"],
                         ids=["400 digits", "-7", "= runs", "1e0", "a non-ASCII digit"])
def test_a_tampered_run_index_is_refused_on_resume(tmp_path, capsys, index):
    spec, out = _stored_sweep(tmp_path, capsys)
    table = out / "runs.csv"
    header, first, second = table.read_text(encoding="utf-8").splitlines(keepends=True)
    table.write_text(header + first + index + second[second.index(","):], encoding="utf-8")
    before = table.read_bytes()
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--resume", "--out", out)
    assert_one_line(code, err, "not an integer from 0 to 1")
    assert table.read_bytes() == before


def test_a_table_that_is_not_utf8_is_one_line_naming_it(tmp_path, capsys):
    spec, out = _stored_sweep(tmp_path, capsys)
    table = out / "runs.csv"
    table.write_bytes(table.read_bytes() + b"\xff\xfe,\n")
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--resume", "--out", out)
    assert_one_line(code, err, "runs.csv is not UTF-8 text")


def test_report_refusals_and_full_disks_are_one_line_exit_2(tmp_path, capsys, monkeypatch):
    import errno

    from vfm_analysis import reporting

    def full(out, progress=True):
        raise OSError(errno.ENOSPC, "No space left on device", str(out / "paper_reproduction.md"))

    monkeypatch.setattr(reporting, "writers", lambda: [("paper", full)])
    code, _, err = run_cli(capsys, "report", "--out", tmp_path / "r", "--no-progress")
    assert_one_line(code, err, "report paper: ")
    assert "No space left on device" in err


def test_a_huge_damping_is_not_allowed_dt_at_most_0(tmp_path, capsys):
    config = tmp_path / "eta.toml"
    config.write_text("[plant]\neta = 1e300\n")
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.01", "--integrator", "rk4",
                           "--config", config, "--out", tmp_path / "out")
    assert_one_line(code, err, "plant.eta = 1e+300")
    assert "dt <= 0 s" not in err and "lower plant.eta" in err
    assert listing(tmp_path) == ["eta.toml"]


def test_spillover_refuses_an_absurd_gain_before_computing(tmp_path, capsys, monkeypatch):
    from vfm_analysis.spillover import study

    def forbidden(*args, **kwargs):
        raise AssertionError("the study ran before the refusal")

    monkeypatch.setattr(study, "run", forbidden)
    config = tmp_path / "c.toml"
    config.write_text("[proposed]\nkd3 = 1e300\n")
    code, _, err = run_cli(capsys, "spillover", "--config", config, "--out", tmp_path / "sp")
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "cannot be computed" in err and "1000 Hz" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]
