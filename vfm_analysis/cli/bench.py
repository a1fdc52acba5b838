"""``vfm bench``: the benchmark suite of ``benchmarks/run.py``.

Runs every row of the performance targets in fresh one-thread child
processes, prints the table, writes ``benchmarks/results.json`` and, with
``--report``, ``reports/performance.md``. Needs the source checkout (the
baseline lives in ``benchmarks/``). Takes a few minutes; not part of the tests.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["register", "run_bench", "load_benchmarks", "results_path_for", "measure_for"]


def register(subparsers) -> None:
    """Add ``bench`` to the ``vfm`` parser."""
    p = subparsers.add_parser(
        "bench", help="run the benchmarks (speed, memory, baseline ratio) and write benchmarks/results.json",
        description="Run the benchmark suite of benchmarks/run.py: the simulator on the paper's grid and on "
                    "fine grids, the plain Radau baseline, peak memory, vfm eig and a Bode computation; print "
                    "the table and write benchmarks/results.json.",
    )
    p.add_argument("--report", action="store_true",
                   help="also regenerate reports/performance.md and reports/figures/performance/")
    p.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    p.add_argument("--results", type=Path, default=None, metavar="FILE",
                   help="where to write the JSON (default benchmarks/results.json of the checkout, or "
                        "DIR/benchmark_results.json with --reports-dir DIR elsewhere)")
    p.add_argument("--reports-dir", type=Path, default=None, metavar="DIR",
                   help="reports directory for --report (default reports/ of the checkout)")
    p.add_argument("--force", action="store_true",
                   help="replace a --results FILE that was not written by vfm bench")
    p.add_argument("--commands", action="store_true",
                   help="measure only the rows spillover_command and report_command (vfm spillover and vfm "
                        "report against the previous version, many minutes) and put them into the existing "
                        "results file, whose other rows are kept")
    p.set_defaults(func=run_bench)


#: Keys of the JSON that vfm bench writes: an existing --results file without them is not ours.
RESULT_KEYS = ("generated", "command", "environment", "rows")


def _written_by_bench(path: Path) -> bool:
    """Whether ``path`` is a results file of vfm bench (a JSON object with :data:`RESULT_KEYS`)."""
    import json

    try:
        if path.stat().st_size > 64 * 1024 * 1024:
            return False
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and all(k in data for k in RESULT_KEYS)


def load_benchmarks():
    """The module ``benchmarks/run.py`` of the source checkout; OSError if there is none."""
    import importlib.util
    import sys

    from vfm_analysis.reporting.performance import benchmarks_dir

    path = benchmarks_dir() / "run.py"
    if not path.is_file():
        raise OSError(f"{path} not found: the benchmarks need the source checkout (pip install -e .)")
    name = "vfm_benchmarks_run"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def results_path_for(reports_dir: Path | None) -> Path:
    """Where a new measurement goes: ``benchmarks/results.json`` of the checkout when the reports are the
    checkout's own ``reports/`` (or none is given), else ``benchmark_results.json`` in ``reports_dir``, so
    that a run into another folder writes nothing into the checkout."""
    from vfm_analysis.reporting.performance import benchmarks_dir
    from vfm_analysis.results.benchmarks import RESULTS_NAME

    checkout_reports = benchmarks_dir().parent / "reports"
    if reports_dir is None or Path(reports_dir).resolve() == checkout_reports.resolve():
        return benchmarks_dir() / RESULTS_NAME
    return Path(reports_dir) / "benchmark_results.json"


def measure_for(reports_dir: Path):
    """``measure(progress) -> results`` for :func:`vfm_analysis.reporting.performance.write`: runs the suite
    and stores its results at :func:`results_path_for` ``(reports_dir)``."""
    def measure(progress: bool) -> dict:
        from vfm_analysis.results.benchmarks import write_results

        results = load_benchmarks().run_all(progress=progress)
        path = results_path_for(reports_dir)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_results(results, path)
        return results

    return measure


def run_bench(args) -> int:
    """Run the suite; exit code 0 (targets missed are reported in the table, not as an error)."""
    from vfm_analysis.reporting.performance import benchmarks_dir
    from vfm_analysis.results.files import check_files, check_writable_parent

    bench = load_benchmarks()
    if args.results is None:
        args.results = results_path_for(args.reports_dir)
    if args.reports_dir is None:
        args.reports_dir = benchmarks_dir().parent / "reports"
    # Checked before minutes of measuring: the JSON's folder, and the reports folder with --report.
    results = Path(args.results)
    if not results.parent.is_dir():
        raise ValueError(f"--results {results}: directory {results.parent} does not exist")
    (target,) = check_files([results], force=True)  # a link, FIFO or device: never
    if target.exists() and not getattr(args, "force", False) and not _written_by_bench(target):
        raise ValueError(f"--results {results} exists and was not written by vfm bench; pass --force to replace it")
    if args.report:
        if Path(args.reports_dir).exists() and not Path(args.reports_dir).is_dir():
            raise ValueError(f"--reports-dir {args.reports_dir} exists and is not a directory")
        check_writable_parent(Path(args.reports_dir) / "performance.md")
    leftover = results.with_name(f".{results.name}.tmp")  # the suite's temporary file, if it is stopped mid-write
    existed = leftover.exists()
    import os

    # The suite runs `python -m vfm_analysis` in child processes, which would put the working directory
    # first on sys.path and run a vfm_analysis package found there: safe paths only (Python 3.11+).
    os.environ["PYTHONSAFEPATH"] = "1"
    try:
        return bench.run(args)
    except BaseException:
        if not existed:
            leftover.unlink(missing_ok=True)
        raise
