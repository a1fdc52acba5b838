"""The compiled core of the time stepping: RK4 steps of the fused right-hand side, one march per law.

Each law supplies one compiled force function (:data:`FORCES`: from what the law
measures, its nodal force coefficients and point inputs); :func:`_fused_march`
builds the fused march of each law from one template (:data:`MARCHES`), so that
numba specialises the march per law with no case branch inside, and caches each
on disk (a module-level function of its own name). The right-hand side fuses
the law and the 2 x 2 Schur solve of :func:`vfm_analysis.model.fd.accelerations`
into one pass over the nodes per stage, evaluates the performance bounds once
per stage time and takes a sample's inputs from the next step's first stage;
``benchmarks/run.py`` (``vfm bench``) measures it, ``tests/test_laws.py`` checks
each force function and march against the reference laws
(:func:`vfm_analysis.controllers.laws.law_inputs`).

The constants are the packed :class:`~vfm_analysis.controllers.layout.KernelConstants`,
read through its named offsets. The plant's march (:data:`PLANT`, inputs given)
is the right-hand side of the generic path and of :func:`vfm_analysis.plant_system`
(:func:`plant_derivative`). Damping, given nodal forces, actuators and sensor
noise are arguments that are None for the paper's ideal runs, which compiles them out.
"""

from __future__ import annotations

import types

import numba
import numpy as np

from vfm_analysis.controllers import laws, layout
from vfm_analysis.simulation.sensing import sense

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


# ------------------------------------------------------------------ what every stepper shares

#: Status codes of every stepper's march (the RK4 kernel, the implicit step, the generic path): the
#: step ended the run because ... (0: it did not). :data:`STATUS_OF` names the result's status of each.
COMPLETED = 0
FUNNEL_BREACH = 1  # |e_i| reached lambda_i under the proposed law, where (21) is undefined
NON_FINITE = 2  # the state became non-finite
NEWTON_FAILED = 3  # the implicit step's iteration did not converge (the state still finite)
INTERRUPTED = 4  # Ctrl-C (a stepper that runs Python code between steps returns it)
CONTROLLER_ERROR = 5  # a user's controller raised or returned something unusable
#: The one status table: the result's ``status`` of each code.
STATUS_OF = {COMPLETED: "completed", FUNNEL_BREACH: "funnel_breach", NON_FINITE: "diverged",
             NEWTON_FAILED: "diverged", INTERRUPTED: "interrupted", CONTROLLER_ERROR: "controller_error"}


@numba.njit(cache=True, inline="always")
def monitor_funnels(t, e1, e2, e3, lam1, lam2, lam3, crossed):
    """The funnel monitor of every stepper: ``crossed[i]`` = t [s] the first time |e_i| >= lambda_i (NaN before).

    Every law is watched (the funnels are the params' performance bounds); only the proposed law stops at
    a crossing, which its stepper reports as :data:`FUNNEL_BREACH`.

    Parameters
    ----------
    t : float
        The time [s] of the state watched.
    e1, e2, e3 : float
        The true errors theta - theta_d [rad], r - r_d [m], w_L [m].
    lam1, lam2, lam3 : float
        The performance bounds lambda_i(t) [rad, m, m].
    crossed : ndarray (3,)
        First crossing times [s] (NaN: none yet), updated in place.
    """
    if abs(e1) >= lam1 and np.isnan(crossed[0]):
        crossed[0] = t
    if abs(e2) >= lam2 and np.isnan(crossed[1]):
        crossed[1] = t
    if abs(e3) >= lam3 and np.isnan(crossed[2]):
        crossed[2] = t


class Stepper:
    """The interface of every stepper: the fused laws' and the generic path's.

    The fused laws' steppers are the entries of :data:`vfm_analysis.simulation.steppers.METHODS`; one is
    built once per run, ``METHODS[plan.method](law, grid, plan, y, w0, k, damping, act, sensors)``, with
    ``y`` the initial state (advanced in place by :meth:`march`), ``w0`` the initial deflection [m], ``k``
    the packed constants, ``damping`` the kernel's damping argument, ``act`` its actuator
    argument (None for ideal actuators; only RK4 takes one) and ``sensors`` the run's
    :class:`~vfm_analysis.simulation.sensing.NoiseSource` (None: the law sees the exact state).
    """

    #: Rough wall cost of one step [s] as (a, b): a + b N (the progress bar; measured by benchmarks/run.py).
    cost_per_step: tuple = (0.0, 0.0)
    #: The exception that stopped a run with CONTROLLER_ERROR (a user's controller; None otherwise).
    error = None

    def evaluate(self, y):
        """The law's inputs (tau, u_m, u_L) at t = 0 and state ``y``, and its breach index (0 inside the funnels).

        Parameters
        ----------
        y : ndarray
            A state of the run's layout.

        Returns
        -------
        (ndarray (3,), int)
            tau [N m], u_m [N], u_L [N], and the breach index.
        """
        raise NotImplementedError

    def march(self, y, step0, n_steps, every, states, inputs, sample_index, crossed):
        """Up to ``n_steps`` steps from step ``step0`` in place: (status code, steps taken, next sample, breach).

        A sample (state and the law's inputs there) is stored in ``states``, ``inputs`` at row
        ``sample_index`` whenever the global step count is a multiple of ``every``; ``crossed`` receives the
        first time of each funnel crossing (:func:`monitor_funnels`). The
        status codes are those of :data:`STATUS_OF`.

        Parameters
        ----------
        y : ndarray
            The state, advanced in place.
        step0 : int
            The global index of the first step.
        n_steps : int
            Steps to take at most.
        every : int
            Steps per sample.
        states, inputs : ndarray
            The sample arrays, written at row ``sample_index`` on.
        sample_index : int
            The next sample's row.
        crossed : ndarray (3,)
            First time [s] of each funnel crossing (NaN: none yet), updated.

        Returns
        -------
        tuple
            (status code, steps taken, next sample row, breach index).
        """
        raise NotImplementedError


