"""The paper's three laws as controller objects: open loop, PID (62)-(65), proposed (23)-(26).

Each is a :class:`~vfm_analysis.controllers.base.Controller` with a kernel
code: the simulator runs it in the compiled fused kernel, fed by the packed
constants of :class:`~vfm_analysis.controllers.layout.KernelConstants`. The
same law is also available unfused (:class:`Unfused`, whose ``output`` is
:func:`~vfm_analysis.controllers.laws.law_inputs`), so it can run on the
generic path as a check of that path. Each law also
gives the voltage it applies (:meth:`PaperLaw.voltage`) and its
linearisation about the set point (:meth:`PaperLaw.linearisation`).

Examples
--------
>>> law("proposed").kernel_code, law("pid").states
(2, ('z1', 'z2', 'z3'))
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.integrate import cumulative_trapezoid

from vfm_analysis.controllers import laws
from vfm_analysis.controllers.base import (
    ACTUATORS,
    EXTRA_ACTUATORS,
    EXTRA_MEASUREMENTS,
    MEASUREMENTS,
    Controller,
    Linearisation,
)
from vfm_analysis.controllers.layout import KernelConstants
from vfm_analysis.model import fd

__all__ = ["EQUILIBRIUM_VALUES", "PAPER_LAWS", "PID", "OpenLoop", "PaperLaw", "Proposed", "Unfused", "about", "at_rest",
           "double_integral", "law", "set_point_breakers"]


def double_integral(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """int_0^x int_0^chi f dsigma dchi by the trapezoidal rule, along the last axis."""
    if np.size(x) <= fd.DENSE_BELOW:
        # The rule is linear: apply it twice to the identity once, then one matrix product for all samples.
        once = cumulative_trapezoid(np.eye(np.size(x)), x, axis=0, initial=0.0)
        return np.asarray(f) @ (once @ once).T
    # Fine grids: the same rule applied twice along each sample, O(S N) instead of O(S N^2 + N^3).
    f = np.asarray(f, dtype=float)
    rows = np.ascontiguousarray(f.reshape(-1, f.shape[-1]))
    return _double_trapezoid(rows, np.asarray(x, dtype=float)).reshape(f.shape)


@numba.njit(cache=True)
def _double_trapezoid(f, x):
    """Both cumulative trapezoidal integrals of each row of f in one pass."""
    out = np.zeros(f.shape)
    for i in range(f.shape[0]):
        once = 0.0
        twice = 0.0
        for j in range(1, f.shape[1]):
            half = 0.5 * (x[j] - x[j - 1])
            new = once + half * (f[i, j] + f[i, j - 1])
            twice += half * (once + new)
            once = new
            out[i, j] = twice
    return out


class PaperLaw(Controller):
    """One of the paper's laws; ``kernel_code`` selects it in the compiled kernel."""

    kernel_code: int = -1
    measurements = MEASUREMENTS + EXTRA_MEASUREMENTS
    actuators = ACTUATORS + EXTRA_ACTUATORS

    def constants(self, params, grid) -> KernelConstants:
        """The packed constants of a run (all laws share one layout)."""
        return KernelConstants.from_params(params, grid)

    def output(self, t, x, measured):
        """Raise a ValueError: the law runs in the compiled kernel (:class:`Unfused` runs it on the generic path)."""
        raise ValueError(f"{self.name} runs in the compiled kernel; for the generic path use Unfused({self.name!r})")

    def _gravity_voltage(self, params, grid, theta):
        law = _nominal(params)
        c = np.cos(np.asarray(theta))[:, None]
        return law.g * law.rho * _c1(params) * grid.x[None, :] ** 2 * c / 2.0

    def _blocks(self, params, ops):
        nq = ops.size + 2
        z = np.zeros((nq, nq))
        return z, z.copy(), np.zeros((nq, 0)), np.zeros((0, nq)), np.zeros((nq, 2))


class OpenLoop(PaperLaw):
    """Case 1: no control (EI_eff, no voltage)."""

    name = "open"
    kernel_code = 0

    def linearisation(self, params, ops):
        """No feedback: all the law's matrices are zero (no integral states)."""
        return Linearisation(*self._blocks(params, ops))


