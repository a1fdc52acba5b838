"""Serial against dask for one sweep, measured side by side in one run (not part of the tests).

    python benchmarks/sweep_speedup.py [SPEC.toml] [--workers K] [--repeats R]
    python benchmarks/sweep_speedup.py --cold [--runs 600] [--workers K] [--repeats R]

:func:`measure` is also the sweep rows of ``vfm bench`` (benchmarks/run.py): a
LocalCluster, and a cluster started from the command line as ``dask scheduler``
plus K ``dask worker`` processes on the loopback interface (the time of a sweep
on it counts from the sweep's start: the cluster is already running and its
workers have loaded the kernels once, as a user's would be after a first
sweep; that warm-up is timed apart).

Runs the sweep serially and on a LocalCluster of K workers (default 2), R
times each, alternating, and prints the wall times (cluster start-up
included: it is what a user waits for), the speed-up of the medians and
whether the tables are byte-for-byte identical. Default spec:
reports/configs/robustness_proposed.toml (200 runs).

``--cold`` (:func:`measure_cold`) times what a user waits for from the
shell: each sweep is a new ``vfm sweep`` process (``--serial`` against
``--workers K``, alternating), so interpreter start, imports, loading the
compiled kernels from numba's on-disk cache and the cluster's start are all
inside the time; it reports the wall time and the CPU time of the command
and every process it started, for the robustness spec with ``runs``
replaced (600 by default).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from vfm_analysis.studies import sweep

HERE = Path(__file__).resolve().parent


DEFAULT_SPEC = HERE.parent / "reports/configs/robustness_proposed.toml"


@contextmanager
def command_line_cluster(workers: int, scratch: Path):
    """``dask scheduler`` and ``workers`` ``dask worker`` processes on 127.0.0.1; yields the address."""
    dask = shutil.which("dask")
    if dask is None:
        raise OSError("the dask command is not installed (pip install -e '.[sweep]')")
    address_file = scratch / "scheduler.json"
    procs, logs = [], []

    def start(argv, log):
        logs.append(open(scratch / log, "wb"))  # noqa: SIM115 - closed in the finally below
        procs.append(subprocess.Popen(argv, stdout=logs[-1], stderr=subprocess.STDOUT, start_new_session=True))

    try:
        start([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
               "--dashboard-address", "127.0.0.1:0", "--scheduler-file",
               str(address_file)], "scheduler.log")
        deadline = time.monotonic() + 120
        while not address_file.exists():
            if time.monotonic() > deadline or procs[0].poll() is not None:
                raise OSError("the dask scheduler did not start (see its log)")
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        for k in range(workers):
            start([dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                  f"worker{k}.log")
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)
        yield address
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
        for handle in logs:
            handle.close()


def measure(spec_path: Path = DEFAULT_SPEC, *, workers: int = 2, repeats: int = 3, cli_cluster: bool = True,
            log=None) -> dict:
    """Medians of serial, LocalCluster and (optionally) command-line cluster sweeps, alternating, in one run.

    Returns wall times [s] of every repeat, the speed-ups of the medians (serial / dask) and whether
    every table is byte-for-byte the serial one.
    """
    spec = sweep.load_spec(spec_path)
    sweep.warm_up(spec.metrics)  # the compiled kernel (and metrics) here, as the workers' warm-up does in theirs
    kinds = ["serial", "local"] + (["cli"] if cli_cluster else [])
    times = {kind: [] for kind in kinds}
    tables = {}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        cluster = command_line_cluster(workers, scratch) if cli_cluster else None
        address = cluster.__enter__() if cluster is not None else None
        warm_up_s = None
        try:
            if address is not None:
                # A running cluster, as a user's would be after its first sweep: its workers load the
                # kernels and python-control once, untimed, as this process did above (the time is
                # returned: the first sweep of a freshly started cluster pays it).
                from distributed import Client

                start = time.perf_counter()
                with Client(address, timeout=60) as client:
                    client.run(sweep.warm_up, spec.metrics)
                warm_up_s = time.perf_counter() - start
            for r in range(repeats):
                for kind in kinds:
                    out = scratch / f"{kind}{r}"
                    options = {"serial": {"serial": True}, "local": {"workers": workers},
                               "cli": {"scheduler": address}}[kind]
                    start = time.perf_counter()
                    sweep.run(spec, out, progress=False, log=None, **options)
                    times[kind].append(time.perf_counter() - start)
                    tables.setdefault(kind, (out / sweep.TABLE_FILE).read_bytes())
                    if log:
                        log(f"  sweep {kind:6s} run {r + 1}: {times[kind][-1]:.2f} s")
        finally:
            if cluster is not None:
                cluster.__exit__(None, None, None)
    medians = {kind: statistics.median(v) for kind, v in times.items()}
    return {"spec": str(Path(spec_path).name), "runs": spec.runs, "workers": workers, "repeats": repeats,
            "wall_s": times, "median_s": medians, "cli_worker_warm_up_s": warm_up_s,
            "speedup": {kind: medians["serial"] / medians[kind] for kind in kinds if kind != "serial"},
            "tables_identical": {kind: tables[kind] == tables["serial"] for kind in kinds if kind != "serial"}}


def _spec_with_runs(spec_path: Path, runs: int, folder: Path) -> Path:
    """A copy of ``spec_path`` in ``folder`` with ``runs = RUNS`` (its config path made absolute)."""
    import re

    text = Path(spec_path).read_text(encoding="utf-8")
    text, n = re.subn(r"(?m)^runs = \d+$", f"runs = {runs}", text)
    if n != 1:
        raise ValueError(f"{spec_path}: no single 'runs = N' line to replace")
    if re.search(r"(?m)^config = ", text):
        raise ValueError(f"{spec_path}: a spec with sweep.config is not supported here")
    path = folder / f"{Path(spec_path).stem}_{runs}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def measure_cold(spec_path: Path = DEFAULT_SPEC, *, runs: int = 600, workers: int = 2, repeats: int = 3,
                 log=None) -> dict:
    """Serial against ``--workers K``, each a new ``vfm sweep`` process, alternating, in one run.

    Returns the wall and CPU times [s] of every repeat (CPU: user + system of the command and of every
    process it waited for, the dask workers included), their medians, the speed-up of the median wall
    times (serial / workers) and whether every table is byte-for-byte the serial one.
    """
    import resource
    import sys

    kinds = ("serial", "workers")
    wall = {k: [] for k in kinds}
    cpu = {k: [] for k in kinds}
    tables = {}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        spec = _spec_with_runs(spec_path, runs, scratch)
        for r in range(repeats):
            for kind in kinds:
                out = scratch / f"{kind}{r}"
                how = ["--serial"] if kind == "serial" else ["--workers", str(workers)]
                argv = [sys.executable, "-m", "vfm_analysis", "sweep", str(spec), "--out", str(out), *how,
                        "--no-progress"]
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.perf_counter()
                proc = subprocess.run(argv, capture_output=True, text=True, timeout=1800)
                wall[kind].append(time.perf_counter() - start)
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpu[kind].append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
                if proc.returncode != 0:
                    raise OSError(f"vfm sweep {' '.join(how)} exited {proc.returncode}: {proc.stderr[-500:]}")
                tables.setdefault(kind, (out / sweep.TABLE_FILE).read_bytes())
                if log:
                    log(f"  cold {kind:7s} run {r + 1}: wall {wall[kind][-1]:.2f} s, cpu {cpu[kind][-1]:.2f} s")
    medians = {k: statistics.median(v) for k, v in wall.items()}
    return {"spec": Path(spec_path).name, "runs": runs, "workers": workers, "repeats": repeats,
            "wall_s": wall, "cpu_s": cpu, "median_wall_s": medians,
            "median_cpu_s": {k: statistics.median(v) for k, v in cpu.items()},
            "speedup": medians["serial"] / medians["workers"],
            "tables_identical": tables["workers"] == tables["serial"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec", nargs="?", type=Path, default=HERE.parent / "reports/configs/robustness_proposed.toml")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--cold", action="store_true", help="each sweep a new vfm sweep process")
    parser.add_argument("--runs", type=int, default=600, help="runs of the spec with --cold (default 600)")
    args = parser.parse_args()
    if args.cold:
        m = measure_cold(args.spec, runs=args.runs, workers=args.workers, repeats=args.repeats,
                         log=lambda s: print(s, flush=True))
        print(f"{m['runs']} runs, cold: median wall serial {m['median_wall_s']['serial']:.2f} s, "
              f"{args.workers} workers {m['median_wall_s']['workers']:.2f} s, speed-up {m['speedup']:.2f}x; "
              f"median CPU serial {m['median_cpu_s']['serial']:.2f} s, workers {m['median_cpu_s']['workers']:.2f} s; "
              f"tables identical: {m['tables_identical']}")
        return
    spec = sweep.load_spec(args.spec)
    sweep.warm_up(spec.metrics)  # the compiled kernel (and metrics) here, as the workers' warm-up does in theirs
    times = {"serial": [], "dask": []}
    tables = {}
    with tempfile.TemporaryDirectory() as scratch:
        for r in range(args.repeats):
            for kind in ("serial", "dask"):
                out = Path(scratch) / f"{kind}{r}"
                start = time.perf_counter()
                options = {"serial": True} if kind == "serial" else {"workers": args.workers}
                sweep.run(spec, out, progress=False, log=None, **options)
                times[kind].append(time.perf_counter() - start)
                tables.setdefault(kind, (out / sweep.TABLE_FILE).read_bytes())
                print(f"{kind:6s} run {r + 1}: {times[kind][-1]:.2f} s", flush=True)
    serial, dask = statistics.median(times["serial"]), statistics.median(times["dask"])
    print(f"{spec.runs} runs, estimated serial cost {sweep.estimated_seconds(spec):.1f} s")
    print(f"median serial {serial:.2f} s, dask LocalCluster of {args.workers} workers {dask:.2f} s, "
          f"speed-up {serial / dask:.2f}x; tables identical: {tables['serial'] == tables['dask']}")


if __name__ == "__main__":
    main()