#: Code of the plant alone in :data:`MARCHES`: inputs (tau, u_m, u_L) from the constants
#: K_U_TAU, K_U_M, K_U_L and nodal forces from the ``forcing`` array; no law, no voltage.
PLANT = 3


@numba.njit(inline="always")
def _rigid_accelerations(rigid, s, c, theta_t, tau, u_m, sums, mass_free):
    """theta_tt, r_tt from the 2 x 2 Schur complement of the diagonal link block (S1 = sum mu x cancels).

    ``sums`` = (A, B, C, D, sum x f, sum f) of the node pass: sum mu w^2, sum mu w, sum mu w w_t, sum mu w_t.
    """
    I_h, m_tot, S1, g = rigid
    A, B, C, D, sum_xf, sum_f = sums
    th2 = theta_t * theta_t
    F_theta = tau - 2.0 * theta_t * C - g * (S1 * c - s * B)
    F_r = u_m + S1 * c * th2 - s * th2 * B + 2.0 * c * theta_t * D
    a11 = I_h + A
    a12 = -c * B
    a22 = m_tot - s * s * mass_free
    b_1 = F_theta - sum_xf
    b_2 = F_r + s * sum_f
    det = a11 * a22 - a12 * a12
    return (a22 * b_1 - a12 * b_2) / det, (a11 * b_2 - a12 * b_1) / det


#: The weights of RK4's four stages in a step (the saturated time is their quadrature of "saturated").
_STAGE_WEIGHTS = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)


@numba.njit(inline="always")
def _clip(d, lim):
    """d clipped to [-lim, lim] (lim = inf: d itself; NaN stays NaN) and whether it was clipped."""
    if d > lim:
        return lim, True
    if d < -lim:
        return -lim, True
    return d, False


@numba.njit(inline="always")
def _delayed(hist, i, m, ev, write, demand):
    """The demand of the same RK4 stage m steps back (zero before t = m dt); stores this stage's demand."""
    if m == 0:
        return demand
    slot = ev % (4 * m)
    old = hist[i, slot]
    if write:
        hist[i, slot] = demand
    return old


@numba.njit(cache=True)
def _noise_forces(law_k, a_pos, a_rate, lw, lv, w, w_t, band, weights, out):
    """The law's nodal forces of its measurement errors into ``out``; returns int (measured - true) w dx.

    ``law_k`` Khat is the law's own curvature feedback (the proposed law's EI - EI_eff, 0 under the
    others), ``a_pos`` and ``a_rate`` the voltage's coefficients of w and w_t per unit weight.
    """
    n = w.size
    xi_int = 0.0
    for j in range(n):
        xi_int += weights[j] * (lw[j] - w[j])
    for j in range(n):
        kx = band[2, j] * (lw[j] - w[j])
        if j >= 2:
            kx += band[0, j] * (lw[j - 2] - w[j - 2])
        if j >= 1:
            kx += band[1, j] * (lw[j - 1] - w[j - 1])
        if j + 1 < n:
            kx += band[3, j] * (lw[j + 1] - w[j + 1])
        if j + 2 < n:
            kx += band[4, j] * (lw[j + 2] - w[j + 2])
        out[j] = -law_k * kx - weights[j] * (a_pos * (lw[j] - w[j]) + a_rate * (lv[j] - w_t[j]))
    return xi_int


@numba.njit(inline="always")
def _record(rec, vrec, row, values, volt, v_dem, v_app):
    """A sample's demanded and applied (tau, u_m, u_L) and, if formed, its voltages."""
    for i in range(6):
        rec[row, i] = values[i]
    if volt:
        for i in range(v_dem.size):
            vrec[row, 0, i] = v_dem[i]
            vrec[row, 1, i] = v_app[i]


# ------------------------------------------------------------------ the laws' force functions

