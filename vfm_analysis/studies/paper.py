"""The paper's Figs. 3-18 against the package: the numbers and verdicts of the reproduction report.

:func:`paper_report` turns the three runs at the paper's settings (and,
optionally, the same runs on a finer grid) into a :class:`PaperReport`: a
summary per run, the input peaks, the figure-by-figure comparison with the
paper's readings (:data:`PAPER_READINGS`, each with its verdict and, for a
disagreement, the explanation with the computed numbers) and the grid check.
:mod:`vfm_analysis.reporting.paper` only formats it.

Examples
--------
>>> range_verdict(-0.1, 0.35, (0.0, 0.4))
'larger'
>>> range_verdict(0.0, 0.05, (0.0, 0.4))
'smaller'
>>> range_verdict(0.0, 0.3, (0.0, 0.4))
'agrees'
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfm_analysis.model.params import Params
from vfm_analysis.simulation.settling import settling_time

__all__ = ["SETTLING_FRACTION", "SAME_SCALE", "panel_label", "settling_thresholds", "Reading", "PAPER_READINGS", "Row",
           "range_verdict", "compare", "RunSummary", "InputPeak", "GridValue", "PaperReport", "paper_report",
           "CASES"]

CASES = ("open", "pid", "proposed")

#: Settling threshold: 2 % of |e(0)| (e1, e2); e3 starts at zero, so lambda3_inf is used.
SETTLING_FRACTION = 0.02


def settling_thresholds(params: Params, e0) -> tuple[float, float, float]:
    """Thresholds of the report's settling times: 2 % of |e_i(0)|, or lambda_i_inf where e_i(0) = 0.

    Parameters
    ----------
    params : Params
        The run's parameters (the lambda_i_inf of ``params.performance``).
    e0 : sequence of 3 floats
        The initial errors e1 [rad], e2 [m], e3 [m].

    Returns
    -------
    tuple of 3 floats
        The thresholds, in the units of the errors.
    """
    infs = (params.performance.lambda1_inf, params.performance.lambda2_inf, params.performance.lambda3_inf)
    return tuple(SETTLING_FRACTION * abs(float(e)) if e != 0 else lam for e, lam in zip(e0, infs))


# ------------------------------------------------------------- the paper


@dataclass(frozen=True)
class Reading:
    """What the paper shows for one quantity of one panel.

    Parameters
    ----------
    figure : int
        Figure number (3-18).
    case : str
        ``open``, ``pid`` or ``proposed``.
    quantity : str
        Key of the quantity (see ``_QUANTITIES``).
    axis : (float, float) or None
        The paper's axis range, read from its tick labels (SI units).
    shows : str
        What the paper shows, in words.
    scale_check : bool
        Whether the axis range measures the signal (False when the axis is
        set by something else, e.g. the desired-value line).
    """

    figure: int
    case: str
    quantity: str
    axis: tuple | None
    shows: str
    scale_check: bool = True


# Read from the paper's text and the tick labels of each panel (Xing & Liu, J. Sound Vib. 2018).
PAPER_READINGS = (
    Reading(3, "open", "w", (-0.4, 0.4), "surface, axis +/-0.4 m; 'unstable'"),
    Reading(4, "open", "w_t", (-2.0, 2.0), "surface, axis +/-2 m/s"),
    Reading(5, "open", "theta", (-4.0, 2.0), "axis -4..2 rad; does not converge within 4 s"),
    Reading(5, "open", "theta_t", (-4.0, 4.0), "axis -4..4 rad/s"),
    Reading(6, "open", "r", (0.0, 1.0), "axis 0..1 m (with the desired 1 m line)", scale_check=False),
    Reading(6, "open", "r_t", (-0.2, 0.2), "axis +/-0.2 m/s"),
    Reading(7, "pid", "theta", (0.0, 0.4), "axis 0..0.4 rad; slower than (b)"),
    Reading(7, "pid", "theta_t", (-0.2, 0.6), "axis -0.2..0.6 rad/s"),
    Reading(7, "proposed", "theta", (0.0, 0.2), "axis 0..0.2 rad; reaches 0.2 rad"),
    Reading(7, "proposed", "theta_t", (0.0, 0.8), "axis 0..0.8 rad/s"),
    Reading(8, "pid", "r", (0.0, 1.5), "axis 0..1.5 m; slower than (b)"),
    Reading(8, "pid", "r_t", (0.0, 1.0), "axis 0..1 m/s"),
    Reading(8, "proposed", "r", (0.0, 1.5), "reaches 1 m", scale_check=False),
    Reading(8, "proposed", "r_t", (0.0, 2.5), "axis 0..2.5 m/s"),
    Reading(9, "pid", "w_L", (-1e-3, 5e-4), "axis -10..5 x1e-4 m"),
    Reading(9, "pid", "w_t_L", (-0.02, 0.01), "axis -0.02..0.01 m/s"),
    Reading(9, "proposed", "w_L", (-1e-3, 5e-4), "axis -10..5 x1e-4 m"),
    Reading(9, "proposed", "w_t_L", (-0.03, 0.01), "axis -0.03..0.01 m/s"),
    Reading(10, "pid", "w", (-2e-3, 2e-3), "surface, axis +/-2e-3 m"),
    Reading(10, "proposed", "w", (-4e-4, 2e-4), "surface, axis -4..2 x1e-4 m; vibration suppressed"),
    Reading(11, "pid", "w_t", (-0.15, 0.1), "surface, axis -0.15..0.1 m/s"),
    Reading(11, "proposed", "w_t", (-1e-3, 3e-3), "surface, axis -1..3 x1e-3 m/s"),
    Reading(12, "pid", "funnel1", (-0.4, 0.4), "e1 leaves +/-lambda1 ('only under the proposed control')"),
    Reading(12, "proposed", "funnel1", (-0.4, 0.4), "e1 inside +/-lambda1; inset at 3.92-3.96 s, -2..6 x1e-3 rad"),
    Reading(13, "pid", "funnel2", (-1.5, 1.5), "e2 leaves +/-lambda2"),
    Reading(13, "proposed", "funnel2", (-1.5, 1.5), "e2 inside +/-lambda2; inset at 3.96-3.975 s, +/-5e-3 m"),
    Reading(14, "pid", "funnel3", (-2e-3, 2e-3), "w(L,t) leaves +/-lambda3"),
    Reading(14, "proposed", "funnel3", (-2e-3, 2e-3), "w(L,t) inside +/-lambda3; inset at 3.9-3.95 s, +/-2e-5 m"),
    Reading(15, "pid", "tau", (0.0, 4.5), "axis 0..4.5 (labelled N)"),
    Reading(15, "proposed", "tau", (-1.0, 9.0), "axis -1..9 (labelled N)"),
    Reading(16, "pid", "u_m", (-5.0, 25.0), "axis -5..25 N"),
    Reading(16, "proposed", "u_m", (-5.0, 45.0), "axis -5..45 N"),
    Reading(17, "pid", "u_L", (0.0, 0.7), "axis 0..0.7 N"),
    Reading(17, "proposed", "u_L", (0.0, 0.9), "axis 0..0.9 N"),
    Reading(18, "pid", "v", (-200.0, -190.0), "surface, axis -200..-190 V"),
    Reading(18, "proposed", "v", (-200.0, -150.0), "surface, axis -200..-150 V"),
)

# quantity key -> (label, unit, function of the npz arrays giving the plotted values)
_QUANTITIES = {
    "w": ("w(x,t)", "m", lambda d: d["w"]),
    "w_t": ("w_t(x,t)", "m/s", lambda d: d["w_t"]),
    "theta": ("theta", "rad", lambda d: d["theta"]),
    "theta_t": ("theta_t", "rad/s", lambda d: d["theta_t"]),
    "r": ("r", "m", lambda d: d["r"]),
    "r_t": ("r_t", "m/s", lambda d: d["r_t"]),
    "w_L": ("w(L,t)", "m", lambda d: d["w"][:, -1]),
    "w_t_L": ("w_t(L,t)", "m/s", lambda d: d["w_t"][:, -1]),
    "tau": ("tau", "N m", lambda d: d["tau"]),
    "u_m": ("u_m", "N", lambda d: d["u_m"]),
    "u_L": ("u_L", "N", lambda d: d["u_L"]),
    "v": ("v(x,t)", "V", lambda d: d["v"]),
    "funnel1": ("e1", "rad", lambda d: d["e1"]),
    "funnel2": ("e2", "m", lambda d: d["e2"]),
    "funnel3": ("e3 = w(L,t)", "m", lambda d: d["e3"]),
}

# Below this fraction of the paper's axis the computed signal is "smaller than the paper's".
SAME_SCALE = 0.3


@dataclass(frozen=True)
class Row:
    """One line of the figure-by-figure table.

    Parameters
    ----------
    figure : int
        Figure number (3-18).
    panel : str
        ``(a)``, ``(b)`` or empty (Figs. 3-6).
    quantity : str
        What is compared, with units.
    paper : str
        What the paper shows.
    package : str
        What the package computes.
    verdict : str
        ``agrees``, ``smaller``, ``larger``, ``differs``.
    note : str
        Why it differs, where known.
    """

    figure: int
    panel: str
    quantity: str
    paper: str
    package: str
    verdict: str
    note: str = ""


def _or_none(x):
    return None if x is None or math.isnan(x) else x


def _g(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def range_verdict(lo: float, hi: float, axis, scale_check: bool = True) -> str:
    """Verdict of a computed range [lo, hi] against the paper's axis (a, b).

    ``larger`` if it leaves the axis by more than 2 % of its span (``differs``
    if it does not even overlap it), ``smaller`` if its peak is under
    :data:`SAME_SCALE` of the axis' (when the axis measures the signal),
    else ``agrees``.

    Parameters
    ----------
    lo, hi : float
        The computed range, in the quantity's SI unit.
    axis : (float, float)
        The paper's axis range (a, b), same unit.
    scale_check : bool, optional
        Whether ``smaller`` may be returned (default True; False where the
        axis is set by something else than the signal).

    Returns
    -------
    str
        ``"agrees"``, ``"smaller"``, ``"larger"`` or ``"differs"``.
    """
    a, b = axis
    tol = 0.02 * (b - a)
    peak = max(abs(lo), abs(hi))
    axis_peak = max(abs(a), abs(b))
    if lo < a - tol or hi > b + tol:
        return "larger" if lo <= b and hi >= a else "differs"
    if scale_check and peak < SAME_SCALE * axis_peak:
        return "smaller"
    return "agrees"


def _funnel_row(reading, res, data, label, unit):
    i = int(reading.quantity[-1])
    held = bool(res.funnel_held[i - 1])
    crossing = res.first_crossing[i - 1]
    expect_held = reading.case == "proposed"
    end = data["t"][-1]
    late = data["t"] >= end - 0.1
    tail = np.abs(data[f"e{i}"][late]).max() if late.any() else float("nan")
    package = (f"held for all t (max |e{i}| = {_g(np.abs(data[f'e{i}']).max())} {unit})" if held
               else f"left the funnel at t = {_g(crossing)} s")
    package += f"; max |e{i}| over the last 0.1 s = {_g(tail)} {unit} (lambda{i}(end) = {_g(data[f'lambda{i}'][-1])})"
    verdict = "agrees" if held == expect_held else "differs"
    return Row(reading.figure, _panel(reading), f"{label} vs +/-lambda{i} [{unit}]", reading.shows, package, verdict)


def panel_label(reading) -> str:
    """The panel of a reading as the paper labels it: ``(a)`` PID, ``(b)`` proposed, empty for Case 1.

    Parameters
    ----------
    reading : Reading
        The paper's reading.

    Returns
    -------
    str
        ``"(a)"``, ``"(b)"`` or ``""``.
    """
    return _panel(reading)


def _panel(reading):
    return {"open": "", "pid": "(a)", "proposed": "(b)"}[reading.case]


def compare(results, readings=PAPER_READINGS) -> list[Row]:
    """The figure-by-figure table: each reading of the paper against the results.

    Parameters
    ----------
    results : mapping
        Case name -> :class:`SimulationResult`.
    readings : sequence of Reading
        The paper's readings compared (default :data:`PAPER_READINGS`).

    Returns
    -------
    list of Row
        One row per reading plus the rows of the paper's qualitative claims,
        sorted by figure and panel.
    """
    rows = []
    for reading in readings:
        res = results[reading.case]
        data = res.arrays()
        label, unit, get = _QUANTITIES[reading.quantity]
        if reading.quantity.startswith("funnel"):
            rows.append(_funnel_row(reading, res, data, label, unit))
            continue
        values = get(data)
        lo, hi = float(np.min(values)), float(np.max(values))
        verdict = range_verdict(lo, hi, reading.axis, reading.scale_check)
        package = f"range {_g(lo)} .. {_g(hi)}"
        rows.append(Row(reading.figure, _panel(reading), f"{label} [{unit}]", reading.shows, package, verdict,
                        _note(reading, verdict, values, data["t"], results)))
    rows += _claim_rows(results)
    rows.sort(key=lambda r: (r.figure, r.panel))
    return rows


def _note(reading, verdict, values, t, results) -> str:
    """Explanations of the disagreements (model.md sections 8 and 10), with the computed numbers."""
    if verdict == "agrees":
        return ""
    key = (reading.figure, reading.case, reading.quantity)
    values = np.asarray(values).reshape(len(t), -1)
    a, b = reading.axis
    if verdict == "larger":
        # The side that leaves the axis: how far, and when.
        high, low = values.max(axis=1), values.min(axis=1)
        over = high.max() / b if b > 0 and high.max() > b else 0.0
        under = low.min() / a if a < 0 and low.min() < a else 0.0
        if over >= under:
            k, limit = int(np.argmax(high)), b
            peak = high[k]
        else:
            k, limit = int(np.argmin(low)), a
            peak = low[k]
        outside = ((values > b) | (values < a)).any(axis=1)
        last = t[np.flatnonzero(outside)[-1]]
        where = (f"It reaches {peak:.3g} at t = {t[k]:.3g} s, {peak / limit:.2g} times the axis limit {limit:g}, "
                 f"and is last outside the axis at t = {last:.3g} s. ")
    else:
        flat = np.abs(values).max(axis=1)
        k = int(np.argmax(flat))
        where = f"The largest magnitude, {flat[k]:.3g}, occurs at t = {t[k]:.3g} s. "
    return where + _explanation(key, verdict, results, reading)


def _explanation(key, verdict, results, reading) -> str:
    if key[2] == "v":
        res = results[key[1]]
        p = res.params.plant
        gravity = p.g * p.rho * p.c1 * p.L**2 / 2.0
        # The gravity term of (26)/(65) without x^2/2 (v_xx's gravity part): -g rho c1 cos(theta(t)).
        bare = -p.g * p.rho * p.c1 * np.cos(res.theta)
        lo, hi = float(np.min(bare)), float(np.max(bare))
        a, b = reading.axis
        inside = a - 0.02 * (b - a) <= lo and hi <= b + 0.02 * (b - a)
        return (f"model.md 8.4: (26)/(65) with Tables 1-3 give v(L,0) = -g rho c1 L^2/2 = {-gravity:.3g} V from "
                f"gravity alone; the computed v(L,t) ends at {res.v[-1, -1]:.3g} V, and at the clamp the printed law "
                f"gives v(0,t) = {'c2 w_xx(0,t)' if key[1] == 'proposed' else '0'} (computed within "
                f"{res.v[:, 0].min():.3g}..{res.v[:, 0].max():.3g} V), so the paper's surface is not the printed law. "
                f"It is -g rho c1 cos(theta) = {-p.g * p.rho * p.c1:.4g} cos(theta) V, the gravity term of (26)/(65) "
                f"without x^2/2 (the gravity part of v_xx): along this run it spans {lo:.4g}..{hi:.4g} V, "
                + (f"inside the paper's {a:g}..{b:g} V axis: the paper appears to have plotted v_xx's gravity term, "
                   "not v." if inside else f"not inside the paper's {a:g}..{b:g} V axis either."))
    if key[0] in (3, 4):
        return ("Case 1 deflects to nearly the link length (model.md 10): far beyond small-deflection theory, "
                "but it is what the equations (9)-(15) give, not an artefact of the package's scheme: the same "
                "runs on a finer grid give the same size (section Grid check). Why the paper's surface is "
                "smaller is not known; its scheme is not described (model.md 7).")
    if key == (9, "proposed", "w_t_L"):
        return ("The excess is in the first transient, when tau and u_m are largest (Figs. 15-16); "
                "same order of magnitude as the paper's.")
    if key == (10, "proposed", "w"):
        return ("The peak is in the first 0.1 s: tau(0) and u_m(0) are the largest inputs (Figs. 15-16) and the "
                "hub and cart accelerations load the link (rho x theta_tt, rho sin(theta) r_tt in (11)). The "
                "paper's own Fig. 9(b) tip-deflection axis extends to -1e-3 m, wider than its Fig. 10(b) surface "
                "axis, and the package's tip deflection fits that Fig. 9(b) axis; a surface drawn on a coarse "
                "time grid would miss the transient. Not explained further.")
    if key == (11, "proposed", "w_t"):
        return ("The paper's own Fig. 9(b) tip-speed axis extends to -0.03 m/s, far beyond its Fig. 11(b) surface "
                "axis, so the two figures of the paper disagree; the package's tip speed is on the scale of "
                "Fig. 9(b). The surface may skip the first 0.1 s transient. Not explained further.")
    if key in ((10, "pid", "w"), (11, "pid", "w_t")):
        return "Same order of magnitude as the paper's; the excess is in the first transient."
    if verdict == "smaller":
        return "Same sign and behaviour; the paper's axis is wider than the signal (axis limits are not peaks)."
    return "Not explained."


def _claim_rows(results) -> list[Row]:
    """The paper's qualitative claims: Case 1 does not converge; PID settles slower than Case 3."""
    rows = []
    res = results["open"]
    drift = float(np.max(res.energy) - np.min(res.energy))
    settled = settling_time(res.t, res.e[0], settling_thresholds(res.params, res.e[:, 0])[0])
    settled = None if math.isnan(settled) else settled
    rows.append(Row(
        5, "", "convergence of theta (Case 1)", "unstable: does not converge within 4 s",
        f"|e1(end)| = {abs(res.e[0, -1]):.3g} rad, settled: {'no' if settled is None else _g(settled)}; "
        f"total energy constant to {drift:.2g} J (an undamped swing under gravity, not a growing one)",
        "agrees" if settled is None else "differs",
    ))
    pid, prop = results["pid"], results["proposed"]
    for fig, i, name, unit in ((7, 0, "theta", "rad"), (8, 1, "r", "m"), (9, 2, "w(L,t)", "m")):
        th_pid = settling_thresholds(pid.params, pid.e[:, 0])[i]
        th_prop = settling_thresholds(prop.params, prop.e[:, 0])[i]
        s_pid = _or_none(settling_time(pid.t, pid.e[i], th_pid))
        s_prop = _or_none(settling_time(prop.t, prop.e[i], th_prop))
        slower = s_prop is not None and (s_pid is None or s_pid > s_prop)
        rows.append(Row(
            fig, "(a)/(b)", f"settling of e{i + 1} ({name}; |e| < {th_prop:.2g} {unit})",
            "PID slower and poorer than the proposed control",
            f"PID: {'not settled' if s_pid is None else _g(s_pid) + ' s'}, |e{i + 1}(end)| = "
            f"{abs(pid.e[i, -1]):.2g} {unit}; proposed: {'not settled' if s_prop is None else _g(s_prop) + ' s'}, "
            f"|e{i + 1}(end)| = {abs(prop.e[i, -1]):.2g} {unit}",
            "agrees" if slower else "differs",
        ))
    return rows