class PID(PaperLaw):
    """Case 2: PID (62)-(64) with gravity compensation and the distributed voltage (65).

    Its states are the integrals z = (int e1, int e2, int e3) of the errors
    e1 = theta - theta_d, e2 = r - r_d, e3 = w_L.
    """

    name = "pid"
    kernel_code = 1
    states = ("z1", "z2", "z3")

    def voltage(self, params, grid, theta, w, w_t):
        """(65): k10 II[w] + k11 II[w_t] + k12 II[w - w(x,0)] -/+ g rho c1 x^2 cos(theta)/2 [V]."""
        w = np.asarray(w)
        k = params.pid
        x = grid.x
        sign = 1.0 if params.choices.pid_gravity_sign == "compensating" else -1.0
        return (k.k10 * double_integral(w, x) + k.k11 * double_integral(w_t, x)
                + k.k12 * double_integral(w - w[:1], x) - sign * self._gravity_voltage(params, grid, theta))

    def linearisation(self, params, ops, at=None):
        """v_xx = k10 w + k11 w_t + k12 (w - w0) (without c1) and, with (38), the tip force (h_L^2/beta_L) w_xxx(L).

        ``at``: the equilibrium (q, z) to linearise about (:func:`about`), the set point by default.
        """
        if at is not None:
            return about(self.name, params, ops, at)
        K, D, _, _, F = self._blocks(params, ops)
        k = params.pid
        pl = params.plant
        ratio = _linearisable(params)
        pg = pl.piezo_gain
        link = slice(2, ops.size + 2)
        tip = ops.tip
        K[0, 0], D[0, 0] = k.k1, k.k2
        K[1, 1], D[1, 1] = k.k4, k.k5
        K[link, link] = pg * (k.k10 + k.k12) * ops.overlap + k.k7 * np.outer(tip, tip)
        if params.choices.pid_boundary_voltage == "law38":
            K[link, link] -= ratio * (pl.h_L**2 / pl.beta_L) * np.outer(tip, ops.tip_shear)
        D[link, link] = pg * k.k11 * ops.overlap + k.k8 * np.outer(tip, tip)
        Kz = np.zeros((ops.size + 2, 3))
        Kz[0, 0], Kz[1, 1], Kz[link, 2] = k.k3, k.k6, k.k9 * tip
        Ez = np.zeros((3, ops.size + 2))
        Ez[0, 0], Ez[1, 1], Ez[2, link] = 1.0, 1.0, tip
        F[0, 0], F[1, 1] = k.k1, k.k4
        return Linearisation(K, D, Kz, Ez, F)


class Proposed(PaperLaw):
    """Case 3: the prescribed-performance law (23)-(25), the voltage (26) and the boundary voltage (38)."""

    name = "proposed"
    kernel_code = 2

    def voltage(self, params, grid, theta, w, w_t):
        """(26): kp4 c1 II[w] + kd4 c1 II[w_t] - g rho c1 x^2 cos(theta)/2 + c2 w_xx [V]."""
        w = np.asarray(w)
        g = params.proposed
        x = grid.x
        c1, c2 = _c1(params), _nominal(params).h_L / params.plant.b
        return (g.kp4 * c1 * double_integral(w, x) + g.kd4 * c1 * double_integral(w_t, x)
                - self._gravity_voltage(params, grid, theta) + c2 * fd.curvatures(np.atleast_2d(w[:, 1:]), grid.dx))

    def linearisation(self, params, ops, lambdas=None, at=None):
        """Pi(e, lambda) ~ -2 lambda e adds 2 lambda_i to each error's gain (lambda_i_inf by default).

        ``at``: the equilibrium (q, z) to linearise about (:func:`about`), the set point by default.
        """
        if at is not None:
            return about(self.name, params, ops, at, lambdas)
        K, D, Kz, Ez, F = self._blocks(params, ops)
        g = params.proposed
        pl = params.plant
        perf = params.performance
        lam = (perf.lambda1_inf, perf.lambda2_inf, perf.lambda3_inf) if lambdas is None else lambdas
        k1, k2, k3 = g.kp1 + 2 * lam[0], g.kp2 + 2 * lam[1], g.kp3 + 2 * lam[2]
        link = slice(2, ops.size + 2)
        tip = ops.tip
        K[0, 0], D[0, 0] = k1, g.kd1
        K[1, 1], D[1, 1] = k2, g.kd2
        # (26) with (38) restores EI (adds h_L^2/beta_L to the plant's EI_eff) and adds kp4, kd4.
        K[link, link] = (pl.EI - pl.EI_eff) * ops.bending + g.kp4 * ops.overlap + k3 * np.outer(tip, tip)
        # (38) with c2_tip_ratio r: the tip force r c2 (b h_L/beta_L) w_xxx(L), of which c2 w_xx gives 1.
        ratio = _linearisable(params)
        if ratio != 1.0:
            K[link, link] -= (ratio - 1.0) * (pl.h_L**2 / pl.beta_L) * np.outer(tip, ops.tip_shear)
        D[link, link] = g.kd4 * ops.overlap + g.kd3 * np.outer(tip, tip)
        F[0, 0], F[1, 1] = k1, k2
        return Linearisation(K, D, Kz, Ez, F)