# Each law supplies one force function: from what it measures (errors, rates, its integral states, the
# bounds, the measured cos(theta) and tip curvature) the nodal force coefficients and its point inputs,
# (breach, EI_x, a_w, a_v, a_i, a_0, tau, u_m, u_L, tip force): per node the link force is
# f_j = -EI_x (Khat w)_j - nu_j (a_w w_j + a_v w_t_j + a_i (w_j - w0_j) - a_0), and the tip force acts at x_N.
# :func:`_fused_march` binds one to the RK4 template (numba compiles a march per law, with no case branch);
# they live in this file so that numba's disk cache of the marches is invalidated with them.
# ``tests/test_laws.py`` checks the marches against the reference laws (:func:`laws.law_inputs`).


@numba.njit(inline="always")
def _tip_open(k, u_L, w1, w2, w3, inv, dx, tip_extra):
    """No control: no tip force."""
    return 0.0


@numba.njit(inline="always")
def _tip_pid(k, u_L, w1, w2, w3, inv, dx, tip_extra):
    """u_L and the boundary voltage (38): a tip force (h_L^2/beta_L) w_xxx(L)."""
    shear = -(w1 - 2.0 * w2 + w3) * inv / dx
    return u_L + k[layout.K_PID_BOUNDARY] * k[layout.K_SOFT] * shear


@numba.njit(inline="always")
def _tip_proposed(k, u_L, w1, w2, w3, inv, dx, tip_extra):
    """u_L; (38) beyond the c2 w_xx of (26) only for a c2_tip_ratio other than 1."""
    tip = u_L
    if tip_extra != 0.0:  # a c2_tip_ratio other than 1: (38) with its own c2
        tip += tip_extra * (-(w1 - 2.0 * w2 + w3) * inv / dx)
    return tip


@numba.njit(inline="always")
def _tip_plant(k, u_L, w1, w2, w3, inv, dx, tip_extra):
    """The given u_L."""
    return u_L


@numba.njit(inline="always")
def _forces_open(k, e1, e2, e3, theta_t, r_t, wL_t, z1, z2, z3, l1, l2, l3, mc, gcl, w1, w2, w3, inv, dx, ratio,
                 tip_extra, g_law, rho, tip_mass):
    """Case 1, no control: the short-circuit link (EI_eff), no input."""
    return 0, k[layout.K_EIEFF], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@numba.njit(inline="always")
def _forces_pid(k, e1, e2, e3, theta_t, r_t, wL_t, z1, z2, z3, l1, l2, l3, mc, gcl, w1, w2, w3, inv, dx, ratio,
                tip_extra, g_law, rho, tip_mass):
    """Case 2, PID (62)-(64) without its gravity torque (the march adds it) and the voltage (65) with (38)."""
    pg = k[layout.K_PG]
    a_w = pg * k[layout.K_K10]
    a_v = pg * k[layout.K_K11]
    a_i = pg * k[layout.K_K12]
    a_0 = pg * k[layout.K_PID_SIGN] * g_law * rho * k[layout.K_C1] * mc
    tau = -k[layout.K_K1] * e1 - k[layout.K_K2] * theta_t - k[layout.K_K3] * z1
    u_m = -k[layout.K_K4] * e2 - k[layout.K_K5] * r_t - k[layout.K_K6] * z2
    u_L = -k[layout.K_K7] * e3 - k[layout.K_K8] * wL_t - k[layout.K_K9] * z3 + tip_mass * gcl
    tip = _tip_pid(k, u_L, w1, w2, w3, inv, dx, tip_extra)
    return 0, k[layout.K_EIEFF], a_w, a_v, a_i, a_0, tau, u_m, u_L, tip


@numba.njit(inline="always")
def _forces_proposed(k, e1, e2, e3, theta_t, r_t, wL_t, z1, z2, z3, l1, l2, l3, mc, gcl, w1, w2, w3, inv, dx, ratio,
                     tip_extra, g_law, rho, tip_mass):
    """Case 3, (23)-(25) without the gravity torque (the march adds it), (26) with (38); a breach outside its funnels.

    (26) with (38) restores EI on the link: its curvature part c2 w_xx adds h_L^2/beta_L to EI_eff.
    """
    breach = 0
    if abs(e1) >= l1:
        breach = 1
    elif abs(e2) >= l2:
        breach = 2
    elif abs(e3) >= l3:
        breach = 3
    if breach != 0:
        return breach, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    a_w = ratio * k[layout.K_KP4]
    a_v = ratio * k[layout.K_KD4]
    a_0 = ratio * g_law * rho * mc
    tau = -k[layout.K_KP1] * e1 - k[layout.K_KD1] * theta_t + _pi(e1, l1)
    u_m = -k[layout.K_KP2] * e2 - k[layout.K_KD2] * r_t + _pi(e2, l2)
    u_L = -k[layout.K_KP3] * e3 - k[layout.K_KD3] * wL_t + tip_mass * gcl + _pi(e3, l3)
    tip = _tip_proposed(k, u_L, w1, w2, w3, inv, dx, tip_extra)
    return 0, k[layout.K_EI], a_w, a_v, 0.0, a_0, tau, u_m, u_L, tip


