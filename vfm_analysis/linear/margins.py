"""Stability margins of the linearised Case 2 and Case 3 loops: gain, phase, disk and delay margins.

The closed loop of :func:`vfm_analysis.linear.models.second_order` is split
at one actuator: ``tau``, ``u_m``, ``u_L`` (a point input each) or ``v`` (the
piezo voltage, whose feedback is the whole distributed force of the law's
voltage on the link nodes: N signals). With the law's output at that channel
u = -C x (C the law's row, e.g. tau = -(k1 e1 + kd1 e1_t) for Case 3 with
Pi linearised), the loop broken there is L(s) = C (sI - A_o)^-1 B, where
A_o = A + B C is the closed loop without that channel's feedback; closing
u = -y gives the closed loop back (negative feedback, python-control's
convention).

* **Gain and phase margins** (loop at a time, point channels):
  ``control.stability_margins`` on the frequency response of L.
* **Disk margins**: ``control.disk_margins`` (balanced, skew 0), per point
  channel and for the three point channels broken together (the multiloop
  disk margin).
* **Delay margin** of a channel: the smallest delay tau > 0 of its
  feedback, u(t) = -y(t - tau), for which the loop loses stability. With the
  loop stable at tau = 0, roots cross the imaginary axis at s = i omega when
  an eigenvalue mu of L(i omega) has |mu| = 1 and e^{-i omega tau} mu = -1, so
  tau = arg(-mu) / omega (arg in [0, 2 pi)); the margin is the least such
  tau over all crossings. For a point channel every crossing comes from one
  Hamiltonian eigenproblem (|L(i omega)| = 1, :func:`delay_margin`), refined
  by bisection to a relative 1e-12 in omega; for the voltage (N signals)
  the crossings are bracketed on a frequency grid (a log grid and points
  around every eigenfrequency of A_o) and refined by bisection, a scan that
  can step over a pair of close crossings. Error control: the result is
  checked against a separate method, the Chebyshev collocation of the delay
  line
  (:func:`delay_margin_spectral`, the rightmost root of the discretised
  delay equation found by bisection in tau), and against the closed form
  of a one-mode loop (``tests/test_margins.py``).

Cost: many small dense eigenproblems; run them with one BLAS thread
(``vfm margins`` does, through :func:`vfm_analysis.spillover.critical.single_threaded_blas`).

Examples
--------
>>> from vfm_analysis import paper
>>> loop = loop_parts("proposed", paper(), 10)
>>> loop.channels
('tau', 'u_m', 'u_L', 'v')
>>> round(delay_margin(loop, "u_m"), 6) > 0
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfm_analysis.controllers import paper as paper_laws
from vfm_analysis.linear.models import fd_operators, second_order
from vfm_analysis.model.params import Params, paper

__all__ = ["LoopParts", "Margins", "delay_margin", "delay_margin_spectral", "loop_parts", "loop_system",
           "margins", "CHANNELS", "POINT_CHANNELS"]

#: The channels a loop is broken at.
CHANNELS = ("tau", "u_m", "u_L", "v")
POINT_CHANNELS = ("tau", "u_m", "u_L")
#: Relative tolerance of the crossing frequencies (bisection).
OMEGA_RTOL = 1e-12


@dataclass(frozen=True)
class LoopParts:
    """A closed loop split at its channels: A = A_o(j) - B_j C_j for each channel j.

    Parameters
    ----------
    case : str
        ``pid`` or ``proposed``.
    intervals : int
        N of the FD model.
    A : ndarray (n, n)
        The closed loop's state matrix [1/s] (states of the linear model).
    B, C : dict
        Per channel: B_j (n, m_j), the rates per unit input (for ``v``, per unit
        nodal force [N]); C_j (m_j, n), the law's output u_j = -C_j x.
    states : tuple of str
        State names.
    """

    case: str
    intervals: int
    A: np.ndarray
    B: dict
    C: dict
    states: tuple

    @property
    def channels(self) -> tuple:
        """The channels, :data:`CHANNELS`."""
        return CHANNELS

    def open_at(self, channel) -> np.ndarray:
        """A_o: the closed loop without the feedback of ``channel``.

        Parameters
        ----------
        channel : str or tuple of str
            One channel of :data:`CHANNELS` or several.

        Returns
        -------
        ndarray (n, n)
            A + sum_j B_j C_j over the channels [1/s].
        """
        names = (channel,) if isinstance(channel, str) else tuple(channel)
        A = self.A.copy()
        for name in names:
            A += self.B[name] @ self.C[name]
        return A


def _check_channel(channel) -> None:
    if channel not in CHANNELS:
        raise ValueError(f"unknown channel {channel!r}; allowed: {', '.join(CHANNELS)}")


def loop_parts(case: str, params: Params | None = None, intervals: int = 20) -> LoopParts:
    """The linearised loop of ``case`` on the FD model, split at its channels.

    Parameters
    ----------
    case : {"pid", "proposed"}
        The law.
    params : Params, optional
        Parameters (the paper's by default); the law's values must be the plant's (a ValueError otherwise:
        the loop then rests off the set point, see :mod:`vfm_analysis.linear.equilibrium`).
    intervals : int
        N of the FD model.

    Returns
    -------
    LoopParts
        The closed loop and each channel's B_j, C_j.
    """
    if case not in ("pid", "proposed"):
        raise ValueError(f"case must be 'pid' or 'proposed', got {case!r}")
    params = paper() if params is None else params
    changed = paper_laws.set_point_breakers(params)
    if changed:
        raise ValueError(f"loop_parts splits the loop about its set point; with controller.{changed[0]} not the "
                         "plant's the loop rests elsewhere (second_order linearises about that equilibrium)")
    model = second_order(case, "fd", params, intervals=intervals)
    A, B_all, _, _ = model.state_matrices()
    ops = fd_operators(params.plant, intervals)
    lin = paper_laws.law(case).linearisation(params, ops)
    assert lin is not None  # the paper's laws offer their linearisation (None is the base Controller's)
    nq = len(model.coordinates)
    nz = len(model.integrals)
    n = 2 * nq + nz
    link = slice(2, nq)
    tip = ops.tip
    # {channel: ((state index or "tip", proportional gain), rate gain, integral gain or None)}
    rows: dict[str, tuple[tuple[int | str, float], float, float | None]]
    if case == "proposed":
        g, perf = params.proposed, params.performance
        rows = {"tau": ((0, g.kp1 + 2 * perf.lambda1_inf), g.kd1, None),
                "u_m": ((1, g.kp2 + 2 * perf.lambda2_inf), g.kd2, None),
                "u_L": (("tip", g.kp3 + 2 * perf.lambda3_inf), g.kd3, None)}
    else:
        k = params.pid
        rows = {"tau": ((0, k.k1), k.k2, k.k3), "u_m": ((1, k.k4), k.k5, k.k6), "u_L": (("tip", k.k7), k.k8, k.k9)}
    B, C = {}, {}
    for j, name in enumerate(POINT_CHANNELS):
        (where, kp), kd, ki = rows[name]
        c = np.zeros(n)
        if isinstance(where, str):  # "tip"
            c[link] = kp * tip
            c[nq + 2 : 2 * nq] = kd * tip
        else:
            c[where] = kp
            c[nq + where] = kd
        if ki is not None:
            c[2 * nq + j] = ki
        B[name] = B_all[:, [j]]
        C[name] = c[None, :]
    # The voltage: the law's link stiffness and damping beyond the tip force u_L (the piezo's share of EI,
    # kp4 / k10 + k12, kd4 / k11 and, under PID, (38)), acting as nodal forces on the link.
    kp_L, kd_L = rows["u_L"][0][1], rows["u_L"][1]
    Kv = lin.stiffness[link, link] - kp_L * np.outer(tip, tip)
    Dv = lin.damping[link, link] - kd_L * np.outer(tip, tip)
    Cv = np.zeros((nq - 2, n))
    Cv[:, link] = Kv
    Cv[:, nq + 2 : 2 * nq] = Dv
    Bv = np.zeros((n, nq - 2))
    unit = np.zeros((nq, nq - 2))
    unit[link] = np.eye(nq - 2)
    Bv[nq : 2 * nq] = np.linalg.solve(model.mass, unit)
    B["v"], C["v"] = Bv, Cv
    return LoopParts(case, int(intervals), A, B, C, tuple(model.states))


def loop_system(loop: LoopParts, channels=POINT_CHANNELS):
    """L(s) broken at ``channels`` together.

    Parameters
    ----------
    loop : LoopParts
        The split loop.
    channels : sequence of str
        Point channels (not ``v``).

    Returns
    -------
    control.StateSpace
        Named: inputs u_j, outputs y_j.
    """
    import control as ct

    names = tuple(channels)
    for name in names:
        _check_channel(name)
        if name == "v":
            raise ValueError("the voltage loop has N signals; its margins are the delay margin only")
    A = loop.open_at(names)
    B = np.hstack([loop.B[c] for c in names])
    C = np.vstack([loop.C[c] for c in names])
    return ct.ss(A, B, C, np.zeros((len(names), len(names))), states=list(loop.states),
                 inputs=list(names), outputs=[f"y_{c}" for c in names], name=f"L_{loop.case}_{'_'.join(names)}")


class _Response:
    """L(i omega) of one channel: through the complex Schur form of A_o (exact to rounding, O(n^2 m) a
    frequency) and, for the scan of a many-signal channel, through its eigendecomposition (O(n m^2))."""

    def __init__(self, loop: LoopParts, channel: str):
        import scipy.linalg

        A_o = loop.open_at(channel)
        T, Q = scipy.linalg.schur(A_o.astype(complex), output="complex")
        self.T, self.Bq, self.Cq = T, Q.conj().T @ loop.B[channel], loop.C[channel] @ Q
        self.lam = np.diag(T).copy()
        self.modal = None
        if loop.B[channel].shape[1] > 1:  # many signals: a modal scan, refined by the Schur form
            lam, V = np.linalg.eig(A_o)
            self.modal = (lam, loop.C[channel] @ V, np.linalg.solve(V, loop.B[channel]))

    def eigenvalues(self, omega: float, exact: bool = True) -> np.ndarray:
        """The eigenvalues mu of L(i omega) (``exact=False``: by the modal sum, where there is one)."""
        if exact or self.modal is None:
            L = self.matrix(omega)
        else:
            lam, Cm, Bm = self.modal
            L = Cm @ (Bm / (1j * omega - lam)[:, None])
        return np.linalg.eigvals(L) if L.shape[0] > 1 else L[0]

    def matrix(self, omega: float) -> np.ndarray:
        """L(i omega), m x m."""
        import scipy.linalg

        n = self.T.shape[0]
        X = scipy.linalg.solve_triangular(1j * omega * np.eye(n) - self.T, self.Bq, check_finite=False)
        return self.Cq @ X


def _frequency_grid(lam: np.ndarray, points: int) -> np.ndarray:
    """A log grid over the loop's band plus a cluster around every eigenfrequency of A_o [rad/s]."""
    top = max(10.0, 4.0 * float(np.max(np.abs(lam))))
    grid = [np.logspace(-3, np.log10(top), points)]
    for z in lam[lam.imag > 0]:
        width = max(abs(z.real), 1e-6 * abs(z))
        grid.append(z.imag + width * np.array([-50, -10, -3, -1, -0.3, 0, 0.3, 1, 3, 10, 50]))
    omega = np.concatenate(grid)
    return np.unique(omega[omega > 0])


