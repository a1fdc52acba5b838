"""The numbers and verdicts of the robustness report (Case 3 against Case 2 under uncertainty).

:func:`robustness_report` turns the two stored Monte Carlo tables (the same
plants under both cases) into a :class:`RobustnessReport`: run counts,
funnel shares, median [min, max] of every metric, Pearson correlations of
the most parameter-dependent metrics with the sampled parameters, and the
reading sentences computed from them. :mod:`vfm_analysis.reporting.robustness`
only formats it.

Examples
--------
>>> import numpy as np
>>> s = summary(np.array([3.0, 1.0, np.nan, 2.0]))
>>> s.median, s.low, s.high, s.finite, s.total
(2.0, 1.0, 3.0, 3, 4)
>>> round(correlation([1.0, 2.0, 3.0], [2.0, 4.0, 6.5]), 4)
0.9979
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfm_analysis.results.formatting import round_significant

__all__ = ["CASES", "SUMMARY_ROWS", "SENSITIVITY", "Summary", "summary", "correlation", "table_matches",
           "RobustnessReport", "robustness_report"]

#: The two cases compared, in report order.
CASES = ("pid", "proposed")

#: (column, what it is) of the summary table.
SUMMARY_ROWS = (
    ("settling_e1", "settling time of e1 [s]"),
    ("settling_e2", "settling time of e2 [s]"),
    ("settling_e3", "settling time of e3 [s]"),
    ("peak_tau", "peak abs(tau) [N m]"),
    ("peak_u_m", "peak abs(u_m) [N]"),
    ("peak_u_L", "peak abs(u_L) [N]"),
    ("peak_v", "peak abs(v) [V]"),
    ("final_e1", "abs(e1) at 4 s [rad]"),
    ("final_e2", "abs(e2) at 4 s [m]"),
    ("final_e3", "abs(e3) at 4 s [m]"),
    ("peak_e3", "peak abs(e3) [m]"),
    ("spectral_abscissa", "spectral abscissa of the linearised loop [1/s]"),
)
#: The metrics whose dependence on the parameters the report tabulates.
SENSITIVITY = ("peak_u_L", "peak_v", "peak_e3", "settling_e3", "final_e3")


@dataclass(frozen=True)
class Summary:
    """Median, minimum and maximum of a metric over the runs where it is defined.

    Attributes
    ----------
    median, low, high : float
        NaN when the metric is undefined in every run.
    finite, total : int
        Runs where it is defined, and all runs.
    """

    median: float
    low: float
    high: float
    finite: int
    total: int


def summary(values) -> Summary:
    """:class:`Summary` of the finite values."""
    v = np.asarray(values, dtype=float)
    f = v[np.isfinite(v)]
    if f.size == 0:
        return Summary(math.nan, math.nan, math.nan, 0, int(v.size))
    return Summary(float(np.median(f)), float(f.min()), float(f.max()), int(f.size), int(v.size))


def correlation(x, y) -> float:
    """Pearson correlation over the pairs where both are finite; NaN below 3 pairs or without spread."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return math.nan
    return float(np.corrcoef(x[ok], y[ok])[0, 1])


def table_matches(table, spec) -> bool:
    """Whether a stored table is the complete result of ``spec`` (same columns, runs and samples).

    The sampled values are compared as the table writes them, to 12 significant
    digits (:mod:`vfm_analysis.results.formatting`).
    """
    if table.columns != spec.columns() or len(table) != spec.runs:
        return False
    if not np.array_equal(table["run"], np.arange(spec.runs)) or set(table["case"]) != {spec.case}:
        return False
    assignments = spec.assignments()
    for name in spec.parameters:
        expected = np.array(round_significant([a[name] for a in assignments]))
        stored = np.array(round_significant(np.asarray(table[name]).tolist()))
        if not np.array_equal(stored, expected):
            return False
    return True


def _metric(table, col) -> np.ndarray:
    """The column as floats; |final_*| with NaN for the runs that stopped before the end (a funnel breach):
    their last value is not the error at the horizon the row names."""
    v = np.asarray(table[col], dtype=float)
    if not col.startswith("final_"):
        return v
    v = np.abs(v)
    if "status" in table.columns:
        v = np.where(np.asarray(table["status"]) == "completed", v, np.nan)
    return v


