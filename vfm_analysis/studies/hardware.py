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

from vfm_analysis.linear.margins import delay_generator, loop_parts
from vfm_analysis.model.params import ACTUATOR_NAMES, Params, paper
from vfm_analysis.simulation.simulate import simulate
from vfm_analysis.spillover import models as sp
from vfm_analysis.spillover.critical import CONVERGENCE_RTOL, LoopSpec, _round, critical_damping

__all__ = ["Authority", "least_authority", "peak_demands", "TARGETS", "DELAYS", "CURVE_GRIDS", "CHEBYSHEV_ORDER",
           "DelayedVoltageLoop", "sampled_delay_eigenvalues", "DampingDelayCurve", "damping_delay_curve",
           "chebyshev_check", "sampled_check"]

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
        eta[n] = _critical_row(case, truth, delays, "eta", order, None if prev is None else [c.value for c in eta[prev]])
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