def delay_margin(loop: LoopParts, channel: str, *, points: int = 4000) -> float:
    """The smallest destabilising delay [s] of ``channel``'s feedback (inf: none; 0: unstable without delay).

    A root of the delayed loop reaches the imaginary axis at i omega only where an eigenvalue mu of L(i omega)
    has |mu| = 1 (module docstring), so the margin is the least arg(-mu) / omega over those frequencies:

    * one signal (tau, u_m, u_L): |L(i omega)| = 1 exactly where i omega is an eigenvalue of the Hamiltonian
      matrix [[A_o, B B^T], [-C^T C, -A_o^T]] (the test of the H-infinity norm at level 1, Boyd, Balakrishnan
      and Kabamba, Math. Control Signals Systems 2 (1989)): all crossings from one eigenproblem, each then
      refined by bisection on |L| - 1 to OMEGA_RTOL, and joined by the crossings of the scan below: on fine
      grids ||H|| grows with the top frequency and rounding can move a low crossing's eigenvalue off the
      axis (Case 2 at tau on N = 320: the Hamiltonian alone gives 0.0350 s, the scan's crossing 0.0288 s),
      so the least over both is taken; every crossing is checked to have |L| = 1;
    * many signals (v): the count of eigenvalues with |mu| > 1 on a log grid of ``points`` points plus
      clusters around every eigenfrequency of A_o (modal sums), each change of it refined by bisection. This
      scan can step over a pair of crossings between two grid points (a band where |mu| > 1 narrower than
      the grid's step): its result is an upper bound, which the report checks against the collocation of
      the delay line (stable just below it, unstable just above). A certified subdivision (Bauer-Fike with a
      modal bound of ||L(i omega) - L(i c)||) was tried and needs millions of frequencies where |mu| stays
      near 1 over a wide band, so it is not used.

    Not controlled: the rounding of the eigendecompositions.

    Parameters
    ----------
    loop : LoopParts
        The split loop.
    channel : str
        One of :data:`CHANNELS`.
    points : int
        Points of the scan's log grid.

    Returns
    -------
    float
        The delay margin [s].
    """
    _check_channel(channel)
    if np.max(np.linalg.eigvals(loop.A).real) >= 0:
        return 0.0
    resp = _Response(loop, channel)
    if loop.B[channel].shape[1] == 1:
        # Every crossing either method finds is a verified one (|L| = 1 there), so the least over both is
        # still the margin of a crossing, and never above either method's own.
        return min(_hamiltonian_delay_margin(resp, loop.open_at(channel), loop.B[channel], loop.C[channel]),
                   _scanned_delay_margin(resp, points))
    return _scanned_delay_margin(resp, points)