# ------------------------------------------------------------- the report object


@dataclass(frozen=True)
class RunSummary:
    """One run of the report's table.

    Parameters
    ----------
    case : str
        ``open``, ``pid`` or ``proposed``.
    status : str
        How the run ended (``completed``, ...).
    final_errors : (float, float, float)
        e1 [rad], e2 [m], e3 [m] at the last sample.
    max_abs_errors : (float, float, float)
        max |e1| [rad], |e2| [m], |e3| [m] over the run.
    funnel_held : (bool, bool, bool)
        Whether each |e_i| stayed below lambda_i(t) throughout.
    first_crossing : (float or None, ...)
        First time [s] each |e_i| reached lambda_i.
    settling : (float, float, float)
        Settling times [s] to :func:`settling_thresholds` (NaN: not settled).
    """

    case: str
    status: str
    final_errors: tuple
    max_abs_errors: tuple
    funnel_held: tuple
    first_crossing: tuple
    settling: tuple


@dataclass(frozen=True)
class InputPeak:
    """Range and peak time of one input under Cases 2 and 3.

    Parameters
    ----------
    name : str
        The input, ``tau``, ``u_m`` or ``u_L``.
    unit : str
        Its unit (``N m``, ``N``).
    ranges : ((float, float), (float, float))
        (min, max) under PID and under the proposed control.
    peak_times : (float, float)
        Time [s] of the largest |value| under each.
    """

    name: str
    unit: str
    ranges: tuple
    peak_times: tuple


