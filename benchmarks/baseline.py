"""The baseline of the benchmarks: the FD model written the plain way.

The same finite-difference semi-discretisation as :mod:`vfm_analysis.model.fd`
(grid, trapezoidal weights, tip node with M plus its half cell, the
curvature-based stiffness with the mirror ghost at the clamp and w_xx(L) = 0),
but written independently of the package's kernels, from model.md:

* the mass matrix M(q) of the discrete kinetic energy is assembled dense,
  (N+2) x (N+2), at every call, and solved with ``np.linalg.solve``;
* the velocity terms come from the Lagrangian in its generic form,
  h_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) q_t_j q_t_k, with the
  derivatives of M(q) written out (no hand-derived Coriolis terms);
* the stiffness matrix is built from its factors D^T diag(nuc) D;
* the laws are transcribed from model.md sections 4-6 (Case 3's voltage
  as -nu (kp4 w + kd4 w_t - g rho c) - (h_L^2/beta_L) Khat w, its weak form
  with (38); Case 2's as -(b h_L/beta_L) nu v_xx plus the (38) tip term);
* the right-hand side is a Python function, integrated by
  ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-8, atol 1e-10).

It is slow by design: the reference for the speed-up and the answer of the
fast simulator. It imports only the package's parameter sets.

Examples
--------
>>> from vfm_analysis import paper
>>> res = run("proposed", paper(), intervals=6, t_end=0.01)
>>> res.status, res.t.size
('success', 11)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["BaselineModel", "BaselineResult", "run", "RTOL", "ATOL"]

RTOL = 1e-8
ATOL = 1e-10
CASES = ("open", "pid", "proposed")


class FunnelBreach(RuntimeError):
    """The proposed law is undefined: some |e_i| reached lambda_i."""


class BaselineModel:
    """The FD model of the link on ``intervals`` cells; state as the package's.

    State y = (theta, r, w_1..w_N, theta_t, r_t, w_t_1..w_t_N, z1, z2, z3),
    z the integral states of Case 2 (int e1, int e2, int e3).
    """

    def __init__(self, case: str, params, intervals: int):
        if case not in CASES:
            raise ValueError(f"case must be one of {', '.join(CASES)}, got {case!r}")
        self.case = case
        self.p = params
        pl = params.plant
        n = self.n = int(intervals)
        self.dx = dx = pl.L / n
        self.x = dx * np.arange(1, n + 1)  # free nodes x_1..x_N
        self.nu = np.full(n, dx)
        self.nu[-1] = dx / 2
        self.mu = pl.rho * self.nu
        self.mu[-1] += pl.M
        self.m_tot = pl.m + pl.M + pl.rho * pl.L  # cart + clamp half cell + link + payload
        self.S1 = float(self.mu @ self.x)
        self.K = self._stiffness(n, dx)
        self.w0 = self.initial_state()[2 : 2 + n].copy()

    @staticmethod
    def _stiffness(n: int, dx: float) -> np.ndarray:
        # kappa_0 = 2 w_1 / dx^2 (w_0 = 0, ghost w_-1 = w_1); kappa_i = (w_{i+1} - 2 w_i + w_{i-1}) / dx^2;
        # kappa_N = 0 (free end). Energy 1/2 sum nuc kappa^2, nuc = dx/2 at both ends.
        D = np.zeros((n + 1, n))
        D[0, 0] = 2.0
        for i in range(1, n):
            D[i, i - 1] = -2.0  # w_i
            D[i, i] = 1.0  # w_{i+1}
            if i >= 2:
                D[i, i - 2] = 1.0  # w_{i-1}
        D /= dx * dx
        nuc = np.full(n + 1, dx)
        nuc[0] = nuc[-1] = dx / 2
        return D.T @ (nuc[:, None] * D)

    def initial_state(self) -> np.ndarray:
        """The paper's initial state (params.initial), w in the static tip-load shape."""
        init = self.p.initial
        n, L = self.n, self.p.plant.L
        y = np.zeros(2 * n + 7)
        y[0], y[1] = init.theta, init.r
        y[2 : 2 + n] = init.w_L * (3 * L * self.x**2 - self.x**3) / (2 * L**3)
        y[2 + n], y[3 + n] = init.theta_t, init.r_t
        return y

    # -- the Lagrangian pieces ------------------------------------------------

    def mass(self, theta: float, w: np.ndarray) -> np.ndarray:
        """M(q) of T = 1/2 q_t^T M q_t, q = (theta, r, w)."""
        n, mu, x = self.n, self.mu, self.x
        s, c = np.sin(theta), np.cos(theta)
        M = np.zeros((n + 2, n + 2))
        M[0, 0] = self.p.plant.I_h + mu @ (x**2 + w**2)
        M[0, 1] = M[1, 0] = -mu @ (s * x + c * w)
        M[1, 1] = self.m_tot
        M[0, 2:] = M[2:, 0] = mu * x
        M[1, 2:] = M[2:, 1] = -s * mu
        M[2:, 2:] = np.diag(mu)
        return M

    def mass_derivatives(self, theta: float, w: np.ndarray) -> np.ndarray:
        """dM/dq_k for every k, shape (N+2, N+2, N+2) (last index k)."""
        n, mu, x = self.n, self.mu, self.x
        s, c = np.sin(theta), np.cos(theta)
        dM = np.zeros((n + 2, n + 2, n + 2))
        # d/dtheta
        dM[0, 1, 0] = dM[1, 0, 0] = -mu @ (c * x - s * w)
        dM[1, 2:, 0] = dM[2:, 1, 0] = -c * mu
        # d/dw_j
        for j in range(n):
            dM[0, 0, 2 + j] = 2.0 * mu[j] * w[j]
            dM[0, 1, 2 + j] = dM[1, 0, 2 + j] = -c * mu[j]
        return dM

    def potential_gradient(self, theta: float, w: np.ndarray) -> np.ndarray:
        """dV/dq of V = EI_eff/2 w^T K w + g sum mu (x sin(theta) + w cos(theta))."""
        pl = self.p.plant
        s, c = np.sin(theta), np.cos(theta)
        grad = np.zeros(self.n + 2)
        grad[0] = pl.g * self.mu @ (self.x * c - w * s)
        grad[2:] = pl.EI_eff * (self.K @ w) + pl.g * self.mu * c
        return grad

    # -- the laws (model.md sections 4-6) -------------------------------------

    def bounds(self, t: float) -> np.ndarray:
        return np.array([(l0 - li) * np.exp(-rate * t) + li for l0, li, rate in self.p.performance.bounds()])

    def inputs(self, t: float, y: np.ndarray):
        """(tau, u_m, u_L, generalised piezo forces on w) of the case at (t, y)."""
        p, pl, n = self.p, self.p.plant, self.n
        theta, r, w = y[0], y[1], y[2 : 2 + n]
        theta_t, r_t, w_t = y[2 + n], y[3 + n], y[4 + n : 4 + 2 * n]
        z = y[4 + 2 * n :]
        s, c = np.sin(theta), np.cos(theta)
        e = np.array([theta - p.setpoint.theta_d, r - p.setpoint.r_d, w[-1]])
        e_t = np.array([theta_t, r_t, w_t[-1]])
        integral_w = self.nu @ w
        gravity_torque = (pl.g * pl.rho * pl.L**2 / 2 * c + pl.M * pl.g * pl.L * c - pl.M * pl.g * w[-1] * s
                          - pl.rho * pl.g * s * integral_w)
        # w_xxx(L) of the scheme: (kappa_N - kappa_{N-1}) / dx with kappa_N = 0.
        shear = -(w[-1] - 2 * w[-2] + w[-3]) / self.dx**3
        piezo = np.zeros(n)
        if self.case == "open":
            return 0.0, 0.0, 0.0, piezo
        if self.case == "pid":
            k = p.pid
            tau = -k.k1 * e[0] - k.k2 * e_t[0] - k.k3 * z[0] + gravity_torque
            u_m = -k.k4 * e[1] - k.k5 * e_t[1] - k.k6 * z[1]
            u_L = -k.k7 * e[2] - k.k8 * e_t[2] - k.k9 * z[2] + pl.M * pl.g * c
            sign = 1.0 if p.choices.pid_gravity_sign == "compensating" else -1.0
            v_xx = k.k10 * w + k.k11 * w_t + k.k12 * (w - self.w0) - sign * pl.g * pl.rho * pl.c1 * c
            piezo = -(pl.b * pl.h_L / pl.beta_L) * self.nu * v_xx
            if p.choices.pid_boundary_voltage == "law38":
                piezo[-1] += (pl.h_L**2 / pl.beta_L) * shear
            return tau, u_m, u_L, piezo
        lam = self.bounds(t)
        if np.any(np.abs(e) >= lam):
            raise FunnelBreach(f"|e| >= lambda at t = {t}")
        eps = 0.5 * np.log((lam + e) / (lam - e))
        Pi = 1.5 * e**2 * eps - 1.5 * lam * e - 0.5 * lam**2 * eps
        g = p.proposed
        tau = -g.kp1 * e[0] - g.kd1 * e_t[0] + gravity_torque + Pi[0]
        u_m = -g.kp2 * e[1] - g.kd2 * e_t[1] + Pi[1]
        u_L = -g.kp3 * e[2] - g.kd3 * e_t[2] + pl.M * pl.g * c + Pi[2]
        piezo = (-self.nu * (g.kp4 * w + g.kd4 * w_t - pl.g * pl.rho * c)
                 - (pl.h_L**2 / pl.beta_L) * (self.K @ w))
        return tau, u_m, u_L, piezo

    # -- the right-hand side ----------------------------------------------------

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """dy/dt by a dense solve of M(q) q_tt = Q - dV/dq - h(q, q_t)."""
        n, p = self.n, self.p
        q_t = y[2 + n : 4 + 2 * n]
        theta, w = y[0], y[2 : 2 + n]
        tau, u_m, u_L, piezo = self.inputs(t, y)
        Q = np.zeros(n + 2)
        Q[0], Q[1] = tau, u_m
        Q[2:] = piezo
        Q[-1] += u_L
        dM = self.mass_derivatives(theta, w)
        # h_i = sum_jk dM_ij/dq_k q_t_j q_t_k - 1/2 sum_jk dM_jk/dq_i q_t_j q_t_k
        h = np.einsum("ijk,j,k->i", dM, q_t, q_t) - 0.5 * np.einsum("jki,j,k->i", dM, q_t, q_t)
        q_tt = np.linalg.solve(self.mass(theta, w), Q - self.potential_gradient(theta, w) - h)
        dy = np.empty_like(y)
        dy[: n + 2] = q_t
        dy[n + 2 : 2 * n + 4] = q_tt
        dy[2 * n + 4 :] = (y[0] - p.setpoint.theta_d, y[1] - p.setpoint.r_d, y[1 + n])
        return dy


