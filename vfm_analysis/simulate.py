"""Time stepping of the finite-difference model under the paper's control cases.

The semi-discrete system M(q) q_tt = F(q, q_t, u) (see :mod:`vfm_analysis.fd`)
is integrated by the classical fourth-order Runge-Kutta method with a fixed
step. The accelerations of theta, r and w are solved together at every
stage. The state is (theta, r, w_1..w_N, theta_t, r_t, w_t_1..w_t_N, z1, z2,
z3), z being the integral states of Case 2.

Stability: the fastest discrete mode of the link, omega_max, is bounded by
the 5-point stencil, omega_max <= 4 sqrt(EI/rho) / dx^2 (model.md section
10); RK4 is stable on the imaginary axis for omega dt <= 2 sqrt(2). The step
bound is therefore ``dt_max = 2 sqrt(2) / omega_max`` with omega_max computed
from the grid's own stiffness and mass (largest generalised eigenvalue) and
the stiffer of EI and EI_eff, since Case 3 restores EI.

Cost: one step is O(N). The compiled core (``_march``) fuses the control law
and the 2 x 2 Schur solve of :func:`fd.accelerations` into one pass over the
nodes per stage, evaluates the performance bounds once per stage time and
takes a sample's inputs from the next step's first stage. It is cached on
disk by numba; ``benchmarks/run.py`` (``vfm bench``) measures it.

Examples
--------
>>> from vfm_analysis import simulate, paper
>>> res = simulate("proposed", paper(), t_end=0.05)
>>> res.status, res.t.size
('completed', 51)
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numba
import numpy as np

from . import fd, laws
from .params import PAPER_DT, Numerics, Params, paper

__all__ = ["simulate", "SimulationResult", "stable_dt", "check_feasible", "STATUSES", "MAX_STEPS"]

#: Most time steps a run may take: about 12 days at a million steps per second.
MAX_STEPS = 10**12

STATUSES = ("completed", "funnel_breach", "diverged", "interrupted")
_STATUS_CODES = {0: "completed", 1: "funnel_breach", 2: "diverged"}

# RK4's stability interval on the imaginary axis.
_RK4_IMAG = 2.0 * math.sqrt(2.0)
# Margin below the bound for an automatically chosen step.
_AUTO_SAFETY = 0.8


@lru_cache(maxsize=64)
def _omega_max(plant, intervals: int) -> float:
    grid = fd.Grid.make(plant, intervals)
    K = fd.stiffness_matrix(grid)
    scale = 1.0 / np.sqrt(grid.masses)
    stiff = max(plant.EI, plant.EI_eff)
    top = np.linalg.eigvalsh(stiff * scale[:, None] * K * scale[None, :])[-1]
    return float(np.sqrt(top))


def stable_dt(params: Params, intervals: int | None = None) -> float:
    """Largest stable RK4 step [s] for the grid: 2 sqrt(2) / omega_max.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> 1e-3 < stable_dt(paper()) < 2e-3
    True
    """
    n = params.numerics.intervals if intervals is None else intervals
    return float(_RK4_IMAG / _omega_max(params.plant, int(n)))


def default_dt(params: Params, intervals: int) -> float:
    """The paper's 2e-4 s where it is stable, else a step 20 % inside the bound."""
    bound = stable_dt(params, intervals)
    if PAPER_DT <= _AUTO_SAFETY * bound:
        return PAPER_DT
    return _AUTO_SAFETY * bound