def _scanned_delay_margin(resp, points: int) -> float:
    """The many-signal scan: |mu| > 1 counted on the grid (modal sums), each change refined by bisection
    (the Schur form); a pair of crossings between two grid points is not seen."""
    omega = _frequency_grid(resp.lam, points)
    outside = np.array([int(np.sum(np.abs(resp.eigenvalues(w, exact=False)) > 1.0)) for w in omega])
    best = np.inf
    for i in np.nonzero(np.diff(outside) != 0)[0]:
        lo, hi = omega[i], omega[i + 1]
        count_lo = int(np.sum(np.abs(resp.eigenvalues(lo)) > 1.0))
        if count_lo == int(np.sum(np.abs(resp.eigenvalues(hi)) > 1.0)):
            continue  # the modal scan's bracket does not hold exactly: no crossing here
        while hi - lo > OMEGA_RTOL * hi:
            mid = 0.5 * (lo + hi)
            if int(np.sum(np.abs(resp.eigenvalues(mid)) > 1.0)) == count_lo:
                lo = mid
            else:
                hi = mid
        w = 0.5 * (lo + hi)
        mu = np.atleast_1d(resp.eigenvalues(w))
        k = int(np.argmin(np.abs(np.abs(mu) - 1.0)))
        best = min(best, float(np.mod(np.angle(-mu[k]), 2 * np.pi)) / w)
    return float(best)