@dataclass(frozen=True)
class GridValue:
    """One quantity of the grid check on the paper's grid and on the finer one.

    Parameters
    ----------
    label : str
        The quantity, with its unit.
    coarse : float
        Its value on the paper's grid.
    fine : float
        Its value on the finer grid.
    """

    label: str
    coarse: float
    fine: float


@dataclass(frozen=True)
class PaperReport:
    """Every number and verdict of the reproduction report.

    Parameters
    ----------
    intervals : int
        N of the runs.
    dx, dt, t_end, sample_rate : float
        Grid spacing [m], step [s], span [s], output rate [Hz].
    pid_gravity_sign, pid_boundary_voltage : str
        The open points of the paper as chosen (model.md 8).
    g : float
        Gravity [m/s^2].
    runs : tuple of RunSummary
        In :data:`CASES` order.
    peaks : tuple of InputPeak
        Ranges and peak times of tau, u_m, u_L.
    rows : tuple of Row
        The figure-by-figure comparison, by figure and panel.
    grid : tuple of GridValue or None
        The grid check (None when not run).
    fine_intervals : int or None
        N of the finer grid (None when not run).
    fine_dt : float or None
        Its time step [s] (None when not run).
    """

    intervals: int
    dx: float
    dt: float
    t_end: float
    sample_rate: float
    pid_gravity_sign: str
    pid_boundary_voltage: str
    g: float
    runs: tuple
    peaks: tuple
    rows: tuple
    grid: tuple | None = None
    fine_intervals: int | None = None
    fine_dt: float | None = None

    @property
    def disagreements(self) -> tuple:
        """The rows whose verdict is not ``agrees``."""
        return tuple(r for r in self.rows if r.verdict != "agrees")

    @property
    def verdict(self) -> str:
        """One sentence: how many comparisons agree, computed from the rows."""
        n = len(self.rows)
        bad = len(self.disagreements)
        if bad == 0:
            return f"All {n} comparisons with the paper agree."
        return f"{n - bad} of {n} comparisons with the paper agree; {bad} do not (see Disagreements)."