def _median(values) -> float:
    """The median of the finite values (NaN when there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


@dataclass(frozen=True)
class RobustnessReport:
    """Every number and verdict of the robustness report.

    Attributes
    ----------
    runs : int
        Plants per case.
    parameters : tuple of str
        The sampled parameters.
    counts : dict
        ``{case: {status: runs}}``.
    shares : dict
        ``{case: {"e1", "e2", "e3", "all": share of runs whose funnel held}}``.
    summaries : dict
        ``{(column, case): Summary}`` of :data:`SUMMARY_ROWS` (|final_*|).
    correlations : dict
        ``{(column, case, parameter): float}`` for :data:`SENSITIVITY`.
    settled : dict
        ``{(column, case): runs settled}`` for settling_e1..e3.
    final_ratios : dict
        ``{column: median |e(4 s)| under Case 2 / under Case 3}`` for final_e1, final_e2, over the runs
        that reached 4 s (completed).
    voltage_spread : dict
        ``{case: max - min of peak_v}`` [V].
    """

    runs: int
    parameters: tuple
    counts: dict
    shares: dict
    summaries: dict
    correlations: dict
    settled: dict
    final_ratios: dict
    voltage_spread: dict

    def reading(self) -> tuple:
        """Plain statements derived from the numbers (no judgement beyond them), one per line."""
        n = self.runs
        share = {c: 100 * self.shares[c]["all"] for c in CASES}
        better = "more" if share["proposed"] > share["pid"] else ("as many" if share["proposed"] == share["pid"]
                                                                   else "fewer")
        out = [f"Case 3 kept all three funnels in {share['proposed']:.1f} % of the {n} plants, Case 2 in "
               f"{share['pid']:.1f} % ({better} plants under Case 3)."]
        for col in ("settling_e1", "settling_e2", "settling_e3"):
            out.append(f"{col[-2:]} settled (stayed within lambda_{col[-1]}_inf up to 4 s) in "
                       f"{self.settled[(col, 'proposed')]} of {n} plants under Case 3, "
                       f"{self.settled[(col, 'pid')]} of {n} under Case 2.")
        for col, ratio in self.final_ratios.items():
            out.append(f"Median |{col[-2:]}(4 s)| over the runs that reached 4 s: Case 2 / Case 3 = {_short(ratio)}.")
        out.append(f"The peak voltage varies most with the plant (range {_short(self.voltage_spread['proposed'])} V "
                   f"under Case 3, {_short(self.voltage_spread['pid'])} V under Case 2); see the sensitivity table "
                   "for which parameter drives it.")
        return tuple(out)


def _short(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    if 1e-2 <= abs(x) < 1e4:
        return f"{x:.4g}"
    return f"{x:.3e}"


def robustness_report(tables: dict) -> RobustnessReport:
    """The report's numbers from the two tables (``{"pid": Table, "proposed": Table}``, same plants)."""
    prop = tables["proposed"]
    params = tuple(prop.parameters)
    summaries = {}
    for col, _ in SUMMARY_ROWS:
        if all(col in t.columns for t in tables.values()):
            for c in CASES:
                summaries[(col, c)] = summary(_metric(tables[c], col))
    correlations = {}
    for col in SENSITIVITY:
        for c in CASES:
            t = tables[c]
            if col in t.columns:
                for name in params:
                    correlations[(col, c, name)] = correlation(t[name], _metric(t, col))
    settled = {(col, c): int(np.isfinite(np.asarray(tables[c][col], dtype=float)).sum())
               for col in ("settling_e1", "settling_e2", "settling_e3") for c in CASES}
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = {col: float(np.float64(_median(_metric(tables["pid"], col))) / _median(_metric(prop, col)))
                  for col in ("final_e1", "final_e2")}
    spread = {c: float(np.ptp(np.asarray(t["peak_v"], dtype=float))) for c, t in tables.items()}
    return RobustnessReport(
        runs=len(prop), parameters=params, counts={c: t.status_counts() for c, t in tables.items()},
        shares={c: t.funnel_share() for c, t in tables.items()}, summaries=summaries, correlations=correlations,
        settled=settled, final_ratios=ratios, voltage_spread=spread,
    )