@numba.njit(inline="always")
def _forces_plant(k, e1, e2, e3, theta_t, r_t, wL_t, z1, z2, z3, l1, l2, l3, mc, gcl, w1, w2, w3, inv, dx, ratio,
                  tip_extra, g_law, rho, tip_mass):
    """The plant alone: the inputs (tau, u_m, u_L) are given in k[K_U_TAU:K_U_L+1]."""
    u_L = k[layout.K_U_L]
    return 0, k[layout.K_EIEFF], 0.0, 0.0, 0.0, 0.0, k[layout.K_U_TAU], k[layout.K_U_M], u_L, u_L


# The template's law, bound per march by :func:`_fused_march` (these module values are never compiled).
_law_forces = _law_tip = None
_LAW_GRAVITY = _LAW_CURVATURE = False


def _march_template(y, step0, dt, n_steps, every, n, w0, k, nodes, weights, masses,
                    states, inputs, sample_index, crossed, evaluate, dy_out, u_out, forcing, damping, act=None,
                    noise=None):
    """The compiled core of one law: RK4 steps of the fused right-hand side, or one evaluation.

    A template: :func:`_fused_march` compiles it once per law (:data:`MARCHES`), with the law's
    force function as ``_law_forces``, its tip force as ``_law_tip`` and its constants ``_LAW_GRAVITY``
    (gravity compensation and a voltage field) and ``_LAW_CURVATURE`` (the voltage's c2 w_xx).

    The right-hand side fuses the law (as :func:`laws.law_inputs`) and
    :func:`fd.accelerations` (:func:`_rigid_accelerations`) into one pass
    over the nodes per stage. numba reference-counts every array passed to a
    function or sliced, at the cost of an atomic operation each: so the views
    are made once, before the loop, the helpers called in the loop take
    scalars and tuples of scalars only (inlined), and the node loops that
    need arrays stay here. Measured (CPU time against the undivided kernel):
    the RK4 link update as an inlined helper over the views made a step 1.8
    times slower at N = 10 and 15 % slower at N = 100; the law as an inlined
    scalar helper, 10 % at N = 100; the rigid-body solve as one, nothing. Views
    indexed from 0 also keep numba from emitting negative-index checks, which would turn vectorised loads into gathers.
    The stiffness acts through its five diagonals on views of the state
    itself, and the RK4 update of the link's entries is done in the node loop
    that computes their rates, so no rate array is written and read back.

    ``damping`` is None (undamped) or an array: then the Kelvin-Voigt force
    -k[K_ETA] EI_x Khat w_t acts and, if ``damping`` is N x N (C), the modal
    damping force -C w_t; a state of size 2N + 8 then integrates the
    dissipated power into its last entry [J]. ``forcing`` is None or the
    nodal forces [N] added to the link (the plant's march, ``MARCHES[PLANT]``).
    Each combination of None and array compiles its own specialisation.

    ``act`` is None (ideal actuators: this code, unchanged) or the tuple of
    :func:`vfm_analysis.simulation.actuation.kernel_arguments`: limits and
    delays of tau, u_m, u_L and the voltage, their delay lines and records
    (see that module for what a delayed, limited input is at a stage).

    ``noise`` is None (the laws see the exact state: this code, unchanged)
    or the tuple of :meth:`vfm_analysis.simulation.sensing.NoiseSource.kernel_argument`:
    the law then reads the measured state of :func:`~vfm_analysis.simulation.sensing.sense`
    (its errors, rates, gravity compensation, voltage and curvature; the PID's integral states integrate
    the measured errors), the plant the true one; the law's nodal forces from the difference of the
    measured deflections and rates are added in the node loop.

    With ``evaluate`` true, writes f(t, y) at t = step0 * dt into ``dy_out``
    and the inputs (tau, u_m, u_L) into ``u_out`` and returns (0, 0, 0,
    breach). Otherwise advances ``y`` in place by up to ``n_steps`` steps and
    returns (status, steps_taken, next_sample_index, breach_index): a sample
    (state and inputs) is stored whenever the global step count is a multiple
    of ``every`` (``sample_index`` is the next free row), ``crossed`` receives
    the first time each |e_i| >= lambda_i (every law is watched). The bounds
    lambda_i are evaluated once per distinct stage time (t, t + dt/2, t + dt;
    the half step from lambda(t) by its decay factor), and the inputs of a
    sample are those of the next step's first stage, which evaluates the law
    at exactly the stored state and time.
    """
    size = y.size
    iv = 4 + n  # offset of w_t in the state
    tmp = y.copy()  # the state a stage evaluates
    acc = np.zeros(size)  # k1 + 2 k2 + 2 k3 so far (k1 alone after the first stage)
    force = np.zeros(n)  # the link forces of a stage
    damp = np.zeros(n)  # the modal damping forces -C w_t of a stage
    dx = k[layout.K_DX]
    band = _stiffness_band(n, dx)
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
    # The same holds around w_t at offset iv (the entries next to it are theta_t, r_t and z1, z2).
    t0 = tmp[0:n]
    t1 = tmp[1 : 1 + n]
    t3 = tmp[3 : 3 + n]
    t4 = tmp[4 : 4 + n]
    v0 = tmp[iv - 2 : iv - 2 + n]
    v1 = tmp[iv - 1 : iv - 1 + n]
    v3 = tmp[iv + 1 : iv + 1 + n]
    v4 = tmp[iv + 2 : iv + 2 + n]
    b0 = band[0]
    b1 = band[1]
    b2 = band[2]
    b3 = band[3]
    b4 = band[4]
    # None for ``damping`` or ``forcing`` compiles a specialisation without them (numba prunes the
    # branches on 'is None'): the paper's undamped runs keep today's loop and speed.
    modal = False if damping is None else damping.shape[0] == n
    work = size > 7 + 2 * n  # the state carries the dissipated work

    g = k[layout.K_G]
    rho = k[layout.K_RHO]
    tip_mass = k[layout.K_M]
    S1 = k[layout.K_S1]
    rigid = (k[layout.K_IH], k[layout.K_MTOT], S1, g)  # the constants of _rigid_accelerations
    g_law = k[layout.K_G_LAW]  # the laws' own gravity and first moment ([controller]; the plant's by default)
    S1_law = k[layout.K_S1_LAW]
    ratio = k[layout.K_PIEZO_RATIO]  # 1 unless the law's piezo constants differ from the plant's
    tip_extra = k[layout.K_TIP_EXTRA]  # (38)'s tip force beyond the proposed law's c2 w_xx (0 by default)
    law_gravity = g_law != g or S1_law != S1  # the feed-forward assumes another gravity or first moment
    kv_eta = k[layout.K_ETA]
    thd = k[layout.K_THETA_D]
    rd = k[layout.K_R_D]
    inv = 1.0 / (dx * dx)
    half = 0.5 * dt
    sixth = dt / 6.0
    pf = layout.K_PERF
    inf1, inf2, inf3 = k[pf + 1], k[pf + 4], k[pf + 7]
    decay1 = np.exp(-k[pf + 2] * half)
    decay2 = np.exp(-k[pf + 5] * half)
    decay3 = np.exp(-k[pf + 8] * half)
    mass_free = 0.0
    inv_mass = np.empty(n)
    for j in range(n):
        mass_free += masses[j]
        inv_mass[j] = 1.0 / masses[j]

    if act is not None:  # actuator limits and delays (see simulation.actuation)
        a_cfg, a_hist, a_vhist, a_rec, a_vrec, a_sat = act
        lim_tau, lim_um, lim_uL, lim_v = a_cfg[0], a_cfg[1], a_cfg[2], a_cfg[3]
        m_tau, m_um, m_uL, m_v = int(a_cfg[4]), int(a_cfg[5]), int(a_cfg[6]), int(a_cfg[7])
        volt = a_cfg[8] != 0.0  # the voltage is limited or delayed: its field is formed per stage
        v_tip = a_cfg[9]  # v_x(L) of the law's field beyond its c2 w_xx, per unit w_xxx(L) [V m]
        v_curv = (k[layout.K_EI] - k[layout.K_EIEFF]) / k[layout.K_PG] if _LAW_CURVATURE else 0.0  # c2 [V m]
        inv_pg = 1.0 / k[layout.K_PG]
        length = k[layout.K_L]
        v_dem = np.zeros(n + 1)  # the law's voltage at x_0..x_N (its double integrals from the free end)
        v_app = np.zeros(n + 1)
        v_corr = np.zeros(n)  # the nodal forces of (applied - demanded) voltage through the weak form
        inv_dx = 1.0 / dx
        step_sat = np.zeros(4)  # the saturated time of the step under way, counted once the step is taken
    if noise is not None:  # sensor noise (see simulation.sensing): the law reads the measured state
        s_cfg, s_table, s_memory = noise
        meas = np.zeros(4 + 2 * n)
        meas_w = meas[2 : 2 + n]
        meas_v = meas[iv : iv + n]
        n_corr = np.zeros(n)  # the law's nodal forces of (measured - true) deflections and rates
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
                lams = (lam1, lam2, lam3)
            elif stage == 3:
                lams = (n1, n2, n3)
            else:
                lams = (h1, h2, h3)

            # ---- the right-hand side dy = f(tmp) ----
            theta = tmp[0]
            theta_t = tmp[2 + n]
            r_t = tmp[3 + n]
            wL = tmp[1 + n]
            wL_t = tmp[3 + 2 * n]
            # What the law measures: the state itself, or with sensor noise (compiled out when noise is None).
            if noise is None:
                m_theta, m_r, m_wL, m_theta_t, m_r_t, m_wL_t = theta, tmp[1], wL, theta_t, r_t, wL_t
                lw = w
                lv = w_t
            else:
                sense(s_cfg, s_table, s_memory, step0 + step, stage == 0, tmp, meas)
                m_theta, m_r, m_wL = meas[0], meas[1], meas[1 + n]
                m_theta_t, m_r_t, m_wL_t = meas[2 + n], meas[3 + n], meas[3 + 2 * n]
                lw = meas_w
                lv = meas_v
            e1 = m_theta - thd
            e2 = m_r - rd
            e3 = m_wL
            l1, l2, l3 = lams
            s = np.sin(theta)
            c = np.cos(theta)
            if noise is None:
                ms = s
                mc = c
            else:
                ms = np.sin(m_theta)
                mc = np.cos(m_theta)
            gc = g * c
            gcl = g_law * mc
            # The law: per node, f_j = -EI_x (Khat w)_j - nu_j (a_w w_j + a_v w_t_j + a_i (w_j - w0_j) - a_0),
            # plus the point inputs and the tip force (its force function, bound to this march by the factory).
            breach, stiffness, a_w, a_v, a_i, a_0, tau, u_m, u_L, tip = _law_forces(
                k, e1, e2, e3, m_theta_t, m_r_t, m_wL_t, tmp[4 + 2 * n], tmp[5 + 2 * n], tmp[6 + 2 * n], l1, l2, l3,
                mc, gcl, lw[n - 1], lw[n - 2], lw[n - 3], inv, dx, ratio, tip_extra, g_law, rho, tip_mass)
            d_grav = 0.0  # the law's gravity compensation minus the plant's, added after the node loop
            if law_gravity and breach == 0 and _LAW_GRAVITY:
                integral_w = 0.0
                for j in range(n):
                    integral_w += weights[j] * lw[j]
                moment = tip_mass * m_wL + rho * integral_w
                d_grav = g_law * (S1_law * mc - ms * moment) - g * (S1 * mc - ms * moment)
            if act is not None and breach == 0:
                ev = (step0 + step) * 4 + stage  # this stage's place in the delay lines
                write = not evaluate and step < last  # the last pass only reads (its step is the next call's)
                weight = _STAGE_WEIGHTS[stage] * dt if write else 0.0
                uL_dem = u_L
                u_L, clipped = _clip(_delayed(a_hist, 2, m_uL, ev, write, u_L), lim_uL)
                if clipped:
                    step_sat[2] += weight
                tip = _law_tip(k, u_L, lw[n - 1], lw[n - 2], lw[n - 3], inv, dx, tip_extra)  # the law's, as it rounds
                # tau and u_m: the demand (tau with the gravity compensation of (23)/(62), its integral summed here
                # as in the node loop), delayed and clipped; the kernel adds applied - demanded after its own sums.
                tau_dem, um_dem = tau, u_m
                if _LAW_GRAVITY:
                    integral_w = 0.0
                    for j in range(n):
                        integral_w += weights[j] * lw[j]
                    tau_dem += g_law * (S1_law * mc - ms * (tip_mass * m_wL + rho * integral_w))
                tau_app, clipped = _clip(_delayed(a_hist, 0, m_tau, ev, write, tau_dem), lim_tau)
                if clipped:
                    step_sat[0] += weight
                um_app, clipped = _clip(_delayed(a_hist, 1, m_um, ev, write, um_dem), lim_um)
                if clipped:
                    step_sat[1] += weight
                d_tau = tau_app - tau_dem
                d_um = um_app - um_dem
                if volt and _LAW_GRAVITY:
                    # v_xx of the law at the nodes, then its double integral from the free end
                    # (V_N = 0, V_{N-1} = dx^2 v_xx,N / 2), the curvature part and the boundary part.
                    dx2 = dx * dx
                    v_dem[n] = 0.0
                    v_dem[n - 1] = 0.5 * dx2 * (a_w * lw[n - 1] + a_v * lv[n - 1] + a_i * (lw[n - 1] - w0[n - 1])
                                               - a_0) * inv_pg
                    for i in range(n - 1, 0, -1):
                        src = (a_w * lw[i - 1] + a_v * lv[i - 1] + a_i * (lw[i - 1] - w0[i - 1]) - a_0) * inv_pg
                        v_dem[i - 1] = 2.0 * v_dem[i] - v_dem[i + 1] + dx2 * src
                    w_xxx = -(lw[n - 1] - 2.0 * lw[n - 2] + (lw[n - 3] if n >= 3 else 0.0)) * inv * inv_dx
                    for i in range(n + 1):
                        if i == 0:
                            kap = 2.0 * lw[0] * inv
                        elif i == n:
                            kap = 0.0
                        else:
                            kap = (lw[i] - 2.0 * lw[i - 1] + (lw[i - 2] if i >= 2 else 0.0)) * inv
                        v_dem[i] += v_curv * kap + v_tip * w_xxx * (i * dx - length)
                    any_clipped = False
                    for i in range(n + 1):
                        v = v_dem[i] if m_v == 0 else a_vhist[ev % (4 * m_v), i]
                        v_app[i], clipped = _clip(v, lim_v)
                        any_clipped = any_clipped or clipped
                    if m_v != 0 and write:
                        for i in range(n + 1):
                            a_vhist[ev % (4 * m_v), i] = v_dem[i]
                    if any_clipped:
                        step_sat[3] += weight
                    # -b h_L/beta_L D^T diag(nuc) (v_app - v_dem): the weak form of the difference.
                    for j in range(n):
                        dv = v_app[j] - v_dem[j]
                        if j + 1 < n:
                            dv -= 2.0 * (v_app[j + 1] - v_dem[j + 1])
                        if j + 2 < n:
                            dv += v_app[j + 2] - v_dem[j + 2]
                        v_corr[j] = -k[layout.K_PG] * dv * inv_dx
            if noise is not None and breach == 0:
                # The law's nodal forces of the measurement errors: its curvature part (EI - EI_eff under the
                # proposed law, 0 under the others: the short-circuit stiffness is the plant's) and its voltage.
                xi_int = _noise_forces(stiffness - k[layout.K_EIEFF], a_w + a_i, a_v, lw, lv, w, w_t, band, weights,
                                       n_corr)
            if breach == 0:
                if damping is not None and modal:
                    for j in range(n):
                        acc_d = 0.0
                        for i in range(n):
                            acc_d += damping[j, i] * w_t[i]
                        damp[j] = -acc_d
                # Kelvin-Voigt: eta times the short-circuit link's stiffness operator acting on w_t. A plant
                # property, the same under every law (the voltage restores EI elastically, not viscously),
                # so that each clamped-link mode decays at eta omega^2 / 2 (model.md 8b) as in linear.models.
                kv = kv_eta * k[layout.K_EIEFF]
                A = B = C = D = 0.0  # sum mu w^2, sum mu w, sum mu w w_t, sum mu w_t
                integral = 0.0  # int_0^L w dx, for the gravity torque
                sum_xf = sum_f = power = 0.0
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
                    if damping is not None:  # Kelvin-Voigt and modal damping: their power is dissipated
                        khat_v = b0[j] * v0[j] + b1[j] * v1[j] + b2[j] * vj + b3[j] * v3[j] + b4[j] * v4[j]
                        dissipative = damp[j] - kv * khat_v
                        f += dissipative
                        power -= vj * dissipative
                    if forcing is not None:  # the given nodal forces (plant case)
                        f += forcing[j]
                    if act is not None:  # the applied voltage's difference from the demanded (0 if not formed)
                        f += v_corr[j]
                    if noise is not None:  # the law's forces of the measurement errors
                        f += n_corr[j]
                    force[j] = f
                    sum_xf += nodes[j] * f
                    sum_f += f
                if _LAW_GRAVITY:  # gravity compensation of (23)/(62)
                    # (with the plant's g and S1, which the solve below shares; a law assuming other values
                    # adds the difference d_grav: no branch here, one would change how these sums round)
                    if noise is None:
                        tau += g * (S1 * c - s * (tip_mass * wL + rho * integral))
                    else:  # the measured angle, tip deflection and integral of the measured deflections
                        tau += g * (S1 * mc - ms * (tip_mass * m_wL + rho * (integral + xi_int)))
                    tau += d_grav
                if act is not None:  # no branch here: one between the sums above and the solve below rounds them apart
                    tau += d_tau
                    u_m += d_um
                theta_tt, r_tt = _rigid_accelerations(rigid, s, c, theta_t, tau, u_m,
                                                      (A, B, C, D, sum_xf, sum_f), mass_free)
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
                if damping is not None and work:  # the dissipated work, integrated by the same stages
                    i = 7 + 2 * n
                    y[i], acc[i], tmp[i] = _rk4_entry(stage, y[i], acc[i], power, half, dt, sixth)
                    total += y[i]

            if stage == 0:
                if pending >= 0:  # the law at a stored sample: its inputs
                    inputs[pending, 0] = tau
                    inputs[pending, 1] = u_m
                    inputs[pending, 2] = u_L
                    if act is not None and breach == 0:
                        _record(a_rec, a_vrec, pending, (tau_dem, um_dem, uL_dem, tau_app, um_app, u_L), volt,
                                v_dem, v_app)
                    pending = -1
                if evaluate:
                    u_out[0] = tau
                    u_out[1] = u_m
                    u_out[2] = u_L
                    if act is not None and breach == 0:
                        _record(a_rec, a_vrec, 0, (tau_dem, um_dem, uL_dem, tau_app, um_app, u_L), volt, v_dem, v_app)
                    if breach == 0:  # after the first stage, acc holds k1 = f(t, y)
                        for i in range(size):
                            dy_out[i] = acc[i]
                    return 0, 0, 0, breach
                if step == last:
                    return COMPLETED, n_steps, sample_index, 0
            if breach != 0:
                return FUNNEL_BREACH, step, sample_index, breach
            if stage == 3 and not np.isfinite(total):  # a NaN or an infinity anywhere: the sum is not finite
                return NON_FINITE, step, sample_index, 0
            if act is not None and stage == 3:
                for i in range(4):
                    a_sat[i] += step_sat[i]
                    step_sat[i] = 0.0

        t = t_next
        lam1, lam2, lam3 = n1, n2, n3
        monitor_funnels(t, y[0] - thd, y[1] - rd, y[1 + n], lam1, lam2, lam3, crossed)
        if sample_index < states.shape[0] and (step0 + step + 1) % every == 0:
            for i in range(size):
                states[sample_index, i] = y[i]
            pending = sample_index
            sample_index += 1
    return 0, n_steps, sample_index, 0  # not reached: the last pass returns