def _nominal(params):
    """The law's own plant values ([controller], the plant's where not given)."""
    return params.controller.resolved(params.plant)


def _c1(params) -> float:
    """c1 = beta_L / (h_L b) of the law (the plant's exactly when [controller] does not change it)."""
    law = _nominal(params)
    return params.plant.c1 if (law.h_L, law.beta_L) == (params.plant.h_L, params.plant.beta_L) \
        else law.beta_L / (law.h_L * params.plant.b)


def _linearisable(params) -> float:
    """The law's c2_tip_ratio; a ValueError when [controller] changes what keeps w = 0 an equilibrium.

    The set point is an equilibrium only when the law's feed-forward cancels gravity (its rho, M, g) and
    its voltage gains are the plant's (h_L, beta_L); otherwise linearise about the loop's equilibrium
    (``at`` of the laws' ``linearisation``, :func:`vfm_analysis.linear.equilibrium.equilibrium`).
    """
    changed = set_point_breakers(params)
    if changed:
        law = _nominal(params)
        raise ValueError(f"with controller.{changed[0]} = {getattr(law, changed[0])!r} (plant "
                         f"{getattr(params.plant, changed[0])!r}) the set point is no equilibrium: linearise "
                         f"about the loop's equilibrium (at=, linear.equilibrium); "
                         f"controller.c2_tip_ratio alone may differ")
    return _nominal(params).c2_tip_ratio


#: The law's values that move the closed loop's equilibrium off the set point when they are not the plant's.
EQUILIBRIUM_VALUES = ("rho", "M", "g", "h_L", "beta_L")


def set_point_breakers(params, law=None) -> list:
    """The names of :data:`EQUILIBRIUM_VALUES` in which the law (``params.controller``) differs from the plant.

    Parameters
    ----------
    params : Params
        The plant and the law's values.
    law : ControllerModel, optional
        The law's resolved values to compare instead of ``params.controller``'s.

    Returns
    -------
    list of str
        Empty when the set point is the loop's equilibrium.
    """
    law = _nominal(params) if law is None else law
    return [k for k in EQUILIBRIUM_VALUES if getattr(law, k) != getattr(params.plant, k)]


def _pi_slope(e: float, lam: float) -> float:
    """dPi/de of the prescribed-performance term at e (|e| < lambda): -2 lambda at e = 0."""
    eps = float(np.arctanh(e / lam))
    return 3.0 * e * eps + (1.5 * e * e - 0.5 * lam * lam) * lam / (lam * lam - e * e) - 1.5 * lam


