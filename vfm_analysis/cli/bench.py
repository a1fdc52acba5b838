"""``vfm bench``: the benchmark suite of ``benchmarks/run.py``.

Runs every row of the performance targets in fresh one-thread child
processes, prints the table, writes ``benchmarks/results.json`` and, with
``--report``, ``reports/performance.md``. Needs the source checkout (the
baseline lives in ``benchmarks/``). Takes a few minutes; not part of the tests.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["register", "run_bench"]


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
                   help="where to write the JSON (default benchmarks/results.json of the checkout)")
    p.add_argument("--reports-dir", type=Path, default=None, metavar="DIR",
                   help="reports directory for --report (default reports/ of the checkout)")
    p.set_defaults(func=run_bench)


def run_bench(args) -> int:
    """Run the suite; exit code 0 (targets missed are reported in the table, not as an error)."""
    from vfm_analysis.reporting.performance import benchmarks_dir, load_benchmarks

    from vfm_analysis.results.files import check_files, check_writable_parent

    bench = load_benchmarks()
    if args.results is None:
        args.results = benchmarks_dir() / "results.json"
    if args.reports_dir is None:
        args.reports_dir = benchmarks_dir().parent / "reports"
    # Checked before minutes of measuring: the JSON's folder, and the reports folder with --report.
    results = Path(args.results)
    if not results.parent.is_dir():
        raise ValueError(f"--results {results}: directory {results.parent} does not exist")
    check_files([results], force=True)
    if args.report:
        if Path(args.reports_dir).exists() and not Path(args.reports_dir).is_dir():
            raise ValueError(f"--reports-dir {args.reports_dir} exists and is not a directory")
        check_writable_parent(Path(args.reports_dir) / "performance.md")
    leftover = results.with_name(f".{results.name}.tmp")  # the suite's temporary file, if it is stopped mid-write
    existed = leftover.exists()
    try:
        return bench.run(args)
    except BaseException:
        if not existed:
            leftover.unlink(missing_ok=True)
        raise