def _fused_march(name, forces, tip, gravity, curvature):
    """The march of one law: :func:`_march_template` compiled with the law's force and tip functions.

    The copy is a module-level function of its own name (so numba caches each on disk, and a second
    process loads it: closures and functions passed as arguments are compiled anew in each process).
    """
    scope = dict(globals())
    scope.update(_law_forces=forces, _law_tip=tip, _LAW_GRAVITY=gravity, _LAW_CURVATURE=curvature)
    template = _march_template
    func = types.FunctionType(template.__code__, scope, name, template.__defaults__)
    func.__qualname__ = name
    func.__module__ = __name__
    func.__doc__ = template.__doc__
    return numba.njit(cache=True, fastmath=_FAST, error_model="numpy")(func)


@numba.njit(cache=True)
def _derivative(case, t, y, dy, n, w0, k, nodes, weights, masses, kappa, f_w, out_inputs):
    """dy = f(t, y) of the packed state under the law of ``case`` (:data:`laws.CASES`); fills ``out_inputs``.

    Returns 0, or i (1..3) when the proposed law's |e_i| has reached
    lambda_i(t) (dy is then left untouched and the inputs are zero).
    The Kelvin-Voigt damping k[K_ETA] acts; modal damping (a matrix) does not
    (see :func:`plant_derivative` and ``simulate.damping_matrix`` for it).
    ``kappa`` and ``f_w`` are kept for compatibility and not used. An entry point for checks (the
    linear models' Jacobians): it picks the law's march by its code, once per call.
    """
    no_samples = np.zeros((0, y.size))
    no_inputs = np.zeros((0, 3))
    crossed = np.full(3, np.nan)
    # The core evaluates at step0 * dt: t = 1 * t.
    args = (y.copy(), 1, t, 0, 1, n, w0, k, nodes, weights, masses, no_samples, no_inputs, 0, crossed, True, dy,
            out_inputs, None)
    if k[layout.K_ETA] != 0.0:  # Kelvin-Voigt damping (each call site compiles its own specialisation)
        damped = np.zeros((0, 0))
        if case == 0:
            return _march_open(*args, damped)[3]
        if case == 1:
            return _march_pid(*args, damped)[3]
        return _march_proposed(*args, damped)[3]
    if case == 0:
        return _march_open(*args, None)[3]
    if case == 1:
        return _march_pid(*args, None)[3]
    return _march_proposed(*args, None)[3]