def at_rest(case: str, params, ops, q, z=None, lambdas=None, law=None) -> tuple:
    """The law's generalised forces at rest in the state (q, z), and their derivatives.

    The paper's law with its own values (:func:`_nominal`, or ``law``) in the link coordinates of ``ops``
    (a :class:`~vfm_analysis.linear.models.LinkOperators`): the joint torque (its gravity feed-forward
    included), the cart force, and on the link the voltage's load (26)/(65), the boundary voltage (38) and
    the tip force u_L, all with every rate zero; Pi(e_i, lambda_i) with ``lambdas`` (lambda_i_inf by default).

    Parameters
    ----------
    case : {"pid", "proposed"}
        The law.
    params : Params
        Plant, gains, set point, performance bounds and the law's values.
    ops : LinkOperators
        The link's operators (FD or modal).
    q : ndarray (nq,)
        theta [rad], r [m] and the link coordinates [m].
    z : ndarray (3,), optional
        PID only: the integral states [rad s, m s, m s] (0 by default).
    lambdas : sequence of 3 floats, optional
        Proposed only: the bounds lambda_i of the Pi terms [rad, m, m].
    law : ControllerModel, optional
        The law's resolved values in place of ``params.controller``'s.

    Returns
    -------
    force : ndarray (nq,)
        The law's generalised forces [N m, N, N].
    stiffness : ndarray (nq, nq)
        -d force / dq.
    integral_force : ndarray (nq, nz)
        -d force / dz (nz = 3 for PID, 0 for the proposed law).
    damping : ndarray (nq, nq)
        -d force / dq_t (the law's rate gains).
    setpoint_force : ndarray (nq, 2)
        d force / d(theta_d, r_d).

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> from vfm_analysis.linear.models import fd_operators
    >>> p = paper()
    >>> q = np.r_[p.setpoint.theta_d, p.setpoint.r_d, np.zeros(6)]
    >>> f, K, _, _, _ = at_rest("proposed", p, fd_operators(p.plant, 6), q)
    >>> bool(np.isclose(f[0], p.plant.g * (p.plant.rho * 0.6**2 / 2 + p.plant.M * 0.6) * np.cos(0.2)))
    True
    """
    law = _nominal(params) if law is None else law
    pl = params.plant
    nq = ops.size + 2
    link = slice(2, nq)
    q = np.asarray(q, dtype=float)
    theta, c = q[0], q[link]
    s, co = np.sin(theta), np.cos(theta)
    tip = ops.tip
    e1, e2, e3 = theta - params.setpoint.theta_d, q[1] - params.setpoint.r_d, float(tip @ c)
    ones = (ops.mass_sum - pl.M * tip) / pl.rho  # int phi dx of each coordinate
    S1 = law.rho * (ops.first_moment - pl.M * pl.L) / pl.rho + law.M * pl.L  # the law's rho int x + M L
    weight = law.M * tip + law.rho * ones  # d(M wL + rho int w)/dc with the law's values
    G, J, D, F = np.zeros(nq), np.zeros((nq, nq)), np.zeros((nq, nq)), np.zeros((nq, 2))
    G[0] = law.g * (S1 * co - s * (weight @ c))
    J[0, 0] = -law.g * (S1 * s + co * (weight @ c))
    J[0, link] = -law.g * s * weight
    tt = np.outer(tip, tip)
    parts = (params, ops, law, (e1, e2, e3), (s, co), c, ones, G, J, D, F, tt)
    if case == "proposed":
        return _proposed_at_rest(*parts, lambdas)
    return _pid_at_rest(*parts, z)