@dataclass(frozen=True)
class BaselineResult:
    """Samples of the baseline run (SI units).

    Attributes
    ----------
    status : str
        ``success``, or solve_ivp's message when it failed.
    t, theta, r, w_L : ndarray (S,)
        Sample times [s], joint angle [rad], cart position [m], tip deflection [m].
    y : ndarray (S, 2N+7)
        The full state at the samples.
    wall_s : float
        Wall-clock time of the integration [s].
    nfev, njev : int
        Right-hand-side and Jacobian evaluations.
    """

    status: str
    t: np.ndarray
    theta: np.ndarray
    r: np.ndarray
    w_L: np.ndarray
    y: np.ndarray
    wall_s: float
    nfev: int
    njev: int


def run(case: str, params, *, intervals: int = 10, t_end: float = 4.0, sample_rate: float = 1000.0,
        rtol: float = RTOL, atol: float = ATOL) -> BaselineResult:
    """Integrate the baseline model with Radau; samples at ``sample_rate`` [Hz] from 0 to ``t_end`` [s]."""
    if not (isinstance(intervals, int) and intervals >= 4):
        raise ValueError(f"intervals must be an integer of at least 4, got {intervals!r}")
    if not t_end > 0:
        raise ValueError(f"t_end must be positive, got {t_end!r}")
    model = BaselineModel(case, params, intervals)
    n_samples = int(round(t_end * sample_rate)) + 1
    t_eval = np.linspace(0.0, t_end, n_samples)
    start = time.perf_counter()
    sol = solve_ivp(model.rhs, (0.0, t_end), model.initial_state(), method="Radau", t_eval=t_eval,
                    rtol=rtol, atol=atol)
    wall = time.perf_counter() - start
    n = model.n
    y = sol.y.T
    return BaselineResult(status="success" if sol.success else str(sol.message), t=sol.t, theta=y[:, 0],
                          r=y[:, 1], w_L=y[:, 1 + n], y=y, wall_s=wall, nfev=int(sol.nfev),
                          njev=int(sol.njev))