#: Relative windows around a Hamiltonian eigenvalue's frequency in which its crossing is bracketed, tried in
#: turn: on fine grids ||H|| grows with the top frequency and the eigenvalue's error eps ||H|| / |omega| with
#: it, so a low crossing may lie outside the narrowest window.
_CROSSING_WINDOWS = (1e-6, 1e-4, 1e-3, 1e-2)


def _hamiltonian_delay_margin(resp, A_o, B, C) -> float:
    """The least arg(-L) / omega over the frequencies where |L(i omega)| = 1 of a one-signal loop."""
    H = np.block([[A_o, B @ B.T], [-C.T @ C, -A_o.T]])
    lam = np.linalg.eigvals(H)
    scale = float(np.max(np.abs(lam))) if lam.size else 1.0
    # Imaginary eigenvalues come back with real parts of order eps ||H||; a pair of close crossings (a near
    # tangency) splits off the axis by up to sqrt(eps): keep those too, each is checked on |L| below.
    cand = lam[(lam.imag > 0) & (np.abs(lam.real) <= 1e-7 * scale + 1e-9 * np.abs(lam))]
    best = np.inf
    for z in cand:
        w = float(z.imag)
        for window in _CROSSING_WINDOWS:
            lo, hi = w * (1 - window), w * (1 + window)
            f_lo, f_hi = abs(complex(resp.matrix(lo)[0, 0])) - 1.0, abs(complex(resp.matrix(hi)[0, 0])) - 1.0
            if f_lo * f_hi < 0:
                break
        if f_lo * f_hi < 0:
            while hi - lo > OMEGA_RTOL * hi:
                mid = 0.5 * (lo + hi)
                f_mid = abs(complex(resp.matrix(mid)[0, 0])) - 1.0
                lo, hi, f_lo = (lo, mid, f_lo) if f_lo * f_mid <= 0 else (mid, hi, f_mid)
            w = 0.5 * (lo + hi)
        mu = complex(resp.matrix(w)[0, 0])
        if abs(abs(mu) - 1.0) > 1e-6:
            continue  # not a crossing: an eigenvalue of H near the axis but |L| is not 1 there
        best = min(best, float(np.mod(np.angle(-mu), 2 * np.pi)) / w)
    return float(best)