def _proposed_at_rest(params, ops, law, errors, trig, c, ones, G, J, D, F, tt, lambdas):
    """:func:`at_rest` of the proposed law (G, J, D, F hold the feed-forward's torque already)."""
    pl, g, perf = params.plant, params.proposed, params.performance
    e1, e2, e3 = errors
    s, co = trig
    nq = ops.size + 2
    link, tip = slice(2, nq), ops.tip
    pg = pl.piezo_gain
    c1, c2 = law.beta_L / (law.h_L * pl.b), law.h_L / pl.b
    lam = (perf.lambda1_inf, perf.lambda2_inf, perf.lambda3_inf) if lambdas is None else tuple(lambdas)
    if abs(e1) >= lam[0] or abs(e2) >= lam[1] or abs(e3) >= lam[2]:
        return np.full(nq, np.nan), np.full((nq, nq), np.nan), np.zeros((nq, 0)), D, F
    ratio = pg * c1  # the load per unit kp4 w + kd4 w_t - g rho c
    G[0] += -g.kp1 * e1 + laws.pi_term(e1, lam[0])
    J[0, 0] += -g.kp1 + _pi_slope(e1, lam[0])
    G[1] = -g.kp2 * e2 + laws.pi_term(e2, lam[1])
    J[1, 1] = -g.kp2 + _pi_slope(e2, lam[1])
    u_L = -g.kp3 * e3 + laws.pi_term(e3, lam[2]) + law.M * law.g * co
    Kc = pg * c2 * ops.bending + ratio * g.kp4 * ops.overlap \
        - (law.c2_tip_ratio - 1.0) * pg * c2 * np.outer(tip, ops.tip_shear)
    G[link] = -Kc @ c + ratio * law.g * law.rho * co * ones + tip * u_L
    J[link, link] = -Kc + (-g.kp3 + _pi_slope(e3, lam[2])) * tt
    J[link, 0] = -s * (ratio * law.g * law.rho * ones + law.M * law.g * tip)
    D[0, 0], D[1, 1] = g.kd1, g.kd2
    D[link, link] = ratio * g.kd4 * ops.overlap + g.kd3 * tt
    F[0, 0], F[1, 1] = g.kp1 - _pi_slope(e1, lam[0]), g.kp2 - _pi_slope(e2, lam[1])
    return G, -J, np.zeros((nq, 0)), D, F


def _pid_at_rest(params, ops, law, errors, trig, c, ones, G, J, D, F, tt, z):
    """:func:`at_rest` of the PID law (G, J, D, F hold the feed-forward's torque already)."""
    pl, k = params.plant, params.pid
    e1, e2, e3 = errors
    s, co = trig
    nq = ops.size + 2
    link, tip = slice(2, nq), ops.tip
    pg = pl.piezo_gain
    c1, c2 = law.beta_L / (law.h_L * pl.b), law.h_L / pl.b
    z = np.zeros(3) if z is None else np.asarray(z, dtype=float)
    sign = 1.0 if params.choices.pid_gravity_sign == "compensating" else -1.0
    soft = pg * law.c2_tip_ratio * c2 if params.choices.pid_boundary_voltage == "law38" else 0.0
    Jz = np.zeros((nq, 3))
    G[0] += -k.k1 * e1 - k.k3 * z[0]
    J[0, 0] += -k.k1
    G[1] = -k.k4 * e2 - k.k6 * z[1]
    J[1, 1] = -k.k4
    u_L = -k.k7 * e3 - k.k9 * z[2] + law.M * law.g * co
    Kc = pg * (k.k10 + k.k12) * ops.overlap - soft * np.outer(tip, ops.tip_shear)
    load = pg * sign * law.g * law.rho * c1 * ones  # the voltage's gravity term, per unit cos(theta)
    G[link] = -Kc @ c + co * load + tip * u_L
    J[link, link] = -Kc - k.k7 * tt
    J[link, 0] = -s * (load + law.M * law.g * tip)
    Jz[0, 0], Jz[1, 1], Jz[link, 2] = -k.k3, -k.k6, -k.k9 * tip
    D[0, 0], D[1, 1] = k.k2, k.k5
    D[link, link] = pg * k.k11 * ops.overlap + k.k8 * tt
    F[0, 0], F[1, 1] = k.k1, k.k4
    return G, -J, -Jz, D, F


