"""The least actuator authority each case needs: bisection on the nonlinear simulator.

For one actuator (the others unlimited), the least authority is the
smallest symmetric limit for which the run completes with every funnel
held (``funnel_held`` all True), found by bisection in log(limit) between
a limit that fails and one that holds: the peak demand of the unlimited run
(where the limit never binds, so the run is the unlimited one) holds
whenever the unlimited run does, and 1e-4 of it is the failing end. When the
unlimited run does not hold its funnels no limit can help and the least
authority is None. ``all_scaled`` scales the four limits together, each a
factor s of its own peak demand; its value is that factor s [-].

The bisection assumes that holding is monotone in the limit between its ends;
what it returns is checked: the run at the returned limit holds and the run
at ``(1 - rtol)`` of it does not (:attr:`Authority.bracket`).

Examples
--------
>>> a = least_authority("proposed", "u_m", intervals=10, t_end=0.5, rtol=0.05)
>>> a.peak_demand > a.limit > 0, a.bracket
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfm_analysis.linear.equilibrium import NoEquilibrium
from vfm_analysis.linear.margins import delay_generator, loop_parts, margins
from vfm_analysis.linear.models import second_order
from vfm_analysis.model.params import ACTUATOR_NAMES, Params, paper
from vfm_analysis.simulation.simulate import simulate
from vfm_analysis.spillover import models as sp
from vfm_analysis.spillover.critical import CONVERGENCE_RTOL, LoopSpec, _round, abscissa_of, critical_damping
from vfm_analysis.studies.noise import NOISE_SETTINGS, noise_study

__all__ = ["Authority", "least_authority", "peak_demands", "TARGETS", "DELAYS", "CURVE_GRIDS", "CHEBYSHEV_ORDER",
           "DelayedVoltageLoop", "sampled_delay_eigenvalues", "DampingDelayCurve", "damping_delay_curve",
           "chebyshev_check", "sampled_check", "MARGIN_GRIDS", "MARGIN_VOLTAGE_GRIDS", "MARGIN_POINTS",
           "MARGIN_VOLTAGE_POINTS",
           "margins_convergence", "margins_table", "voltage_margin_check", "relative_change", "power_law",
           "MODEL_ERRORS",
           "FACTOR_SPAN", "FACTOR_RTOL", "check_sentences",
           "controller_values", "LINEARISABLE", "LINEAR_VERDICTS", "linear_verdict", "linear_stable", "funnels_held",
           "factor_range", "ModelErrorRange",
           "model_error_range", "STUDY_SETTINGS", "AUTHORITY_RTOL", "MARGIN_RTOL", "least_authority_table",
           "critical_limit_run", "hardware_study", "authority_sentences", "delay_sentences", "margin_sentences",
           "model_error_sentences", "factor_text"]

#: What a least authority is asked for: each actuator alone, and all four scaled together.
TARGETS = ACTUATOR_NAMES + ("all_scaled",)


def _held(res) -> bool:
    """True when the run completed with every funnel held."""
    return res.status == "completed" and all(h is True for h in res.funnel_held)


def peak_demands(case: str, params: Params | None = None, *, intervals: int = 10, t_end: float = 4.0) -> dict:
    """{actuator: peak |demand|} of the unlimited run (its voltage the law's field from the free end) and held."""
    params = paper() if params is None else params
    huge = {f"{a}_max": 1e300 for a in ACTUATOR_NAMES}  # never binds: the unlimited run, recorded
    res = simulate(case, params.replace(actuators=huge), intervals=intervals, t_end=t_end)
    a = res.actuation
    peaks = {name: float(np.max(np.abs(a.demanded[:, i]))) for i, name in enumerate(("tau", "u_m", "u_L"))}
    peaks["v"] = float(np.max(np.abs(a.v_demanded)))
    return {"peaks": peaks, "held": _held(res)}


@dataclass(frozen=True)
class Authority:
    """The least authority of one actuator (or the factor of all four) of one case.

    Attributes
    ----------
    case, target : str
    limit : float or None
        The least limit [N m, N, N, V] (for ``all_scaled`` the factor [-]); None when no limit holds.
    peak_demand : float
        The unlimited run's peak |demand| [same unit] (1 for ``all_scaled``).
    bracket : bool
        True when the run at ``limit`` holds and the run at (1 - rtol) limit does not.
    intervals : int
    """

    case: str
    target: str
    limit: float | None
    peak_demand: float
    bracket: bool
    intervals: int


def least_authority(case: str, target: str, params: Params | None = None, *, intervals: int = 10,
                    t_end: float = 4.0, rtol: float = 1e-3, peaks: dict | None = None) -> Authority:
    """The least authority of ``target`` (an actuator or ``all_scaled``) for ``case``; see the module docstring."""
    if target not in TARGETS:
        raise ValueError(f"unknown target {target!r}; allowed: {', '.join(TARGETS)}")
    params = paper() if params is None else params
    peaks = peak_demands(case, params, intervals=intervals, t_end=t_end) if peaks is None else peaks
    top = 1.0 if target == "all_scaled" else peaks["peaks"][target]
    if not peaks["held"] or top == 0.0:
        return Authority(case, target, None, top, False, int(intervals))

    def holds(limit: float) -> bool:
        """True when the run with this limit (or factor) completes with every funnel held."""
        if target == "all_scaled":
            table = {f"{a}_max": limit * peaks["peaks"][a] for a in ACTUATOR_NAMES if peaks["peaks"][a] > 0}
        else:
            table = {f"{target}_max": limit}
        return _held(simulate(case, params.replace(actuators=table), intervals=intervals, t_end=t_end))

    lo, hi = 1e-4 * top, top
    if holds(lo):
        return Authority(case, target, lo, top, False, int(intervals))  # the search's lower end already holds
    while hi / lo > 1.0 + rtol:
        mid = float(np.sqrt(lo * hi))
        lo, hi = (lo, mid) if holds(mid) else (mid, hi)
    return Authority(case, target, float(hi), top, bool(holds(hi) and not holds(hi * (1 - rtol))), int(intervals))


# ------------------------------------------------------------------ the critical damping against the voltage's delay

#: The voltage delays of the damping-delay curve [s]: 1e-6 .. 1e-2, two points a decade.
DELAYS = tuple(float(f"{d:.3g}") for d in np.logspace(-6, -2, 9))
#: The FD grids of the curve.
CURVE_GRIDS = (10, 20, 40)
#: Chebyshev order of the delay line (checked against 2 x it, :func:`chebyshev_check`).
CHEBYSHEV_ORDER = 8


@dataclass(frozen=True)
class DelayedVoltageLoop(LoopSpec):
    """The linearised ``case`` loop with the piezo voltage's feedback delayed by ``delay`` [s].

    A :class:`~vfm_analysis.spillover.critical.LoopSpec`, so that
    :func:`~vfm_analysis.spillover.critical.critical_damping` searches its
    critical eta and zeta exactly as the spillover study does. Its
    eigenvalues on an FD truth are those of the Chebyshev collocation of the
    delay line (:func:`vfm_analysis.linear.margins.delay_generator`) of
    order ``order``, the loop broken at ``v`` (:func:`~vfm_analysis.linear.margins.loop_parts`)
    with the truth's parameters (its structural damping included); with
    ``delay == 0`` those of the undelayed loop. ``sampled_steps`` > 0 gives
    instead the exact sampled-data loop of :func:`sampled_delay_eigenvalues`
    (the voltage sampled every ``delay / sampled_steps`` and applied
    ``sampled_steps`` periods later through a zero-order hold), the separate
    method the collocation is checked against.

    Attributes
    ----------
    case : str
        ``pid`` or ``proposed``.
    delay : float
        The voltage's transport delay [s].
    order : int
        Chebyshev order M of the delay line.
    sampled_steps : int
        0 for the continuous delay; k > 0 for the sampled-data model.
    """

    kind: str = "paper_delayed_voltage"
    case: str = "proposed"
    delay: float = 0.0
    order: int = CHEBYSHEV_ORDER
    sampled_steps: int = 0

    def eigenvalues(self, truth) -> np.ndarray:
        """Closed-loop eigenvalues [1/s] on the FD ``truth`` (sampled-data: log(z)/T)."""
        loop = loop_parts(self.case, truth.params, truth.size)
        if self.delay == 0:
            return np.linalg.eigvals(loop.A)
        if self.sampled_steps:
            return sampled_delay_eigenvalues(loop, self.delay, self.sampled_steps)
        G = delay_generator(loop.open_at("v"), loop.B["v"], loop.C["v"], self.delay, self.order)
        return np.linalg.eigvals(G)


def sampled_delay_eigenvalues(loop, delay: float, steps: int) -> np.ndarray:
    """s = log(z) / T [1/s] of the loop with its voltage feedback sampled and delayed by whole periods.

    The voltage's signals y = C_v x are sampled every T at t_j and
    u = -y_{j-k} (k = ``steps``) is held over [t_j, t_j + T): the one-period
    map of x (the rest of the loop continuous, Phi = e^{A_o T} and
    Gamma = int_0^T e^{A_o s} ds B_v by Van Loan's block exponential) and the
    k past samples is exact. T = ``delay`` / (k + 1/2), so that the held
    sample's mean age (k + 1/2) T is the delay: the loop tends to the
    continuous delay as k grows.
    """
    import scipy.linalg

    if steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    T = float(delay) / (steps + 0.5)
    A_o, B, C = loop.open_at("v"), loop.B["v"], loop.C["v"]
    n, m = A_o.shape[0], B.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A_o * T
    block[:n, n:] = B * T
    E = scipy.linalg.expm(block)
    Phi, Gamma = E[:n, :n], E[:n, n:]
    size = n + steps * m
    Z = np.zeros((size, size))
    Z[:n, :n] = Phi
    Z[:n, n + (steps - 1) * m :] = -Gamma  # u_j = -y_{j-k}, the oldest sample held
    Z[n : n + m, :n] = C  # the new sample y_j
    if steps > 1:
        Z[n + m :, n : n + (steps - 1) * m] = np.eye((steps - 1) * m)  # the shift register
    z = np.linalg.eigvals(Z)
    z = z[np.abs(z) > 1e-300]
    return np.log(z.astype(complex)) / T


@dataclass(frozen=True)
class DampingDelayCurve:
    """The critical structural damping of one case's loop against its voltage's delay, on several FD grids.

    Attributes
    ----------
    case : str
    delays : tuple of float
        The voltage delays [s].
    intervals : tuple of int
        The FD grids N.
    order : int
        Chebyshev order of the delay line.
    eta, zeta : dict
        {N: tuple of :class:`~vfm_analysis.spillover.critical.CriticalDamping`, one per delay}: the
        critical Kelvin-Voigt time constant [s] and modal damping ratio [-] (0: stable undamped,
        None: unstable up to ETA_MAX or ZETA_MAX).
    """

    case: str
    delays: tuple
    intervals: tuple
    order: int
    eta: dict
    zeta: dict

    def values(self, which: str, intervals: int) -> tuple:
        """The critical values (floats or None) of ``which`` on grid ``intervals``, one per delay."""
        return tuple(c.value for c in getattr(self, which)[intervals])

    def converged(self, which: str) -> tuple:
        """Per delay: the last two grids agree to CONVERGENCE_RTOL, both positive, or are both None.

        A 0 (stable undamped) is not converged: the grid's own undamped delay margin exceeds that delay,
        and the margin falls with N (Datko's effect), so a finer grid can need damping there.
        """
        if len(self.intervals) < 2:
            return (False,) * len(self.delays)
        out = []
        for i in range(len(self.delays)):
            a, b = (getattr(self, which)[n][i].value for n in self.intervals[-2:])
            if a is None or b is None:
                out.append(a is None and b is None)
            else:
                out.append(bool(a > 0 and b > 0 and abs(b - a) <= CONVERGENCE_RTOL * b))
        return tuple(out)

    def as_dict(self) -> dict:
        """The JSON object: delays, grids and per grid the critical eta and zeta (3 significant digits)."""
        return {"case": self.case, "delays_s": list(self.delays), "intervals": list(self.intervals),
                "chebyshev_order": self.order,
                "critical_eta": {str(n): [_round(c.value) for c in self.eta[n]] for n in self.intervals},
                "critical_zeta": {str(n): [_round(c.value) for c in self.zeta[n]] for n in self.intervals},
                "converged": {"eta": list(self.converged("eta")), "zeta": list(self.converged("zeta"))}}


def _critical_row(case, truth, delays, which, order, guesses=None, steps=0) -> tuple:
    """The critical ``which`` at each delay on ``truth``, each search started from the guess given
    (the coarser grid's value) or from the previous delay's positive value."""
    out, previous = [], None
    for i, delay in enumerate(delays):
        guess = guesses[i] if guesses is not None else previous
        guess = guess if guess else None  # 0 or None: no guess (a full search)
        loop = DelayedVoltageLoop(case=case, delay=float(delay), order=order, sampled_steps=steps)
        c = critical_damping(loop, truth, which, guess=guess)
        out.append(c)
        previous = c.value if c.value else previous
    return tuple(out)


def damping_delay_curve(case: str, params: Params | None = None, *, intervals=CURVE_GRIDS, delays=DELAYS,
                        order: int = CHEBYSHEV_ORDER) -> DampingDelayCurve:
    """The critical eta and zeta of ``case``'s loop against the voltage's delay, on each FD grid.

    Each grid's searches start from the coarser grid's values (a narrow bracket, widened by decades
    until it holds: the answer does not depend on the guess, only the cost does).

    Examples
    --------
    >>> c = damping_delay_curve("proposed", intervals=(8,), delays=(1e-6, 1e-3))
    >>> c.values("eta", 8)[0], c.values("eta", 8)[1] > 0
    (0.0, True)
    """
    params = paper() if params is None else params
    eta, zeta, prev = {}, {}, None
    for n in intervals:
        truth = sp.plant_model("fd", int(n), params)
        eta[n] = _critical_row(case, truth, delays, "eta", order,
                               None if prev is None else [c.value for c in eta[prev]])
        zeta[n] = _critical_row(case, truth, delays, "zeta", order,
                                None if prev is None else [c.value for c in zeta[prev]])
        prev = n
    return DampingDelayCurve(case, tuple(float(d) for d in delays), tuple(int(n) for n in intervals), int(order),
                             eta, zeta)


def chebyshev_check(case: str, params: Params | None = None, *, intervals: int = 20, delays=(1e-4, 1e-3, 1e-2),
                    order: int = CHEBYSHEV_ORDER) -> dict:
    """The critical eta and zeta at ``delays`` with the delay line of order ``order`` and of 2 ``order``.

    Returns {"order": (M, 2M), "eta": (values at M, values at 2M), "zeta": (...)}.
    """
    params = paper() if params is None else params
    truth = sp.plant_model("fd", int(intervals), params)
    out = {"order": (int(order), 2 * int(order)), "delays_s": tuple(float(d) for d in delays)}
    for which in ("eta", "zeta"):
        low = _critical_row(case, truth, delays, which, order)
        high = _critical_row(case, truth, delays, which, 2 * order, [c.value for c in low])
        out[which] = (tuple(c.value for c in low), tuple(c.value for c in high))
    return out


def sampled_check(case: str, params: Params | None = None, *, intervals: int = 10, delays=(3e-4, 1e-3),
                  steps=(4, 8, 16), which: str = "eta") -> dict:
    """The critical ``which`` at ``delays`` by the sampled-data model with each number of whole steps
    (:func:`sampled_delay_eigenvalues`) beside the Chebyshev collocation's.

    Returns {"steps": steps, "sampled": {k: values}, "chebyshev": values}.
    """
    params = paper() if params is None else params
    truth = sp.plant_model("fd", int(intervals), params)
    cheb = _critical_row(case, truth, delays, which, CHEBYSHEV_ORDER)
    guesses = [c.value for c in cheb]
    sampled = {int(k): tuple(c.value for c in _critical_row(case, truth, delays, which, CHEBYSHEV_ORDER,
                                                            guesses, steps=int(k))) for k in steps}
    return {"delays_s": tuple(float(d) for d in delays), "steps": tuple(int(k) for k in steps), "sampled": sampled,
            "chebyshev": tuple(guesses)}


# ------------------------------------------------------------------ margins converged in N

#: The grids of the margins; the voltage's delay margin (an N x N eigenproblem at each frequency) on the first three.
MARGIN_GRIDS = (20, 40, 80, 160, 320)
MARGIN_VOLTAGE_GRIDS = (20, 40, 80)
#: Frequencies of the margins' log grid (the eigenfrequency clusters are added); the voltage's scan on a finer
#: one (on N = 80 a 1000-point grid stepped over a pair of crossings: 5.04e-8 s instead of 4.95e-8 s, the value
#: of the 4000-point grid and of the collocation of the delay line).
MARGIN_POINTS = 1000
MARGIN_VOLTAGE_POINTS = 4000


def margins_convergence(case: str, params: Params | None = None, *, intervals=MARGIN_GRIDS,
                        voltage_intervals=MARGIN_VOLTAGE_GRIDS, points: int = MARGIN_POINTS,
                        voltage_points: int | None = None) -> dict:
    """{N: :meth:`vfm_analysis.linear.margins.Margins.as_dict`} of ``case`` on each grid.

    The voltage's delay margin is computed on ``voltage_intervals`` only (None elsewhere).
    """
    params = paper() if params is None else params
    return {int(n): margins(case, params, int(n), points=points, voltage=int(n) in voltage_intervals,
                            voltage_points=voltage_points).as_dict() for n in intervals}


def margins_table(params: Params | None = None, *, intervals=MARGIN_GRIDS, voltage_intervals=MARGIN_VOLTAGE_GRIDS,
                  points: int = MARGIN_POINTS, voltage_points: int = MARGIN_VOLTAGE_POINTS) -> dict:
    """The margins of both cases on each grid, rounded to 4 significant digits, with the settings they used.

    ``{"settings": {...}, "margins": {case: {"N": margins JSON}}}``: what ``reports/hardware.md`` stores in
    ``reports/data/hardware_margins.json`` (minutes on the finest grids) and reuses while its settings match.
    """
    settings = {"intervals": [int(n) for n in intervals], "voltage_intervals": [int(n) for n in voltage_intervals],
                "points": int(points), "voltage_points": int(voltage_points)}
    out = {}
    for case in ("proposed", "pid"):
        conv = margins_convergence(case, params, intervals=intervals, voltage_intervals=voltage_intervals,
                                   points=points, voltage_points=voltage_points)
        out[case] = {str(n): {"inputs": {ch: {k: _rounded(v) for k, v in d.items()} for ch, d in m["inputs"].items()},
                              "multiloop_disk_margin": _rounded(m["multiloop_disk_margin"])}
                     for n, m in conv.items()}
    return {"settings": settings, "margins": out}


def voltage_margin_check(case: str, margin: float, params: Params | None = None, *, intervals: int = 20,
                         order: int = CHEBYSHEV_ORDER, step: float = 0.01) -> tuple:
    """(stable at (1 - step) ``margin``, unstable at (1 + step) ``margin``) of the loop with its voltage delayed,
    by the Chebyshev collocation of the delay line: the frequency scan's margin checked by a separate method
    (a crossing the scan missed would leave the loop unstable below it)."""
    params = paper() if params is None else params
    truth = sp.plant_model("fd", int(intervals), params)

    def stable(delay):
        """The collocated delayed loop is stable (the spillover study's tolerance)."""
        a, tol = abscissa_of(DelayedVoltageLoop(case=case, delay=delay, order=order).eigenvalues(truth))
        return a <= tol

    return bool(stable((1 - step) * margin)), bool(not stable((1 + step) * margin))


def relative_change(values) -> float | None:
    """|last - previous| / |last| of a sequence of values (None: fewer than two finite ones, or a 0 last)."""
    finite = [float(v) for v in values if v is not None and np.isfinite(v)]
    if len(finite) < 2 or finite[-1] == 0:
        return None
    return abs(finite[-1] - finite[-2]) / abs(finite[-1])


def power_law(intervals, values) -> float | None:
    """The exponent p of value ~ N^p fitted (least squares in log-log) to the positive values given."""
    pairs = [(n, v) for n, v in zip(intervals, values) if v is not None and v > 0]
    if len(pairs) < 2:
        return None
    n, v = np.log([p[0] for p in pairs]), np.log([p[1] for p in pairs])
    return float(np.polyfit(n, v, 1)[0])


# ------------------------------------------------------------------ model error in the controller

#: The model errors: name -> (what it is, the [controller] values at factor f of the plant's).
MODEL_ERRORS = {
    "c2_tip_ratio": "c2 of the tip term (38) times f (c2_tip_ratio = f)",
    "c1_c2": "c1 and c2 both times f (the law's h_L times f, its beta_L times f^2)",
    "rho_M": "rho and M of the feed-forward both times f",
}
#: The factors searched: from 1 down to FACTOR_SPAN[0] and up to FACTOR_SPAN[1].
FACTOR_SPAN = (1e-2, 1e2)
#: Relative width of the bracket of each end (bisection in log f).
FACTOR_RTOL = 1e-3


def controller_values(error: str, factor: float, params: Params) -> dict:
    """The ``[controller]`` table of model error ``error`` at ``factor`` (see :data:`MODEL_ERRORS`)."""
    pl = params.plant
    if error == "c2_tip_ratio":
        return {"c2_tip_ratio": float(factor)}
    if error == "c1_c2":
        return {"h_L": float(factor * pl.h_L), "beta_L": float(factor**2 * pl.beta_L)}
    if error == "rho_M":
        return {"rho": float(factor * pl.rho), "M": float(factor * pl.M)}
    raise ValueError(f"unknown model error {error!r}; allowed: {', '.join(MODEL_ERRORS)}")


#: What the linear loop of a model error is at one factor: stable, unstable (an eigenvalue in the right
#: half-plane), or without an equilibrium on the branch through the set point (it folds before that factor).
LINEAR_VERDICTS = ("stable", "unstable", "no equilibrium")


def linear_verdict(case: str, params: Params, intervals: int) -> str:
    """The linearised loop on the FD model about its equilibrium (:mod:`vfm_analysis.linear.equilibrium`):
    one of :data:`LINEAR_VERDICTS` (the spectral abscissa within the spillover study's tolerance: stable)."""
    try:
        A = second_order(case, "fd", params, intervals=intervals).state_matrices()[0]
    except NoEquilibrium:
        return "no equilibrium"
    a, tol = abscissa_of(np.linalg.eigvals(A))
    return "stable" if a <= tol else "unstable"


def linear_stable(case: str, params: Params, intervals: int) -> bool:
    """The linearised loop on the FD model, about its equilibrium, is stable (:func:`linear_verdict`)."""
    return linear_verdict(case, params, intervals) == "stable"


def funnels_held(case: str, params: Params, intervals: int, t_end: float = 4.0) -> bool:
    """The nonlinear run completes with every funnel held."""
    return _held(simulate(case, params, intervals=intervals, t_end=t_end))


def factor_range(holds, span=FACTOR_SPAN, rtol: float = FACTOR_RTOL, *, failing: bool = False) -> tuple:
    """(low, high): the factors f around 1 for which ``holds(f)`` stays True, each end by bisection in log f.

    ``holds(1)`` must be True. An end is the last factor that holds (within ``rtol``, and within ``rtol``
    of its distance |log f| from 1 where that is below 1, so that a narrow range is resolved), scanning from 1 by
    factors of 2 to the span's end and bisecting the first failing step; the span's end itself when it
    holds there (the range reaches it: unbounded as far as searched). (None, None) when ``holds(1)`` fails.
    With ``failing`` it returns ((low, high), (below, above)): beside each end the nearest factor found
    that fails (None where the span's end holds), within ``rtol`` of it.

    Examples
    --------
    >>> lo, hi = factor_range(lambda f: 0.25 < f < 3.0)
    >>> round(lo, 2), round(hi, 2)
    (0.25, 3.0)
    """
    if not holds(1.0):
        return ((None, None), (1.0, 1.0)) if failing else (None, None)
    ends, bads = [], []
    for limit in (span[0], span[1]):
        step = 2.0 if limit > 1 else 0.5
        good = 1.0
        while True:
            trial = good * step
            trial = min(trial, limit) if limit > 1 else max(trial, limit)
            if not holds(trial):
                bad = trial
                break
            good = trial
            if good == limit:
                bad = None
                break
        if bad is not None:
            # Relative to the end's distance from 1 where that is below e: a narrow range's end is resolved too.
            while abs(np.log(bad / good)) > np.log(1.0 + rtol) * min(1.0, abs(np.log(bad))):
                mid = float(np.sqrt(good * bad))
                good, bad = (mid, bad) if holds(mid) else (good, mid)
        ends.append(float(good))
        bads.append(None if bad is None else float(bad))
    return ((ends[0], ends[1]), (bads[0], bads[1])) if failing else (ends[0], ends[1])


#: The model errors whose linear loop is computed: every one (about the loop's equilibrium, which the law's
#: rho, M, g, h_L, beta_L move off the set point; :mod:`vfm_analysis.linear.equilibrium`).
LINEARISABLE = tuple(MODEL_ERRORS)


@dataclass(frozen=True)
class ModelErrorRange:
    """The range of one model error that keeps a case stable (linear) and its funnels (nonlinear).

    Attributes
    ----------
    case, error : str
    linear : (float, float), (None, None) or None
        The factors (low, high) for which the loop linearised about its equilibrium on N =
        ``linear_intervals`` stays stable (an end equal to :data:`FACTOR_SPAN`'s: stable as far as searched);
        (None, None): unstable at f = 1; None: not computed.
    linear_ends : (str, str) or None
        Why the linear range ends below ``low`` and above ``high``: the :func:`linear_verdict` at the
        nearest failing factor (``unstable`` or ``no equilibrium``), or ``span`` where it reaches the span.
    funnels, funnels_fine : (float, float) or (None, None)
        The factors for which the nonlinear run on N = ``funnel_intervals`` (on 2 ``funnel_intervals``)
        keeps every funnel over the run.
    linear_intervals, funnel_intervals : int
    """

    case: str
    error: str
    linear: tuple | None
    funnels: tuple
    funnels_fine: tuple
    linear_intervals: int
    funnel_intervals: int
    linear_ends: tuple | None = None

    def as_dict(self) -> dict:
        """The JSON object (factors to 6 significant digits: a range as narrow as 1e-3 keeps 3 of its width)."""
        return {"case": self.case, "error": self.error,
                "linear": None if self.linear is None else [_rounded(v, 6) for v in self.linear],
                "linear_ends": None if self.linear_ends is None else list(self.linear_ends),
                "funnels": [_rounded(v, 6) for v in self.funnels],
                "funnels_2N": [_rounded(v, 6) for v in self.funnels_fine],
                "linear_intervals": self.linear_intervals, "funnel_intervals": self.funnel_intervals}


def model_error_range(case: str, error: str, params: Params | None = None, *, linear_intervals: int = 20,
                      funnel_intervals: int = 10, t_end: float = 4.0, rtol: float = FACTOR_RTOL) -> ModelErrorRange:
    """The linear and the nonlinear range of ``error`` (:data:`MODEL_ERRORS`) for ``case``, by bisection.

    The linear loop is linearised about its equilibrium at each factor (:func:`linear_verdict`); each end
    of its range carries the verdict just beyond it (:attr:`ModelErrorRange.linear_ends`).
    """
    params = paper() if params is None else params

    def at(f):
        """The parameters with the law's values at factor f."""
        return params.replace(controller=controller_values(error, f, params))

    lin = ends = None
    if error in LINEARISABLE:
        lin, bad = factor_range(lambda f: linear_stable(case, at(f), linear_intervals), rtol=rtol, failing=True)
        ends = tuple("span" if b is None else linear_verdict(case, at(b), linear_intervals) for b in bad)
    fun = factor_range(lambda f: funnels_held(case, at(f), funnel_intervals, t_end), rtol=rtol)
    fine = factor_range(lambda f: funnels_held(case, at(f), 2 * funnel_intervals, t_end), rtol=rtol)
    return ModelErrorRange(case, error, lin, fun, fine, int(linear_intervals), int(funnel_intervals), ends)


# ------------------------------------------------------------------ the hardware study (vfm hardware, vfm report)

#: What the report's study computes, and on which grids (its cost: a few tens of seconds on one core).
STUDY_SETTINGS = {"intervals": 10, "authority_rtol": 0.01, "t_end": 4.0, "curve_grids": CURVE_GRIDS,
                  "delays_s": DELAYS, "chebyshev_order": CHEBYSHEV_ORDER, "margin_grids": (20, 40),
                  "margin_points": MARGIN_POINTS, "margin_voltage_points": MARGIN_VOLTAGE_POINTS,
                  "error_linear_intervals": 20, "error_funnel_intervals": 10,
                  "factor_span": FACTOR_SPAN, "factor_rtol": FACTOR_RTOL, "noise": NOISE_SETTINGS}
#: Two grids agree on a least authority when they differ by at most this fraction.
AUTHORITY_RTOL = 0.05
#: Two grids agree on a margin when they differ by at most this fraction.
MARGIN_RTOL = 1e-3


def least_authority_table(params: Params | None = None, *, intervals: int = 10, rtol: float = 1e-3,
                          t_end: float = 4.0) -> dict:
    """The least authorities of both cases on N = ``intervals`` and on 2N, with the peak demands and brackets.

    The JSON of ``vfm hardware``: ``least_authority`` (N), ``least_authority_check`` (2N), ``peak_demand``,
    ``bracketed`` (N), ``intervals``, ``check_intervals``.
    """
    params = paper() if params is None else params
    n = int(intervals)
    data = {"least_authority": {}, "least_authority_check": {}, "peak_demand": {}, "bracketed": {},
            "intervals": n, "check_intervals": 2 * n}
    for case in ("proposed", "pid"):
        for key, grid in (("least_authority", n), ("least_authority_check", 2 * n)):
            peaks = peak_demands(case, params, intervals=grid, t_end=t_end)
            found = {t: least_authority(case, t, params, intervals=grid, t_end=t_end, rtol=rtol, peaks=peaks)
                     for t in TARGETS}
            data[key][case] = {t: a.limit for t, a in found.items()}
            if grid == n:
                data["peak_demand"][case] = dict(peaks["peaks"])
                data["bracketed"][case] = {t: a.bracket for t, a in found.items()}
    return data


def critical_limit_run(case: str, table: dict, params: Params | None = None, *, intervals: int = 10,
                       t_end: float = 4.0):
    """The nonlinear run of ``case`` with all four actuators at their least authority scaled together.

    ``table`` is :func:`least_authority_table`'s; None when no limit holds for ``case``.
    """
    params = paper() if params is None else params
    factor = table["least_authority"][case]["all_scaled"]
    if factor is None:
        return None
    peaks = table["peak_demand"][case]
    limits = {f"{a}_max": factor * peaks[a] for a in ACTUATOR_NAMES if peaks[a] > 0}
    return simulate(case, params.replace(actuators=limits), intervals=intervals, t_end=t_end)


def _rounded(x, digits: int = 4):
    """A float to ``digits`` significant digits (None stays None)."""
    return None if x is None or not np.isfinite(x) else float(f"{x:.{digits}g}")


def hardware_study(params: Params | None = None, *, settings: dict | None = None, margins: dict | None = None,
                   noise: dict | None = None) -> dict:
    """Everything ``reports/hardware.md`` says, as one JSON-ready dict (values rounded: identical on every machine).

    Keys: ``settings``, the least authorities (:func:`least_authority_table`), ``damping_delay``
    {case: :meth:`DampingDelayCurve.as_dict`}, ``chebyshev_check`` and ``sampled_check`` (Case 3),
    ``margins`` {case: {N: margins}}, ``model_error`` {case: {error: :meth:`ModelErrorRange.as_dict`}}.
    ``margins``, when given, is a :func:`margins_table` already computed (the report's stored one, on grids
    up to N = 320); otherwise the margins are computed on the settings' ``margin_grids``. ``noise``, when
    given, is a :func:`~vfm_analysis.studies.noise.noise_study` already computed (the report's stored one);
    otherwise it runs with the settings' ``noise`` (minutes with :data:`~vfm_analysis.studies.noise.NOISE_SETTINGS`).
    """
    params = paper() if params is None else params
    s = dict(STUDY_SETTINGS, **(settings or {}))
    data = {"settings": {k: list(v) if isinstance(v, tuple) else v for k, v in s.items() if k != "noise"}}
    table = least_authority_table(params, intervals=s["intervals"], rtol=s["authority_rtol"], t_end=s["t_end"])
    for key in ("least_authority", "least_authority_check", "peak_demand"):
        data[key] = {c: {t: _rounded(v) for t, v in d.items()} for c, d in table[key].items()}
    data["bracketed"], data["intervals"], data["check_intervals"] = (table["bracketed"], table["intervals"],
                                                                     table["check_intervals"])
    data["damping_delay"] = {case: damping_delay_curve(case, params, intervals=s["curve_grids"],
                                                       delays=s["delays_s"], order=s["chebyshev_order"]).as_dict()
                             for case in ("proposed", "pid")}
    data["chebyshev_check"] = {}
    for case in ("proposed", "pid"):
        cheb = chebyshev_check(case, params, intervals=s["curve_grids"][1], order=s["chebyshev_order"],
                               delays=(1e-3, 1e-2))
        data["chebyshev_check"][case] = {"order": list(cheb["order"]), "delays_s": list(cheb["delays_s"]),
                                         "intervals": s["curve_grids"][1],
                                         **{w: [[_round(v) for v in row] for row in cheb[w]] for w in ("eta", "zeta")}}
    samp = sampled_check("proposed", params, intervals=s["curve_grids"][0])
    data["sampled_check"] = {"delays_s": list(samp["delays_s"]), "steps": list(samp["steps"]),
                             "intervals": s["curve_grids"][0], "chebyshev": [_round(v) for v in samp["chebyshev"]],
                             "sampled": {str(k): [_round(v) for v in row] for k, row in samp["sampled"].items()}}
    if margins is None:
        margins = margins_table(params, intervals=s["margin_grids"], voltage_intervals=s["margin_grids"],
                                points=s["margin_points"], voltage_points=s["margin_voltage_points"])
    # Grids in increasing N (a stored table's keys are strings, in whatever order its file has them).
    data["margins"] = {case: {n: m[n] for n in sorted(m, key=int)} for case, m in margins["margins"].items()}
    data["settings"]["margin_grids"] = list(margins["settings"]["intervals"])
    data["settings"]["margin_points"] = margins["settings"]["points"]
    data["settings"]["margin_voltage_points"] = margins["settings"].get("voltage_points", margins["settings"]["points"])
    data["voltage_margin_check"] = {}
    for case in ("proposed", "pid"):
        rows = []
        for n, m in data["margins"][case].items():
            dm = m["inputs"]["v"]["delay_margin_s"]
            if dm is not None:
                below, above = voltage_margin_check(case, dm, params, intervals=int(n), order=s["chebyshev_order"])
                rows.append({"intervals": int(n), "stable_below": below, "unstable_above": above})
        data["voltage_margin_check"][case] = rows
    data["model_error"] = {case: {e: model_error_range(case, e, params, linear_intervals=s["error_linear_intervals"],
                                                       funnel_intervals=s["error_funnel_intervals"], t_end=s["t_end"],
                                                       rtol=s["factor_rtol"]).as_dict()
                                  for e in MODEL_ERRORS} for case in ("proposed", "pid")}
    data["noise"] = noise if noise is not None else noise_study(params, settings=s["noise"])
    return data


# ------------------------------------------------------------------ the sentences of the report

_CASE = {"proposed": "Case 3 (proposed)", "pid": "Case 2 (PID)"}
_UNITS = {"tau": "N m", "u_m": "N", "u_L": "N", "v": "V", "all_scaled": "of each peak demand"}


def _g(x) -> str:
    """A number to 3 significant digits."""
    return f"{x:.3g}"


def _agree(a, b, rtol: float) -> bool:
    """Two critical values agree: both None, both 0, or within ``rtol`` of each other."""
    if a is None or b is None or a == 0 or b == 0:
        return a == b
    return abs(a - b) <= rtol * max(abs(a), abs(b))


def check_sentences(data: dict) -> list:
    """Whether the collocation of twice the order, and the sampled-data loop, agree with the curve's values."""
    out = []
    for case, c in data["chebyshev_check"].items():
        bad = [f"{w} at {d:g} s ({_g(x) if x is not None else 'none'} against "
               f"{_g(y) if y is not None else 'none'})" for w in ("eta", "zeta")
               for d, x, y in zip(c["delays_s"], c[w][0], c[w][1]) if not _agree(x, y, CONVERGENCE_RTOL)]
        where = f"on N = {c['intervals']} at {', '.join(f'{d:g}' for d in c['delays_s'])} s"
        if bad:
            out.append(f"{_CASE[case]}: the collocation of order {c['order'][1]} differs from order {c['order'][0]} "
                       f"by more than {_g(100 * CONVERGENCE_RTOL)} % {where}: {'; '.join(bad)}; the curve's values "
                       "there are not converged in the order.")
        else:
            out.append(f"{_CASE[case]}: the collocation of order {c['order'][1]} gives the critical eta and zeta of "
                       f"order {c['order'][0]} within {_g(100 * CONVERGENCE_RTOL)} % {where}.")
    samp = data.get("sampled_check")
    if samp:
        last = samp["sampled"][str(samp["steps"][-1])]
        ok = all(_agree(x, y, CONVERGENCE_RTOL) for x, y in zip(last, samp["chebyshev"]))
        out.append(f"Case 3 (proposed): the exact sampled-data loop with {samp['steps'][-1]} whole steps "
                   + ("gives" if ok else "does not give") + f" the collocation's critical eta within "
                   f"{_g(100 * CONVERGENCE_RTOL)} % on N = {samp['intervals']} at "
                   f"{', '.join(f'{d:g}' for d in samp['delays_s'])} s.")
    return out


def authority_sentences(data: dict) -> list:
    """One sentence per case on its least authorities and whether the finer grid confirms them."""
    out = []
    n, n2 = data["intervals"], data["check_intervals"]
    for case in ("proposed", "pid"):
        found, check = data["least_authority"][case], data["least_authority_check"][case]
        if all(v is None for v in found.values()):
            out.append(f"{_CASE[case]}: no actuator limit keeps every funnel, since the run without limits "
                       f"does not keep them (N = {n}).")
            continue
        worst = []
        for t, v in found.items():
            c = check.get(t)
            if v is None or c is None:
                worst.append(np.inf if (v is None) != (c is None) else 0.0)
            else:
                worst.append(abs(c - v) / max(abs(c), abs(v)))
        spread = max(worst)
        share = found["all_scaled"]
        scaled = (f"all four together need {_g(100 * share)} % of their peak demands" if share is not None
                  else "no common fraction of the peak demands suffices")
        agree = (f"N = {n2} confirms every value within {_g(100 * AUTHORITY_RTOL)} % (largest difference "
                 f"{_g(100 * spread)} %)" if spread <= AUTHORITY_RTOL else
                 f"N = {n2} differs by up to {_g(100 * spread) if np.isfinite(spread) else 'a missing value'}"
                 f"{' %' if np.isfinite(spread) else ''}: these least authorities are not converged in N")
        out.append(f"{_CASE[case]}: {scaled}; {agree}.")
    return out


def delay_sentences(data: dict) -> list:
    """Per case: how the voltage's delay margin falls with N, and where the critical damping has converged."""
    out = []
    for case in ("proposed", "pid"):
        m = data["margins"][case]
        grids = [int(n) for n in m if m[n]["inputs"]["v"]["delay_margin_s"] is not None]
        dv = [m[str(n)]["inputs"]["v"]["delay_margin_s"] for n in grids]
        p = power_law(grids, dv)
        if p is not None and len(grids) >= 2:
            trend = ("falls" if dv[-1] < dv[0] else "does not fall")
            datko = (": a margin that vanishes as the grid refines, as Datko's result for the undamped PDE "
                     "loop predicts" if dv[-1] < dv[0] else "")
            out.append(f"{_CASE[case]}: the voltage's delay margin {trend} with N, from {_g(dv[0])} s on "
                       f"N = {grids[0]} to {_g(dv[-1])} s on N = {grids[-1]} (about N^{p:.1f}){datko}.")
        checks = data.get("voltage_margin_check", {}).get(case) or []
        if checks:
            grids_checked = ", ".join(str(c["intervals"]) for c in checks)
            failed = [c for c in checks if not (c["stable_below"] and c["unstable_above"])]
            if not failed:
                out.append(f"{_CASE[case]}: on N = {grids_checked} the collocation of the delay line confirms the "
                           "voltage's delay margin (stable 1 % below it, unstable 1 % above).")
            else:
                what = "; ".join(f"N = {c['intervals']}: "
                                 + ("unstable 1 % below it" if not c["stable_below"] else "stable 1 % above it")
                                 for c in failed)
                out.append(f"{_CASE[case]}: the collocation of the delay line does not confirm the voltage's delay "
                           f"margin ({what}): the frequency scan missed a crossing or the margin is not where it "
                           "says.")
        curve = data["damping_delay"][case]
        for which, name in (("eta", "Kelvin-Voigt eta"), ("zeta", "modal zeta")):
            conv = curve["converged"][which]
            delays = [d for d, c in zip(curve["delays_s"], conv) if c]
            fine = curve[f"critical_{which}"][str(curve["intervals"][-1])]
            grow = [d for d, c, v in zip(curve["delays_s"], conv, fine) if not c and v is not None and v > 0]
            none = [d for d, v in zip(curve["delays_s"], fine) if v is None]
            parts = []
            if delays:
                where = (f"{_g(min(delays))} s" if len(delays) == 1 else f"{_g(min(delays))} s to {_g(max(delays))} s")
                parts.append(f"the critical {name} is converged in N (the two finest grids within "
                             f"{_g(100 * CONVERGENCE_RTOL)} %) at {len(delays)} of {len(conv)} delays ({where})")
            else:
                parts.append(f"the critical {name} is converged in N at none of the delays")
            if grow:
                parts.append(f"at {', '.join(_g(d) for d in grow)} s it still changes with N")
            if none:
                parts.append(f"at {', '.join(_g(d) for d in none)} s no damping up to the study's upper end "
                             "stabilises the loop")
            out.append(f"{_CASE[case]}: " + "; ".join(parts) + ".")
    return out


def margin_sentences(data: dict) -> list:
    """Per case: whether each point channel's margins agree on the two finest grids."""
    out = []
    for case in ("proposed", "pid"):
        m = data["margins"][case]
        grids = list(m)
        if len(grids) < 2:
            continue
        a, b = m[grids[-2]], m[grids[-1]]
        moved = []
        for ch in ("tau", "u_m", "u_L"):
            for key in ("gain_margin", "phase_margin_deg", "disk_margin", "delay_margin_s"):
                x, y = a["inputs"][ch][key], b["inputs"][ch][key]
                if (x is None) != (y is None) or (x is not None and abs(y - x) > MARGIN_RTOL * abs(y)):
                    moved.append(f"{key} at {ch}")
        x, y = a["multiloop_disk_margin"], b["multiloop_disk_margin"]
        if (x is None) != (y is None) or (x is not None and abs(y - x) > MARGIN_RTOL * abs(y)):
            moved.append("the multiloop disk margin")
        if moved:
            out.append(f"{_CASE[case]}: between N = {grids[-2]} and N = {grids[-1]} these margins move by more than "
                       f"{_g(100 * MARGIN_RTOL)} %: {', '.join(moved)}.")
        else:
            out.append(f"{_CASE[case]}: every gain, phase, disk and delay margin at tau, u_m, u_L and the multiloop "
                       f"disk margin agree within {_g(100 * MARGIN_RTOL)} % on N = {grids[-2]} and N = {grids[-1]}.")
    return out


def factor_text(x) -> str:
    """A factor f as text: 4 significant digits, or, within 0.1 of 1, enough decimals for 3 of f - 1; '-' for None.

    Examples
    --------
    >>> factor_text(6.3214), factor_text(1.0052146), factor_text(0.99807), factor_text(None)
    ('6.321', '1.00521', '0.99807', '-')
    """
    if x is None:
        return "-"
    d = abs(x - 1.0)
    if d == 0 or d >= 0.1:
        return f"{x:.4g}"
    return f"{x:.{max(4, 2 - int(np.floor(np.log10(d))))}f}"


def _funnels_against_linear(r, lin, ends, run) -> list:
    """The clause comparing the funnels' range with the linear one on the same grid (none when not comparable)."""
    same = {r["funnel_intervals"]: r["funnels"], 2 * r["funnel_intervals"]: r["funnels_2N"]}
    held = same.get(r["linear_intervals"])
    if lin is None or lin[0] is None or held is None or held[0] is None:
        return []
    beyond = [f"{side} {factor_text(end)}" for side, end, far, reason in
              (("below", lin[0], held[0] < lin[0], ends[0]), ("above", lin[1], held[1] > lin[1], ends[1]))
              if far and reason == "no equilibrium"]
    if beyond:
        return [f"on N = {r['linear_intervals']} the funnels hold over {run} beyond the linear range "
                f"({' and '.join(beyond)}), where the loop has no rest state on that branch: there they are held "
                "for the run's length only"]
    if lin[0] <= held[0] and held[1] <= lin[1]:
        return [f"on N = {r['linear_intervals']} the funnels' range lies within the linear range"]
    return []


def model_error_sentences(data: dict) -> list:
    """Per case and model error: the range that stays stable (linear, about the loop's equilibrium), why it
    ends, the range that keeps the funnels (nonlinear), and where the funnels' range reaches beyond the
    linear one on the same grid (the run keeps its funnels there only for its length)."""
    span = data["settings"]["factor_span"]
    t_end = data["settings"].get("t_end")
    run = f"the {t_end:g} s run" if t_end is not None else "the run"
    out = []

    def interval(r):
        """The range as text, its ends marked where they reach the span searched."""
        lo, hi = r
        left = f"below {_g(span[0])}" if lo is not None and lo <= span[0] else None
        right = f"above {_g(span[1])}" if hi is not None and hi >= span[1] else None
        text = f"[{factor_text(lo)}, {factor_text(hi)}]"
        reach = [x for x in (left, right) if x]
        return text + (f" (searched no further: it may extend {' and '.join(reach)})" if reach else "")

    why = {"no equilibrium": "the loop has no rest state on the branch through the set point",
           "unstable": "its rest state is unstable (an eigenvalue in the right half-plane)"}
    for case in ("proposed", "pid"):
        for error, r in data["model_error"][case].items():
            parts = []
            lin, ends = r["linear"], r.get("linear_ends") or ("span", "span")
            if lin is None:
                parts.append("no linear loop was computed")
            elif lin[0] is None:
                parts.append(f"the linear loop (N = {r['linear_intervals']}) is unstable already without error")
            else:
                parts.append(f"the loop linearised about its rest state (N = {r['linear_intervals']}) stays stable "
                             f"for f in {interval(lin)}")
                reasons = [(side, ends[i]) for i, side in enumerate(("below", "above")) if ends[i] in why]
                if len(reasons) == 2 and reasons[0][1] == reasons[1][1]:
                    parts.append(f"below and above it {why[reasons[0][1]]}")
                else:
                    parts.extend(f"{side} it {why[reason]}" for side, reason in reasons)
            if r["funnels"][0] is None:
                parts.append("the funnels are lost already without error")
            else:
                fine = r["funnels_2N"]
                parts.append(f"the funnels hold for f in {interval(r['funnels'])} on N = {r['funnel_intervals']}"
                             + (f" and in {interval(fine)} on N = {2 * r['funnel_intervals']}" if fine[0] is not None
                                else f", on N = {2 * r['funnel_intervals']} not even at f = 1"))
            parts += _funnels_against_linear(r, lin, ends, run)
            out.append(f"{_CASE[case]}, {MODEL_ERRORS[error]}: " + "; ".join(parts) + ".")
    return out