def _run_summary(case, r) -> RunSummary:
    th = settling_thresholds(r.params, r.e[:, 0])
    return RunSummary(
        case, r.status,
        tuple(float(r.e[i, -1]) for i in range(3)),
        tuple(float(np.abs(r.e[i]).max()) for i in range(3)),
        tuple(bool(h) for h in r.funnel_held),
        tuple(None if c is None or (isinstance(c, float) and math.isnan(c)) else float(c) for c in r.first_crossing),
        tuple(settling_time(r.t, r.e[i], th[i]) for i in range(3)),
    )


def _peaks(results) -> tuple:
    out = []
    for name, unit in (("tau", "N m"), ("u_m", "N"), ("u_L", "N")):
        ranges, times = [], []
        for case in ("pid", "proposed"):
            a = getattr(results[case], name)
            k = int(np.argmax(np.abs(a)))
            ranges.append((float(a.min()), float(a.max())))
            times.append(float(results[case].t[k]))
        out.append(InputPeak(name, unit, tuple(ranges), tuple(times)))
    return tuple(out)


_GRID_CHECKS = (
    ("Case 1 max abs w [m]", "open", lambda r: np.abs(r.w).max()),
    ("Case 1 max abs w_t [m/s]", "open", lambda r: np.abs(r.w_t).max()),
    ("Case 1 min theta [rad]", "open", lambda r: r.theta.min()),
    ("Case 3 min w [m]", "proposed", lambda r: r.w.min()),
    ("Case 3 min w_t [m/s]", "proposed", lambda r: r.w_t.min()),
    ("Case 3 min v [V]", "proposed", lambda r: r.v.min()),
    ("Case 2 min v [V]", "pid", lambda r: r.v.min()),
)