def about(case: str, params, ops, at, lambdas=None) -> Linearisation:
    """The law linearised about the equilibrium ``at`` = (q, z) (see :func:`at_rest`).

    Parameters
    ----------
    case : {"pid", "proposed"}
        The law.
    params : Params
        Plant, gains, set point and the law's values.
    ops : LinkOperators
        The link's operators.
    at : tuple (q, z)
        The equilibrium: coordinates q (nq,) and the PID's integral states z (3,) (ignored by the proposed law).
    lambdas : sequence of 3 floats, optional
        Proposed only: the lambda_i of the Pi terms (lambda_i_inf by default).

    Returns
    -------
    Linearisation
        The law's stiffness (its feed-forward's dependence on theta and w and the slopes of Pi at the
        equilibrium's errors included), damping, integral terms and set-point forces.
    """
    q, z = at
    _, K, Kz, D, F = at_rest(case, params, ops, q, z, lambdas)
    nq = ops.size + 2
    if case == "pid":
        Ez = np.zeros((3, nq))
        Ez[0, 0], Ez[1, 1], Ez[2, 2:] = 1.0, 1.0, ops.tip
        return Linearisation(K, D, Kz, Ez, F)
    return Linearisation(K, D, Kz, np.zeros((0, nq)), F)


#: The paper's laws by case name.
PAPER_LAWS = {"open": OpenLoop(), "pid": PID(), "proposed": Proposed()}


def law(case: str) -> PaperLaw:
    """The paper's law of ``case`` (``open``, ``pid`` or ``proposed``)."""
    if case not in PAPER_LAWS:
        raise ValueError(f"unknown case {case!r}; allowed: {', '.join(PAPER_LAWS)}")
    return PAPER_LAWS[case]


class Unfused(Controller):
    """A paper law on the simulator's generic path, unfused (a check of that path against the kernel)."""

    def __init__(self, case: str):
        self.law = law(case)
        self.name = self.law.name
        self.measurements = self.law.measurements
        self.actuators = self.law.actuators
        self.states = self.law.states

    def prepare(self, params, grid):
        """The law bound to one run on ``grid`` with ``params``, the controller the simulator calls."""
        return _Unfused(self.law, params, grid)

    def output(self, t, x, measured):
        """Raise a ValueError: call :meth:`prepare` first, the law needs the grid."""
        raise ValueError(f"{self.name}: call prepare(params, grid) first (the law needs the grid)")


class _Unfused(Controller):
    """A paper law bound to one run, evaluated by :func:`laws.law_inputs` (the generic path's form).

    The plant of the generic path already has the stiffness -EI_eff Khat w and
    the tip force u_L; the law's nodal forces are returned net of both as ``f_w``.
    """

    def __init__(self, law_, params, grid):
        self.law = law_
        self.name = law_.name
        self.measurements = law_.measurements
        self.actuators = law_.actuators
        self.states = law_.states
        self.k = law_.constants(params, grid).pack()
        self.grid = grid
        self.EI_eff = params.plant.EI_eff
        self.w0 = params.initial.w_L * fd.static_tip_shape(grid.nodes, grid.length)
        self.thd, self.rd = params.setpoint.theta_d, params.setpoint.r_d
        n = grid.intervals
        self._kappa, self._khat, self._f = np.zeros(n + 1), np.zeros(n), np.zeros(n)

    def output(self, t, x, m):
        z = x if len(self.states) else np.zeros(3)
        w, w_t = np.ascontiguousarray(m["w"]), np.ascontiguousarray(m["w_t"])
        tau, u_m, u_L, breach = laws.law_inputs(self.law.kernel_code, t, m["theta"], m["r"], w, m["theta_t"],
                                                m["r_t"], w_t, z, self.w0, self.k, self.grid.weights,
                                                self._kappa, self._f)
        if breach:
            nan = float("nan")
            return {"tau": nan, "u_m": nan, "u_L": nan}
        fd.apply_stiffness(w, self.grid.dx, self._kappa, self._khat)
        f_w = self._f + self.EI_eff * self._khat
        f_w[-1] -= u_L
        return {"tau": tau, "u_m": u_m, "u_L": u_L, "f_w": f_w}

    def dynamics(self, t, x, m):
        if not self.states:
            return np.zeros(0)
        return np.array([m["theta"] - self.thd, m["r"] - self.rd, m["w_L"]])

    def voltage(self, params, grid, theta, w, w_t):
        return self.law.voltage(params, grid, theta, w, w_t)