@dataclass(frozen=True)
class SimulationResult:
    """Sampled trajectory of one run (SI units, radians).

    Attributes
    ----------
    case : str
        ``open``, ``pid`` or ``proposed``.
    status : str
        ``completed``, ``funnel_breach``, ``diverged`` or ``interrupted``.
    message : str
        Human-readable account of how the run ended.
    stop_time : float or None
        Time [s] at which a run that did not complete stopped.
    t : ndarray (S,)
        Sample times [s].
    x : ndarray (N+1,)
        Grid points [m] (x_0 = 0 is the clamp).
    theta, theta_t, r, r_t : ndarray (S,)
        Joint angle [rad], rate [rad/s], cart position [m], speed [m/s].
    w, w_t : ndarray (S, N+1)
        Deflection [m] and its rate [m/s] at all grid points.
    tau, u_m, u_L : ndarray (S,)
        Joint torque [N m], cart force [N], tip force [N].
    v : ndarray (S, N+1)
        Piezo voltage of the law as written [V] (for plots).
    e, lam : ndarray (3, S)
        Errors e1 [rad], e2 [m], e3 [m] and their bounds lambda_i(t).
    energy : ndarray (S,)
        Total energy E_k + E_p with EI_eff [J].
    lyapunov : ndarray (S,)
        V(t) of (27)-(30) with the proposed gains; NaN where an error is
        outside its bound (V3 undefined there).
    funnel_held : tuple of bool
        Whether |e_i| < lambda_i at every step, for i = 1, 2, 3.
    first_crossing : tuple of (float or None)
        First time [s] each bound was crossed.
    dt, intervals, wall_s, steps
        Time step [s], N, wall-clock time [s], steps taken.
    params : Params
        The parameters of the run.
    """

    case: str
    status: str
    message: str
    stop_time: float | None
    t: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    theta_t: np.ndarray
    r: np.ndarray
    r_t: np.ndarray
    w: np.ndarray
    w_t: np.ndarray
    tau: np.ndarray
    u_m: np.ndarray
    u_L: np.ndarray
    v: np.ndarray
    e: np.ndarray
    lam: np.ndarray
    energy: np.ndarray
    lyapunov: np.ndarray
    funnel_held: tuple
    first_crossing: tuple
    dt: float
    intervals: int
    wall_s: float
    steps: int
    params: Params = field(repr=False)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status {self.status!r} is not one of {STATUSES}")
        n = self.t.size
        for name in ("theta", "theta_t", "r", "r_t", "tau", "u_m", "u_L", "energy", "lyapunov"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must have shape ({n},)")
        for name in ("w", "w_t", "v"):
            if getattr(self, name).shape != (n, self.x.size):
                raise ValueError(f"{name} must have shape ({n}, {self.x.size})")
        for a in (self.t, self.x, self.theta, self.theta_t, self.r, self.r_t, self.w, self.w_t,
                  self.tau, self.u_m, self.u_L, self.v, self.e, self.lam, self.energy, self.lyapunov):
            a.setflags(write=False)

    @property
    def w_L(self) -> np.ndarray:
        """Tip deflection w(L, t) [m]."""
        return self.w[:, -1]

    @property
    def steps_per_second(self) -> float:
        """Time steps per wall-clock second."""
        return self.steps / self.wall_s if self.wall_s > 0 else float("inf")

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays under the names used in ``result.npz``."""
        out = {
            "t": self.t, "x": self.x, "theta": self.theta, "theta_t": self.theta_t,
            "r": self.r, "r_t": self.r_t, "w": self.w, "w_t": self.w_t,
            "tau": self.tau, "u_m": self.u_m, "u_L": self.u_L, "v": self.v,
        }
        for i in range(3):
            out[f"e{i + 1}"] = self.e[i]
        for i in range(3):
            out[f"lambda{i + 1}"] = self.lam[i]
        out["energy"] = self.energy
        out["lyapunov"] = self.lyapunov
        return out

    def summary(self) -> dict:
        """JSON-ready summary: settings, final and peak errors, funnels, input ranges."""
        def f(v):
            return None if v is None else float(v)
        summary = {
            "case": self.case,
            "status": self.status,
            "message": self.message,
            "stop_time": f(self.stop_time),
            "intervals": self.intervals,
            "dt": self.dt,
            "t_end": self.params.numerics.t_end,
            "t_last": float(self.t[-1]),
            "steps": self.steps,
            "wall_s": self.wall_s,
            "steps_per_second": self.steps_per_second,
            "final_errors": {f"e{i + 1}": float(self.e[i, -1]) for i in range(3)},
            "max_abs_errors": {f"e{i + 1}": float(np.max(np.abs(self.e[i]))) for i in range(3)},
            "funnel_held": {f"e{i + 1}": bool(self.funnel_held[i]) for i in range(3)},
            "first_crossing_s": {f"e{i + 1}": f(self.first_crossing[i]) for i in range(3)},
            "inputs": {
                name: {"min": float(np.min(a)), "max": float(np.max(a))}
                for name, a in (("tau", self.tau), ("u_m", self.u_m), ("u_L", self.u_L), ("v", self.v))
            },
        }
        json.dumps(summary)  # fail here, not half-way through a write
        return summary


# ------------------------------------------------------------------ kernel

# Floating-point freedoms of the kernel: fused multiply-adds and reciprocals.
# No "reassoc": vectorised sums whose split depends on the arrays' alignment
# made runs differ in the last digit between processes, and a run must be
# repeatable bit for bit. The price: the node sums no longer vectorise, about
# 4 us instead of 1.7 us per step at N = 100 (N = 10 is unchanged, about
# 0.8 us; see reports/performance.md). No "nnan"/"ninf": the divergence check must still
# see NaN and inf; and no "nsz" (with "reassoc" it let LLVM fold np.isfinite
# of a sum to true, which hid a diverging run).
_FAST = {"contract", "arcp"}


@numba.njit(cache=True)
def _bounds(t, k):
    """(lambda_1, lambda_2, lambda_3) at time t [s]."""
    q = laws.K_PERF
    lam1, _ = laws.performance(t, k[q], k[q + 1], k[q + 2])
    lam2, _ = laws.performance(t, k[q + 3], k[q + 4], k[q + 5])
    lam3, _ = laws.performance(t, k[q + 6], k[q + 7], k[q + 8])
    return lam1, lam2, lam3


@numba.njit(cache=True)
def _pi(e, lam):
    """laws.pi_term, with eps = 1/2 log1p(2 e / (lambda - e)): as accurate as arctanh(e / lambda), half the cost."""
    eps = 0.5 * np.log1p(2.0 * e / (lam - e))
    return eps * (1.5 * e * e - 0.5 * lam * lam) - 1.5 * lam * e


@numba.njit(cache=True)
def _stiffness_band(n, dx):
    """Khat = D^T diag(nuc) D (see fd.stiffness_matrix) as 5 diagonals: band[d, j] = Khat[j, j + d - 2]."""
    band = np.zeros((5, n))
    inv = 1.0 / (dx * dx)
    for i in range(n + 1):  # row i of D: kappa_i, with nuc_0 = nuc_N = dx/2
        nuc = 0.5 * dx if (i == 0 or i == n) else dx
        if i == 0:
            cols = (0, -1, -1)
            coef = (2.0 * inv, 0.0, 0.0)
        elif i == n:
            continue  # kappa_N = 0: the free end
        else:
            cols = (i - 2, i - 1, i)  # w_{i-1}, w_i, w_{i+1} as columns
            coef = (inv, -2.0 * inv, inv)
        for a in range(3):
            for b in range(3):
                ca, cb = cols[a], cols[b]
                if 0 <= ca < n and 0 <= cb < n:
                    band[cb - ca + 2, ca] += nuc * coef[a] * coef[b]
    return band


@numba.njit(cache=True)
def _rk4_entry(stage, y_i, acc_i, d, half, dt, sixth):
    """One scalar entry through the RK4 stages: (new y, new acc, next stage's state)."""
    if stage == 0:
        return y_i, d, y_i + half * d
    if stage == 3:
        y_new = y_i + sixth * (acc_i + d)
        return y_new, acc_i, y_new
    return y_i, acc_i + 2.0 * d, y_i + (half if stage == 1 else dt) * d


@numba.njit(cache=True, fastmath=_FAST, error_model="numpy")
def _march(case, y, step0, dt, n_steps, every, n, w0, k, nodes, weights, masses,
           states, inputs, sample_index, crossed, evaluate, dy_out, u_out):
    """The compiled core: RK4 steps of the fused right-hand side, or one evaluation.

    The right-hand side fuses :func:`laws.law_inputs` and
    :func:`fd.accelerations` into one pass over the nodes, and is written
    once, inside the stage loop. numba reference-counts every array passed to
    a function or sliced, at the cost of an atomic operation each: so the
    views are made once, before the loop, and the loop calls no function that
    takes an array. Views indexed from 0 also keep numba from emitting
    negative-index checks, which would turn vectorised loads into gathers.
    The stiffness acts through its five diagonals on views of the state
    itself, and the RK4 update of the link's entries is done in the node loop
    that computes their rates, so no rate array is written and read back.

    With ``evaluate`` true, writes f(t, y) at t = step0 * dt into ``dy_out``
    and the inputs (tau, u_m, u_L) into ``u_out`` and returns (0, 0, 0,
    breach). Otherwise advances ``y`` in place by up to ``n_steps`` steps (see
    :func:`_integrate`) and returns (status, steps_taken, next_sample_index,
    breach_index).
    """
    size = y.size
    iv = 4 + n  # offset of w_t in the state
    tmp = y.copy()  # the state a stage evaluates
    acc = np.zeros(size)  # k1 + 2 k2 + 2 k3 so far (k1 alone after the first stage)
    force = np.zeros(n)  # the link forces of a stage
    band = _stiffness_band(n, k[laws.K_DX])
    tip_unit = np.zeros(n)
    tip_unit[n - 1] = 1.0  # the tip force enters the node loop, which stays branch-free
    w = tmp[2 : 2 + n]
    w_t = tmp[iv : iv + n]
    y_w = y[2 : 2 + n]
    y_v = y[iv : iv + n]
    acc_w = acc[2 : 2 + n]
    acc_v = acc[iv : iv + n]
    # (Khat w)_j = sum_d band[d, j] w_{j+d-1}, and w_{j+d-1} is tmp[j + d]; the band is zero where a
    # neighbour does not exist, so the neighbouring entries of the state read there count for nothing.
    t0 = tmp[0:n]
    t1 = tmp[1 : 1 + n]
    t3 = tmp[3 : 3 + n]
    t4 = tmp[4 : 4 + n]
    b0 = band[0]
    b1 = band[1]
    b2 = band[2]
    b3 = band[3]
    b4 = band[4]

    g = k[laws.K_G]
    rho = k[laws.K_RHO]
    dx = k[laws.K_DX]
    S1 = k[laws.K_S1]
    tip_mass = k[laws.K_M]
    thd = k[laws.K_THD]
    rd = k[laws.K_RD]
    inv = 1.0 / (dx * dx)
    half = 0.5 * dt
    sixth = dt / 6.0
    pf = laws.K_PERF
    inf1, inf2, inf3 = k[pf + 1], k[pf + 4], k[pf + 7]
    decay1 = np.exp(-k[pf + 2] * half)
    decay2 = np.exp(-k[pf + 5] * half)
    decay3 = np.exp(-k[pf + 8] * half)
    mass_free = 0.0
    inv_mass = np.empty(n)
    for j in range(n):
        mass_free += masses[j]
        inv_mass[j] = 1.0 / masses[j]

    t = step0 * dt
    lam1, lam2, lam3 = _bounds(t, k)
    pending = -1  # row of a stored sample whose inputs are still to be written
    # One more pass than steps: its first stage gives the inputs of a sample
    # stored by the last step (or, with ``evaluate``, is all there is to do).
    last = 0 if evaluate else n_steps
    for step in range(last + 1):
        # lambda at t + dt/2 from lambda(t): the decaying part times exp(-l dt/2), one exp fewer per bound.
        h1 = (lam1 - inf1) * decay1 + inf1
        h2 = (lam2 - inf2) * decay2 + inf2
        h3 = (lam3 - inf3) * decay3 + inf3
        t_next = (step0 + step + 1) * dt
        n1, n2, n3 = _bounds(t_next, k)
        for stage in range(4):
            if stage == 0:
                l1, l2, l3 = lam1, lam2, lam3
            elif stage == 3:
                l1, l2, l3 = n1, n2, n3
            else:
                l1, l2, l3 = h1, h2, h3

            # ---- the right-hand side dy = f(tmp) ----
            theta = tmp[0]
            theta_t = tmp[2 + n]
            r_t = tmp[3 + n]
            wL = tmp[1 + n]
            wL_t = tmp[3 + 2 * n]
            e1 = theta - thd
            e2 = tmp[1] - rd
            e3 = wL
            breach = 0
            if case == 2:
                if abs(e1) >= l1:
                    breach = 1
                elif abs(e2) >= l2:
                    breach = 2
                elif abs(e3) >= l3:
                    breach = 3
            s = np.sin(theta)
            c = np.cos(theta)
            gc = g * c
            # Each law is, per node, f_j = -EI_x (Khat w)_j - nu_j (a_w w_j
            # + a_v w_t_j + a_i (w_j - w0_j) - a_0), plus a tip force; as laws.law_inputs.
            if breach != 0:
                tau = u_m = u_L = 0.0
            elif case == 0:
                stiffness = k[laws.K_EIEFF]
                a_w = a_v = a_i = a_0 = 0.0
                tau = u_m = u_L = tip = 0.0
            elif case == 1:
                p = laws.K_PID
                pg = k[laws.K_PG]
                stiffness = k[laws.K_EIEFF]
                a_w = pg * k[p + 9]
                a_v = pg * k[p + 10]
                a_i = pg * k[p + 11]
                a_0 = pg * k[laws.K_PID_SIGN] * g * rho * k[laws.K_C1] * c
                tau = -k[p] * e1 - k[p + 1] * theta_t - k[p + 2] * tmp[4 + 2 * n]
                u_m = -k[p + 3] * e2 - k[p + 4] * r_t - k[p + 5] * tmp[5 + 2 * n]
                u_L = -k[p + 6] * e3 - k[p + 7] * wL_t - k[p + 8] * tmp[6 + 2 * n] + tip_mass * gc
                # Boundary voltage (38): a tip force (h_L^2/beta_L) w_xxx(L), w_xxx(L) = -kappa_{N-1}/dx.
                shear = -(tmp[1 + n] - 2.0 * tmp[n] + tmp[n - 1]) * inv / dx
                tip = u_L + k[laws.K_PID_BOUNDARY] * k[laws.K_SOFT] * shear
            else:
                p = laws.K_PROP
                stiffness = k[laws.K_EI]
                a_w = k[p + 6]
                a_v = k[p + 7]
                a_i = 0.0
                a_0 = g * rho * c
                tau = -k[p] * e1 - k[p + 1] * theta_t + _pi(e1, l1)
                u_m = -k[p + 2] * e2 - k[p + 3] * r_t + _pi(e2, l2)
                u_L = -k[p + 4] * e3 - k[p + 5] * wL_t + tip_mass * gc + _pi(e3, l3)
                tip = u_L
            if breach == 0:
                A = 0.0  # sum mu w^2
                B = 0.0  # sum mu w
                C = 0.0  # sum mu w w_t
                D = 0.0  # sum mu w_t
                integral = 0.0  # int_0^L w dx, for the gravity torque
                sum_xf = 0.0
                sum_f = 0.0
                th2 = theta_t * theta_t
                for j in range(n):
                    mu = masses[j]
                    wj = w[j]
                    vj = w_t[j]
                    A += mu * wj * wj
                    B += mu * wj
                    C += mu * wj * vj
                    D += mu * vj
                    integral += weights[j] * wj
                    khat = b0[j] * t0[j] + b1[j] * t1[j] + b2[j] * wj + b3[j] * t3[j] + b4[j] * t4[j]
                    f = -stiffness * khat - weights[j] * (a_w * wj + a_v * vj + a_i * (wj - w0[j]) - a_0)
                    # Centrifugal and gravity forces of the node, without the rigid-body coupling; the tip force.
                    f += mu * (th2 * wj - gc) + tip * tip_unit[j]
                    force[j] = f
                    sum_xf += nodes[j] * f
                    sum_f += f
                if case != 0:  # gravity compensation of (23)/(62)
                    tau += g * (S1 * c - s * (tip_mass * wL + rho * integral))
                F_theta = tau - 2.0 * theta_t * C - g * (S1 * c - s * B)
                F_r = u_m + S1 * c * th2 - s * th2 * B + 2.0 * c * theta_t * D
                # Schur complement of the diagonal link block (S1 = sum mu x cancels).
                a11 = k[laws.K_IH] + A
                a12 = -c * B
                a22 = k[laws.K_MTOT] - s * s * mass_free
                b_1 = F_theta - sum_xf
                b_2 = F_r + s * sum_f
                det = a11 * a22 - a12 * a12
                theta_tt = (a22 * b_1 - a12 * b_2) / det
                r_tt = (a11 * b_2 - a12 * b_1) / det
                sr = s * r_tt
                # The RK4 update of the link's entries, fused with their rates (w_t, w_tt):
                # k1 -> acc, tmp = y + h k; ...; y += dt/6 (k1 + 2 k2 + 2 k3 + k4).
                total = 0.0
                if stage == 0:
                    for j in range(n):
                        d_w = w_t[j]
                        d_v = force[j] * inv_mass[j] - nodes[j] * theta_tt + sr
                        acc_w[j] = d_w
                        acc_v[j] = d_v
                        w[j] = y_w[j] + half * d_w
                        w_t[j] = y_v[j] + half * d_v
                elif stage == 3:
                    for j in range(n):
                        d_w = w_t[j]
                        d_v = force[j] * inv_mass[j] - nodes[j] * theta_tt + sr
                        new_w = y_w[j] + sixth * (acc_w[j] + d_w)
                        new_v = y_v[j] + sixth * (acc_v[j] + d_v)
                        y_w[j] = new_w
                        y_v[j] = new_v
                        w[j] = new_w
                        w_t[j] = new_v
                        total += new_w + new_v
                else:
                    step_h = half if stage == 1 else dt
                    for j in range(n):
                        d_w = w_t[j]
                        d_v = force[j] * inv_mass[j] - nodes[j] * theta_tt + sr
                        acc_w[j] += 2.0 * d_w
                        acc_v[j] += 2.0 * d_v
                        w[j] = y_w[j] + step_h * d_w
                        w_t[j] = y_v[j] + step_h * d_v
                # The seven scalar entries: theta, r, their rates, the integral states z.
                for i, d in ((0, theta_t), (1, r_t), (2 + n, theta_tt), (3 + n, r_tt),
                             (4 + 2 * n, e1), (5 + 2 * n, e2), (6 + 2 * n, e3)):
                    y[i], acc[i], tmp[i] = _rk4_entry(stage, y[i], acc[i], d, half, dt, sixth)
                    total += y[i]

            if stage == 0:
                if pending >= 0:  # the law at a stored sample: its inputs
                    inputs[pending, 0] = tau
                    inputs[pending, 1] = u_m
                    inputs[pending, 2] = u_L
                    pending = -1
                if evaluate:
                    u_out[0] = tau
                    u_out[1] = u_m
                    u_out[2] = u_L
                    if breach == 0:  # after the first stage, acc holds k1 = f(t, y)
                        for i in range(size):
                            dy_out[i] = acc[i]
                    return 0, 0, 0, breach
                if step == last:
                    return 0, n_steps, sample_index, 0
            if breach != 0:
                return 1, step, sample_index, breach
            if stage == 3 and not np.isfinite(total):  # a NaN or an infinity anywhere: the sum is not finite
                return 2, step, sample_index, 0

        t = t_next
        lam1, lam2, lam3 = n1, n2, n3
        if abs(y[0] - thd) >= lam1 and np.isnan(crossed[0]):
            crossed[0] = t
        if abs(y[1] - rd) >= lam2 and np.isnan(crossed[1]):
            crossed[1] = t
        if abs(y[1 + n]) >= lam3 and np.isnan(crossed[2]):
            crossed[2] = t
        if sample_index < states.shape[0] and (step0 + step + 1) % every == 0:
            for i in range(size):
                states[sample_index, i] = y[i]
            pending = sample_index
            sample_index += 1
    return 0, n_steps, sample_index, 0  # not reached: the last pass returns


@numba.njit(cache=True)
def _derivative(case, t, y, dy, n, w0, k, nodes, weights, masses, kappa, f_w, out_inputs):
    """dy = f(t, y) of the packed state; fills ``out_inputs`` with (tau, u_m, u_L).

    Returns 0, or i (1..3) when the proposed law's |e_i| has reached
    lambda_i(t) (dy is then left untouched and the inputs are zero).
    ``kappa`` and ``f_w`` are kept for compatibility and not used.
    """
    no_samples = np.zeros((0, y.size))
    no_inputs = np.zeros((0, 3))
    crossed = np.full(3, np.nan)
    # The core evaluates at step0 * dt: t = 1 * t.
    _, _, _, breach = _march(case, y.copy(), 1, t, 0, 1, n, w0, k, nodes, weights, masses,
                             no_samples, no_inputs, 0, crossed, True, dy, out_inputs)
    return breach


@numba.njit(cache=True)
def _integrate(case, y, step0, dt, n_steps, every, n, w0, k, nodes, weights, masses,
               states, inputs, sample_index, crossed):
    """Advance ``y`` by up to ``n_steps`` RK4 steps in place.

    A sample (state and inputs) is stored whenever the global step count is a
    multiple of ``every``; ``sample_index`` is the next free row. ``crossed``
    receives the first time each |e_i| >= lambda_i (monitoring, all cases).
    Returns (status, steps_taken, next_sample_index, breach_index).

    The bounds lambda_i are evaluated once per distinct stage time (t, t +
    dt/2, t + dt; the half step from lambda(t) by its decay factor), and the
    inputs of a sample are those of the next step's first stage, which
    evaluates the law at exactly the stored state and time.
    """
    return _march(case, y, step0, dt, n_steps, every, n, w0, k, nodes, weights, masses,
                  states, inputs, sample_index, crossed, False, np.zeros(0), np.zeros(3))


# ------------------------------------------------------------------ driver


def _initial_state(params: Params, grid: fd.Grid) -> np.ndarray:
    n = grid.intervals
    init = params.initial
    y = np.zeros(2 * n + 7)
    y[0] = init.theta
    y[1] = init.r
    y[2 : 2 + n] = init.w_L * fd.static_tip_shape(grid.nodes, grid.length)
    y[2 + n] = init.theta_t
    y[3 + n] = init.r_t
    return y


def _physical_memory() -> float | None:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # not every system tells
        return None


def check_feasible(params: Params, *, numerics=None, require_samples: bool = True) -> None:
    """Refuse, before it starts, a run that could never finish or fit in memory.

    Each parameter may be valid on its own and the run still impossible:
    extreme plant constants with no finite stability bound, a step count
    beyond :data:`MAX_STEPS`, a sample rate giving no sample after t = 0
    (unless ``require_samples`` is false), or
    more samples (or a larger stability eigenproblem) than the machine's
    memory holds. A time step above the stability bound or a sample rate
    above 1/dt is left to :func:`simulate`, which refuses them naming the
    bound; :func:`simulate` calls this with the numerics it resolved.

    Parameters
    ----------
    params : Params
    numerics : Numerics, optional
        Grid and time settings to check instead of ``params.numerics``.
    require_samples : bool
        Refuse a run shorter than one sampling interval (the CLI does; the
        Python API allows it, e.g. for a warm-up call).

    Raises
    ------
    ValueError
        One line naming the parameters and what is allowed.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> check_feasible(paper())
    >>> check_feasible(paper().replace(numerics={"dt": 1e-300}))
    Traceback (most recent call last):
    ...
    ValueError: t_end / dt = 4 / 1e-300 = 4e+300 time steps, more than 1e+12; shorten numerics.t_end (--t-end) or raise numerics.dt (--dt)
    """
    num = params.numerics if numerics is None else numerics
    n = num.intervals
    ram = _physical_memory()
    # The stability bound solves a dense N x N eigenproblem (a few copies of the matrix).
    need = 4.0 * 8.0 * (n + 1.0) ** 2
    if ram is not None and need > ram / 2:
        raise ValueError(f"numerics.intervals = {n} needs about {need / 1e9:.3g} GB for the stability bound, more "
                         f"than half this machine's {ram / 1e9:.3g} GB; use fewer intervals")
    with np.errstate(all="ignore"):
        try:
            bound = stable_dt(params, n)
        except (ArithmeticError, np.linalg.LinAlgError):
            bound = math.nan
    if not (math.isfinite(bound) and bound > 0):
        pl = params.plant
        raise ValueError(f"the plant gives no finite stability bound on {n} intervals (L = {pl.L:g}, "
                         f"rho = {pl.rho:g}, EI = {pl.EI:g}); the values are too extreme for the solver")
    dt = default_dt(params, n) if num.dt is None else num.dt
    if dt > bound:
        return  # simulate() refuses it with the bound
    steps = num.t_end / dt
    if steps > MAX_STEPS:
        fix = ("shorten numerics.t_end (--t-end) or raise numerics.dt (--dt)" if num.dt is not None else
               f"the step is the stability bound's on {n} intervals: shorten t_end, use fewer intervals "
               f"or less extreme plant constants")
        raise ValueError(f"t_end / dt = {num.t_end:g} / {dt:.3g} = {steps:.3g} time steps, more than "
                         f"{MAX_STEPS:.0e}; {fix}")
    if num.sample_rate > (1.0 / dt) * (1 + 1e-9):
        return  # simulate() refuses it with 1/dt
    if require_samples and num.sample_rate * num.t_end < 1.0:
        raise ValueError(f"sample_rate = {num.sample_rate:g} Hz gives no sample after t = 0 within t_end = "
                         f"{num.t_end:g} s; it must be at least 1/t_end = {1.0 / num.t_end:.6g} Hz")
    every = max(1, round(1.0 / (num.sample_rate * dt)))
    samples = math.ceil(steps) // every + 1
    # Per sample: the packed state and inputs, then w, w_t, v and their temporaries of N + 1 nodes.
    need = samples * 8.0 * (2 * n + 10 + 6 * (n + 1) + 20)
    if ram is not None and need > ram / 2:
        raise ValueError(f"{samples:.3g} samples of {n + 1} nodes need about {need / 1e9:.3g} GB, more than half this "
                         f"machine's {ram / 1e9:.3g} GB; lower numerics.sample_rate (--sample-rate) or t_end")



def _resolve_numerics(params: Params, intervals, dt, t_end, sample_rate):
    num = params.numerics
    intervals = num.intervals if intervals is None else intervals
    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 4:
        raise ValueError(f"intervals must be an integer of at least 4, got {intervals!r}")
    intervals = int(intervals)
    t_end = num.t_end if t_end is None else float(t_end)
    if not np.isfinite(t_end) or t_end <= 0:
        raise ValueError(f"t_end must be positive, got {t_end!r}")
    dt = num.dt if dt is None else float(dt)
    if dt is not None and (not np.isfinite(dt) or dt <= 0):
        raise ValueError(f"dt must be positive, got {dt!r}")
    sample_rate = num.sample_rate if sample_rate is None else float(sample_rate)
    if not np.isfinite(sample_rate) or sample_rate <= 0:
        raise ValueError(f"sample_rate must be positive, got {sample_rate!r}")
    # Each value is fine on its own; refuse a run that could never finish or fit in memory.
    # (A run shorter than one sampling interval is allowed here: it returns the t = 0 sample, e.g. a warm-up.)
    check_feasible(params, numerics=Numerics(intervals, dt, t_end, sample_rate), require_samples=False)
    bound = stable_dt(params, intervals)
    if dt is None:
        dt = default_dt(params, intervals)
    elif dt > bound:
        raise ValueError(f"dt = {dt:g} s is above the stability bound {bound:.4g} s for intervals = {intervals}")
    if sample_rate > 1.0 / dt * (1 + 1e-9):
        raise ValueError(f"sample_rate = {sample_rate:g} Hz is above 1/dt = {1.0 / dt:g} Hz")
    every = max(1, int(round(1.0 / (sample_rate * dt))))
    n_steps = int(round(t_end / dt))
    if abs(n_steps * dt - t_end) > 1e-9 * max(1.0, t_end):
        # A step that does not divide t_end is shortened so that the run ends at t_end.
        n_steps = int(np.ceil(t_end / dt))
        dt = t_end / n_steps
    return intervals, dt, t_end, every, n_steps


def simulate(
    case: str,
    params: Params | None = None,
    *,
    intervals: int | None = None,
    dt: float | None = None,
    t_end: float | None = None,
    sample_rate: float | None = None,
    progress: bool | None = None,
) -> SimulationResult:
    """Simulate the nonlinear FD model under one of the paper's cases.

    Parameters
    ----------
    case : {"open", "pid", "proposed"}
        Case 1 (no control), Case 2 (PID with gravity compensation) or
        Case 3 (the proposed prescribed-performance control).
    params : Params, optional
        Parameters; the paper's by default.
    intervals : int, optional
        Number N of intervals on the link (default ``params.numerics``, 10).
    dt : float, optional
        Time step [s]. Default: the paper's 2e-4 s where stable, else 80 % of
        the stability bound. A step above the bound is refused.
    t_end : float, optional
        Simulated time [s] (default 4).
    sample_rate : float, optional
        Output sampling rate [Hz] (default 1000), at most 1/dt.
    progress : bool, optional
        Show a progress bar on stderr; default: only for runs expected to
        take more than about two seconds.

    Returns
    -------
    SimulationResult
        Never raises for a funnel breach or a divergence: the result's
        ``status`` and ``message`` say what happened and when, and it holds
        the trajectory up to that time.

    Raises
    ------
    ValueError
        Unknown case, bad grid, a time step above the stability bound, etc.
    """
    if case not in laws.CASES:
        raise ValueError(f"unknown case {case!r}; allowed: {', '.join(laws.CASES)}")
    params = paper() if params is None else params
    if not isinstance(params, Params):
        raise ValueError(f"params must be a Params, got {type(params).__name__}")
    intervals, dt, t_end, every, n_steps = _resolve_numerics(params, intervals, dt, t_end, sample_rate)
    # The result's parameters say what was run: the resolved grid, step and span, the requested rate.
    requested_rate = params.numerics.sample_rate if sample_rate is None else float(sample_rate)
    params = params.replace(numerics={"intervals": intervals, "dt": dt, "t_end": t_end,
                                      "sample_rate": requested_rate})
    grid = fd.Grid.make(params.plant, intervals)
    n = grid.intervals
    y = _initial_state(params, grid)
    w0 = y[2 : 2 + n].copy()
    k = laws.pack_constants(params, grid)
    n_samples = n_steps // every + 1
    states = np.zeros((n_samples, y.size))
    inputs = np.zeros((n_samples, 3))
    crossed = np.full(3, np.nan)
    code = laws.CASES[case]

    # Sample 0: the initial state and the inputs there.
    # The compiled core is called directly (not through the njit wrappers _derivative and
    # _integrate): each wrapper would compile its own copy of it.
    u0 = np.zeros(3)
    _, _, _, breach0 = _march(code, y, 0, dt, 0, every, n, w0, k, grid.nodes, grid.weights, grid.masses,
                              states, inputs, 0, crossed, True, np.zeros(y.size), u0)
    states[0] = y
    inputs[0] = u0
    next_sample = 1

    # Chunks keep the compiled loop long while letting a progress bar and Ctrl-C through.
    chunk = max(every, min(n_steps, (20000 // every) * every))
    expected_s = n_steps * (4e-7 + 1.5e-8 * n)  # the kernel's cost per step, measured (benchmarks/)
    show = progress if progress is not None else expected_s > 2.0
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=round(t_end, 6), unit="s sim", desc=f"{case} N={n}", leave=False,
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")

    status, breach, steps_done, stop_time = "completed", 0, 0, None
    no_output, no_inputs = np.zeros(0), np.zeros(3)  # written only when evaluating
    start = time.perf_counter()  # the compiled code is loaded by now: wall_s is the time stepping alone
    try:
        if breach0:
            status, breach, stop_time = "funnel_breach", int(breach0), 0.0
        while status == "completed" and steps_done < n_steps:
            todo = min(chunk, n_steps - steps_done)
            code_out, taken, next_sample, breach_i = _march(
                code, y, steps_done, dt, todo, every, n, w0, k, grid.nodes, grid.weights, grid.masses,
                states, inputs, next_sample, crossed, False, no_output, no_inputs,
            )
            steps_done += taken
            if bar is not None:
                bar.update(taken * dt)
            if code_out != 0:
                status, breach, stop_time = _STATUS_CODES[code_out], int(breach_i), steps_done * dt
    except KeyboardInterrupt:
        status, stop_time = "interrupted", steps_done * dt
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start

    if status == "funnel_breach":
        message = (f"funnel breach: |e{breach}| reached lambda{breach} at t = {stop_time:.6g} s "
                   f"(the proposed law (21) is undefined there); partial result saved")
        crossed[breach - 1] = stop_time if np.isnan(crossed[breach - 1]) else crossed[breach - 1]
    elif status == "diverged":
        message = f"diverged: the state became non-finite at t = {stop_time:.6g} s; partial result saved"
    elif status == "interrupted":
        message = f"interrupted at t = {stop_time:.6g} s; partial result saved"
    else:
        message = f"completed {t_end:g} s in {steps_done} steps"
    return _assemble(case, status, message, stop_time, params, grid, states[:next_sample],
                     inputs[:next_sample], every * dt, dt, crossed, wall, steps_done)


def _assemble(case, status, message, stop_time, params, grid, states, inputs, sample_dt, dt,
              crossed, wall, steps) -> SimulationResult:
    from . import observables

    n = grid.intervals
    t = np.arange(states.shape[0]) * sample_dt
    theta = states[:, 0].copy()
    r = states[:, 1].copy()
    w = np.zeros((t.size, n + 1))
    w[:, 1:] = states[:, 2 : 2 + n]
    w_t = np.zeros((t.size, n + 1))
    w_t[:, 1:] = states[:, 4 + n : 4 + 2 * n]
    theta_t = states[:, 2 + n].copy()
    r_t = states[:, 3 + n].copy()
    lam = np.array([laws.performance(t, *b)[0] for b in params.performance.bounds()])
    e = np.array([theta - params.setpoint.theta_d, r - params.setpoint.r_d, w[:, -1]])
    held = tuple(bool(np.isnan(c)) for c in crossed)
    first = tuple(None if np.isnan(c) else float(c) for c in crossed)
    v = observables.voltage(case, params, grid, theta, w, w_t)
    kinetic = fd.kinetic_energy(grid, params.plant, theta, w[:, 1:], theta_t, r_t, w_t[:, 1:])
    energy = observables.total_energy(params, grid, theta, w[:, 1:], theta_t, r_t, w_t[:, 1:], kinetic=kinetic)
    lyap = observables.lyapunov(params, grid, t, theta, r, w[:, 1:], theta_t, r_t, w_t[:, 1:], kinetic=kinetic)
    return SimulationResult(
        case=case, status=status, message=message, stop_time=stop_time, t=t, x=grid.x.copy(),
        theta=theta, theta_t=theta_t, r=r, r_t=r_t, w=w, w_t=w_t,
        tau=inputs[:, 0].copy(), u_m=inputs[:, 1].copy(), u_L=inputs[:, 2].copy(), v=v,
        e=e, lam=lam, energy=energy, lyapunov=lyap, funnel_held=held, first_crossing=first,
        dt=dt, intervals=n, wall_s=wall, steps=steps, params=params,
    )