def paper_report(results, fine=None, readings=PAPER_READINGS) -> PaperReport:
    """The report's numbers and verdicts from the three runs (and the finer grid's).

    Parameters
    ----------
    results : mapping
        ``{"open": ..., "pid": ..., "proposed": ...}`` of :class:`SimulationResult`.
    fine : mapping, optional
        The same runs on a finer grid (the grid check).
    readings : sequence of Reading
        The paper's readings compared (default :data:`PAPER_READINGS`).

    Returns
    -------
    PaperReport
        Settings, run summaries, input peaks, the figure-by-figure rows and
        (with ``fine``) the grid check.
    """
    num = results["proposed"]
    p = num.params
    grid = None
    if fine is not None:
        grid = tuple(GridValue(label, float(f(results[case])), float(f(fine[case]))) for label, case, f in _GRID_CHECKS)
    return PaperReport(
        intervals=int(num.intervals), dx=p.plant.L / num.intervals, dt=float(num.dt), t_end=p.numerics.t_end,
        sample_rate=p.numerics.sample_rate, pid_gravity_sign=p.choices.pid_gravity_sign,
        pid_boundary_voltage=p.choices.pid_boundary_voltage, g=p.plant.g,
        runs=tuple(_run_summary(case, results[case]) for case in CASES), peaks=_peaks(results),
        rows=tuple(compare(results, readings)), grid=grid,
        fine_intervals=None if fine is None else int(fine["open"].intervals),
        fine_dt=None if fine is None else float(fine["open"].dt),
    )