@numba.njit(cache=True)
def plant_derivative(y, dy, n, k, nodes, weights, masses, forcing, damping):
    """dy = f(y) of the plant alone, inputs (tau, u_m, u_L) in k[K_U_TAU:K_U_L+1], nodal forces ``forcing``.

    It lives in this file so that numba's disk cache is invalidated with the kernel's: a cached
    function is not recompiled when a function it calls changes in another file.

    Parameters
    ----------
    y : ndarray
        The plant's state (2N + 7 entries, or 2N + 8 with the dissipated work).
    dy : ndarray
        Receives f(y), same size.
    n : int
        Intervals N.
    k : ndarray
        Packed constants, the inputs in k[K_U_TAU:K_U_L+1].
    nodes, weights, masses : ndarray (N,)
        The grid's nodes [m], quadrature weights [m] and lumped masses [kg].
    forcing : ndarray (N,) or None
        Given nodal forces [N].
    damping : ndarray or None
        None (undamped) or the damping array of :func:`_march_template`.
    """
    no_samples = np.zeros((0, y.size))
    no_inputs = np.zeros((0, 3))
    crossed = np.full(3, np.nan)
    u = np.zeros(3)
    _march_plant(y.copy(), 0, 1.0, 0, 1, n, np.zeros(n), k, nodes, weights, masses,
                 no_samples, no_inputs, 0, crossed, True, dy, u, forcing, damping)


#: The fused march of each law by its kernel code (:data:`laws.CASES`, and :data:`PLANT`).
_march_open = _fused_march("_march_open", _forces_open, _tip_open, False, False)
_march_pid = _fused_march("_march_pid", _forces_pid, _tip_pid, True, False)
_march_proposed = _fused_march("_march_proposed", _forces_proposed, _tip_proposed, True, True)
_march_plant = _fused_march("_march_plant", _forces_plant, _tip_plant, False, False)
MARCHES = {0: _march_open, 1: _march_pid, 2: _march_proposed, PLANT: _march_plant}
#: The force function each march is built with, by the same codes.
FORCES = {0: _forces_open, 1: _forces_pid, 2: _forces_proposed, PLANT: _forces_plant}
