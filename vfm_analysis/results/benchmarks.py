"""The benchmark results file (``benchmarks/results.json``): its reader, writer and table.

One home for the format shared by the benchmark suite (``benchmarks/run.py``,
which measures and writes it) and the performance report
(:mod:`vfm_analysis.reporting.performance`, which reads and renders it), so
that neither imports the other.

The file holds measurements (wall times, memory) of one machine; it is
committed as the record behind ``reports/performance.md`` and rewritten only
by ``vfm bench`` or ``vfm report --full`` into the checkout's reports.
"""

from __future__ import annotations

import json
from pathlib import Path

from vfm_analysis.results import files, strict

__all__ = ["RESULTS_NAME", "read_results", "write_results", "table_rows"]

#: File name of the results in ``benchmarks/``.
RESULTS_NAME = "results.json"


def read_results(path: str | Path) -> dict:
    """The results dict of a results file; ValueError naming the file if it cannot be read.

    Parameters
    ----------
    path : str or Path
        The results file (``benchmarks/results.json``).

    Returns
    -------
    dict
        The parsed results (``rows``, ``environment``, ``scaling``, ...).

    Raises
    ------
    ValueError
        When the file cannot be read or is not JSON.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {path}: {exc}; rerun the benchmarks (vfm bench)") from None


def write_results(results: dict, path: str | Path) -> Path:
    """Write the results as indented JSON, atomically; returns the path.

    Parameters
    ----------
    results : dict
        The results (non-finite floats are written as ``null``).
    path : str or Path
        The file to write.

    Returns
    -------
    Path
        The path written.
    """
    return files.write_text_atomic(Path(path), strict.dumps(results, indent=2) + "\n")  # non-finite -> null


#: The simulated span of the suite's runs [s] (benchmarks/run.py's T_END).
SUITE_T_END = 4.0


def _fmt(value: float | None, unit: str) -> str:
    if value is None:
        return "n/a"
    if unit == "s":
        return f"{value * 1e3:.1f} ms" if value < 1 else f"{value:.2f} s"
    if unit == "x":
        return f"{value:.2f}x" if value < 10 else f"{value:.0f}x"
    if unit == "exponent":
        return f"N^{value:.2f}"
    return f"{value:.0f} {unit}"


def table_rows(results: dict) -> list[tuple[str, str, str, str, str]]:
    """(benchmark, measured, target, vs baseline, met) strings for each row.

    Parameters
    ----------
    results : dict
        The results, as :func:`read_results` returns them.

    Returns
    -------
    list of tuple of str
        One row per benchmark: its title, the measured value with its
        details, the target, the ratio to the baseline and ``yes``, ``NO``
        or ``-``.
    """
    out = []
    for row in results["rows"]:
        sign = "<=" if row["sense"] == "max" else ">="
        measured = _fmt(row["measured"], row["unit"])
        if row["measured"] is None:
            measured = row["note"] or "n/a"
        elif "cpu" in row["details"]:
            measured += f" (CPU {_fmt(row['details']['cpu']['median'], row['unit'])})"
        if row["key"] == "baseline":
            d = row["details"]["max_abs_difference"]
            measured += (f"; max |d theta| = {d['theta']:.1e} rad, |d r| = {d['r']:.1e} m, "
                         f"|d w_L| = {d['w_L']:.1e} m")
        if "speedup_vs_rk4" in row["details"]:
            d = row["details"]
            how = "" if d["rk4_measured_span_s"] == SUITE_T_END else f", from a {d['rk4_measured_span_s']:g} s run"
            measured += f"; RK4 {_fmt(d['rk4_4s_s'], 's')}{how}: {d['speedup_vs_rk4']:.0f}x faster"
        if row["key"] == "slowest_eig" and "command_wall" in row["details"]:
            measured += f"; `vfm eig --slowest 20` {_fmt(row['details']['command_wall']['median'], 's')}"
        if row["key"] == "implicit_exponent" and row["details"].get("rk4_exponent") is not None:
            measured += f" (RK4: N^{row['details']['rk4_exponent']:.2f})"
        if "tables_identical" in row["details"]:
            d = row["details"]
            measured += (f" (median serial {d['serial_median_s']:.2f} s, dask {d['dask_median_s']:.2f} s; tables "
                         f"{'identical' if d['tables_identical'] else 'DIFFER'})")
        if "previous_wall_s" in row["details"]:
            d = row["details"]
            same = "identical" if d["outputs_identical"] else "DIFFER"
            measured += (f"; previous version {_fmt(d['previous_wall_s'], 's')} (CPU "
                         f"{_fmt(d['previous_cpu_s'], 's')}); outputs {same}")
        ratio = f"{row['ratio_to_baseline']:.0f}x faster" if row["ratio_to_baseline"] else ""
        if row["ratio_to_baseline"] and row["ratio_to_baseline"] < 10:
            ratio = f"{row['ratio_to_baseline']:.1f}x faster"
        met = {True: "yes", False: "NO", None: "-"}[row["ok"]]
        out.append((row["title"], measured, f"{sign} {_fmt(row['target'], row['unit'])}", ratio, met))
    return out