def _chebyshev(M: int, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points theta_0 = 0 .. theta_M = length and their differentiation matrix (Trefethen)."""
    x = np.cos(np.pi * np.arange(M + 1) / M)  # 1 .. -1
    c = np.ones(M + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(M + 1)
    X = np.tile(x, (M + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(M + 1))
    D -= np.diag(D.sum(axis=1))
    theta = (1.0 - x) * length / 2.0  # x = 1 -> 0, x = -1 -> length
    return theta, D * (-2.0 / length)


def delay_generator(A_o: np.ndarray, B: np.ndarray, C: np.ndarray, tau: float, M: int) -> np.ndarray:
    """The Chebyshev collocation of x' = A_o x - B y(t - tau), y = C x, with the delay line xi(theta) = y(t - theta).

    States: x and xi at theta_1..theta_M (xi at theta_0 = 0 is C x); xi_t = -xi_theta.

    Parameters
    ----------
    A_o, B, C : ndarray
        The loop broken at the delayed channel (n x n, n x m, m x n).
    tau : float
        The delay [s].
    M : int
        Chebyshev order.

    Returns
    -------
    ndarray (n + M m, n + M m)
        The generator of the discretised delay equation.
    """
    n, m = A_o.shape[0], B.shape[1]
    _, D = _chebyshev(M, tau)
    size = n + M * m
    G = np.zeros((size, size))
    G[:n, :n] = A_o
    G[:n, n + (M - 1) * m :] = -B  # the delayed value xi(theta_M = tau)
    G[n:, :n] = -np.kron(D[1:, :1], C)
    G[n:, n:] = -np.kron(D[1:, 1:], np.eye(m))
    return G


def delay_margin_spectral(A_o: np.ndarray, B: np.ndarray, C: np.ndarray, *, M: int = 24,
                          tau_max: float = 1.0, tau_min: float = 1e-9) -> float:
    """The delay margin [s] by the Chebyshev collocation of the delay line (rightmost root, bisection in tau).

    A separate method from :func:`delay_margin`: the rightmost root of :func:`delay_generator` is scanned
    on a log grid of tau from ``tau_min`` to ``tau_max`` and the first crossing refined by bisection
    (relative 1e-10). inf when no delay up to ``tau_max`` destabilises.

    Parameters
    ----------
    A_o, B, C : ndarray
        The loop broken at the delayed channel.
    M : int
        Chebyshev order.
    tau_max, tau_min : float
        The delays scanned [s].

    Returns
    -------
    float
        The delay margin [s].
    """
    def unstable(tau):
        """True when the discretised delay equation has a root in the right half-plane."""
        return np.max(np.linalg.eigvals(delay_generator(A_o, B, C, tau, M)).real) > 0

    if np.max(np.linalg.eigvals(A_o - B @ C).real) >= 0:
        return 0.0
    taus = np.logspace(np.log10(tau_min), np.log10(tau_max), 60)
    prev = tau_min
    for tau in taus:
        if unstable(tau):
            lo, hi = prev, tau
            while hi - lo > 1e-10 * hi:
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
            return float(0.5 * (lo + hi))
        prev = tau
    return float("inf")


@dataclass(frozen=True)
class Margins:
    """The margins of one loop (see the module docstring).

    Parameters
    ----------
    case : str
    intervals : int
    inputs : dict
        {channel: {"gain_margin": [-], "phase_margin_deg": [deg], "disk_margin": [-],
        "delay_margin_s": [s]}} for tau, u_m, u_L, and {"delay_margin_s": [s]} for v;
        inf where the margin is unbounded. ``gain_margin`` is the least gain
        factor above 1 that destabilises (python-control's ``stability_margins``
        with ``returnall``), ``phase_margin_deg`` the phase margin 180 deg + arg L
        in (-180, 180] at the gain crossover where it is least in magnitude
        (negative: the loop is stable only through its encirclements), ``disk_margin`` the balanced disk margin alpha of
        ``control.disk_margins``.
    multiloop_disk_margin : float
        The balanced disk margin of tau, u_m, u_L broken together [-].
    """

    case: str
    intervals: int
    inputs: dict
    multiloop_disk_margin: float

    def as_dict(self) -> dict:
        """The contract's JSON.

        Returns
        -------
        dict
            ``{"inputs": {channel: {...}}, "multiloop_disk_margin": ...}``, inf as None.
        """
        def clean(x):
            """A finite float, else None."""
            return None if x is None or not np.isfinite(x) else float(x)
        return {"inputs": {c: {k: clean(v) for k, v in d.items()} for c, d in self.inputs.items()},
                "multiloop_disk_margin": clean(self.multiloop_disk_margin)}


def margins(case: str, params: Params | None = None, intervals: int = 20, *, points: int = 4000,
            voltage: bool = True, voltage_points: int | None = None) -> Margins:
    """Gain, phase, disk and delay margins of the linearised ``case`` loop on the FD model with N = ``intervals``.

    ``voltage=False`` leaves out the voltage's delay margin (its ``delay_margin_s`` is then None): it is the
    costly one on fine grids (an N x N eigenproblem at every frequency of its scan). ``voltage_points``: the
    log grid of that scan (default ``points``; its crossings lie in narrow bands near the high modes, and a
    coarse grid can step over a pair of them).

    Parameters
    ----------
    case : {"pid", "proposed"}
        The law.
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int
        N of the FD model.
    points : int
        Points of the log grid of the frequency responses.
    voltage : bool
        Compute the voltage's delay margin.
    voltage_points : int, optional
        The voltage scan's log grid (default ``points``).

    Returns
    -------
    Margins
        Every channel's margins and the multiloop disk margin.

    Examples
    --------
    >>> m = margins("proposed", intervals=8, points=400)
    >>> sorted(m.inputs), m.inputs["tau"]["gain_margin"]
    (['tau', 'u_L', 'u_m', 'v'], inf)
    """
    import control as ct

    loop = loop_parts(case, params, intervals)
    inputs: dict[str, dict[str, float | None]] = {}
    for name in POINT_CHANNELS:
        resp = _Response(loop, name)
        omega = _frequency_grid(resp.lam, points)
        L = np.array([resp.eigenvalues(w) for w in omega]).ravel()  # exact (Schur), one signal
        frd = ct.frd(L, omega)
        gms, pms, _, _, wgc, _ = ct.stability_margins(frd, returnall=True)
        # The gain margin upwards (the least factor above 1 that destabilises): the crossings below 1 of these
        # loops lie where |L| is of order 1e9, at the grid's low end, where a rigid-body mode makes the phase
        # graze -180 deg; the disk margin bounds gain changes both ways.
        up = np.asarray(gms, dtype=float)
        up = up[up > 1.0]
        gm = float(np.min(up)) if up.size else float("inf")
        pms = np.atleast_1d(np.asarray(pms, dtype=float))
        pm = float(pms[np.argmin(np.abs(pms))]) if pms.size else float("inf")
        dm, _, _ = ct.disk_margins(loop_system(loop, (name,)), omega)
        inputs[name] = {"gain_margin": float(gm), "phase_margin_deg": float(pm), "disk_margin": float(dm),
                        "delay_margin_s": delay_margin(loop, name, points=points)}
    vp = points if voltage_points is None else int(voltage_points)
    inputs["v"] = {"delay_margin_s": delay_margin(loop, "v", points=vp) if voltage else None}
    omega = _frequency_grid(np.linalg.eigvals(loop.open_at(POINT_CHANNELS)), points)
    mdm, _, _ = ct.disk_margins(loop_system(loop), omega)
    return Margins(case, int(intervals), inputs, float(mdm))
