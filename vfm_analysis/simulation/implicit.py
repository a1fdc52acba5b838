"""Implicit midpoint time stepping of the FD model: a step that does not shrink with dx^2.

The explicit RK4 path (:mod:`vfm_analysis.simulation.kernel`) must resolve the
fastest discrete bending mode, omega_max ~ 4 sqrt(EI/rho) / dx^2, so its step
falls as dx^2 and a run's cost as N^3. This module integrates the same
semi-discrete system y' = f(t, y) (the state of :func:`simulate`, the right-hand
side of :func:`vfm_analysis.controllers.laws.law_inputs` composed with
:func:`vfm_analysis.model.fd.accelerations`) by the implicit midpoint rule,

    y_{n+1} = y_n + dt f(t_n + dt/2, (y_n + y_{n+1}) / 2),

second order, A-stable and symmetric: it conserves every quadratic invariant
of a linear system exactly, and the energy of the undamped nonlinear model to
O(dt^2) without drift (``tests/test_implicit.py`` measures it). With h = dt/2
and the midpoint written as q_m = q_n + h v_m, z_m = z_n + h e(q_m), the step
is one nonlinear equation for the midpoint rates v_m,

    R(v_m) = v_m - v_n - h a(t_m, q_m, v_m, z_m) = 0,

solved by a simplified Newton iteration whose matrix keeps the stiff part
exactly: R' ~ M^-1 (M + h C + h^2 K), with M(q_m) the mass matrix (diagonal
link block plus the rank-2 border of theta and r) and K, C the banded
Jacobians of the link forces in w and w_t, probed once from the law itself.
The link block W = diag(mu) + h C + h^2 K is constant: its banded LU and the
two solves W^-1 (mu x), W^-1 mu are done once per run, and every iteration
costs one banded solve and a 2 x 2 Schur system, O(N) (the same elimination
as :func:`fd.accelerations`). The iteration stops when the update is below
:data:`NEWTON_RTOL` of the rates, or, at small states, below NEWTON_RTOL
of the absolute scale :data:`Q_ABS` / h; what K and C are only affects how fast it
gets there, not the converged step (to NEWTON_RTOL).

The laws are evaluated in one place, :func:`_law`, which calls the reference
:func:`laws.law_inputs` unchanged, so Cases 1-3 are exactly those of the RK4
path (``tests/test_implicit.py`` compares the two).

Examples
--------
>>> from vfm_analysis import simulate, paper
>>> res = simulate("proposed", paper(), t_end=0.05, integrator="implicit")
>>> res.status, res.t.size, res.integrator
('completed', 51, 'implicit')
"""

from __future__ import annotations

import numba
import numpy as np

from vfm_analysis.controllers import laws, layout
from vfm_analysis.model import fd
from vfm_analysis.simulation.kernel import (
    COMPLETED,
    FUNNEL_BREACH,
    NEWTON_FAILED,
    NON_FINITE,
    Stepper,
    _bounds,  # lambda_1..3 at t, as the RK4 kernel has them
    _stiffness_band,  # Khat's five diagonals, as the RK4 kernel has them
    monitor_funnels,
)
from vfm_analysis.simulation.sensing import sense

__all__ = ["ImplicitStepper", "NEWTON_RTOL", "Q_ABS", "MAX_ITERATIONS", "COST_PER_STEP", "NEWTON_FAILED"]

#: A step is converged when the error left after the last Newton update of the midpoint rates is
#: below NEWTON_RTOL times the largest of |v| + h |a| for theta and r and max|w_t| + max|w| / h for
#: the link: rounding in the residual (eps |a| h, with |a| ~ omega^2 |q| for the
#: stiff modes damped by 1/(h omega)^2 in the update) leaves a floor of about eps |q| / h.
NEWTON_RTOL = 1e-12
#: Position scale [rad or m] below which the Newton test is absolute: the update is converged when it
#: moves the midpoint positions by less than NEWTON_RTOL Q_ABS (1 + |theta|, |r|) (1e-15 rad or m).
Q_ABS = 1e-3
#: Smallest contraction rate a step's stopping test assumes (the rates measured are 1e-6 and below).
RATE_FLOOR = 1e-4
#: Newton iterations after which a step counts as failed (the run is reported ``diverged``).
MAX_ITERATIONS = 40
# NEWTON_FAILED (from the kernel's status table): the code of :meth:`ImplicitStepper.march` when a step's
# Newton iteration fails (the state is finite).
#: Rough wall cost of one step [s] as (a, b): a + b N; measured by benchmarks/run.py, for the progress bar and auto.
COST_PER_STEP = (1.5e-6, 5.0e-8)


# ------------------------------------------------------------------ the one call site of the laws


@numba.njit(cache=True)
def _law(case, t, y, n, w0, k, weights, kappa, f_w):
    """(tau, u_m, u_L, breach) of the law at (t, y); the link forces into ``f_w``."""
    return laws.law_inputs(case, t, y[0], y[1], y[2 : 2 + n], y[2 + n], y[3 + n], y[4 + n : 4 + 2 * n],
                           y[4 + 2 * n : 7 + 2 * n], w0, k, weights, kappa, f_w)


@numba.njit(cache=True)
def _law_measured(case, t, y, n, w0, k, weights, kappa, f_w, noise, step, start, y_meas, dw, khat):
    """:func:`_law` on what the law measures at ``step`` (:func:`~vfm_analysis.simulation.sensing.sense`).

    The law's forces are those of the measured state, but for the short-circuit stiffness -EI_eff Khat w,
    the plant's, which acts on the true deflections: f_w += EI_eff Khat (w_measured - w).
    ``y_meas`` receives the measured state (the law's own states z are taken as they are).
    """
    cfg, table, memory = noise
    size = 4 + 2 * n
    sense(cfg, table, memory, step, start, y, y_meas[:size])
    for i in range(size, y.size):
        y_meas[i] = y[i]
    tau, u_m, u_L, breach = _law(case, t, y_meas, n, w0, k, weights, kappa, f_w)
    for j in range(n):
        dw[j] = y_meas[2 + j] - y[2 + j]
    fd.apply_stiffness(dw, k[laws.K_DX], kappa, khat)
    ei_eff = k[laws.K_EIEFF]
    for j in range(n):
        f_w[j] += ei_eff * khat[j]
    return tau, u_m, u_L, breach


@numba.njit(cache=True)
def _position_noise(noise, step, i):
    """The noise of position ``i`` (state index) at ``step``: what the law's integral states integrate beyond e."""
    cfg, table, _ = noise
    return table[step // int(cfg[1]) - int(cfg[3]), i]


# ------------------------------------------------------------------ banded LU (2 sub-, 2 super-diagonals)


@numba.njit(cache=True)
def _band_factor(a):
    """LU of a 5-diagonal matrix in place, without pivoting: a[d, i] = W[i, i + d - 2].

    W = diag(mu) + h C + h^2 K has a positive definite symmetric part (mu > 0,
    K and C close to symmetric positive semi-definite), for which elimination
    without pivoting is stable. Returns False on a zero pivot.
    """
    n = a.shape[1]
    for i in range(n):
        piv = a[2, i]
        if piv == 0.0 or not np.isfinite(piv):
            return False
        for r in range(i + 1, min(i + 3, n)):
            lr = a[i - r + 2, r] / piv  # W[r, i]
            a[i - r + 2, r] = lr
            for c in range(i + 1, min(i + 3, n)):
                a[c - r + 2, r] -= lr * a[c - i + 2, i]
    return True


@numba.njit(cache=True)
def _band_split(a):
    """The factors of :func:`_band_factor` as five contiguous rows for :func:`_band_solve`.

    Rows: L[r, r-2], L[r, r-1], 1 / U[i, i], U[i, i+1] / U[i, i], U[i, i+2] / U[i, i] (zero where
    the entry does not exist): the back sweep then has one fused multiply-add on its critical path.
    """
    n = a.shape[1]
    f = np.zeros((5, n))
    for r in range(n):
        inv = 1.0 / a[2, r]
        if r >= 2:
            f[0, r] = a[0, r]
        if r >= 1:
            f[1, r] = a[1, r]
        f[2, r] = inv
        if r + 1 < n:
            f[3, r] = a[3, r] * inv
        if r + 2 < n:
            f[4, r] = a[4, r] * inv
    return f


@numba.njit(cache=True, fastmath={"contract"})
def _band_solve(f, b):
    """Solve W x = b in place with the factors of :func:`_band_split`: two sweeps, no branches inside."""
    n = b.size
    l2 = f[0]
    l1 = f[1]
    inv = f[2]
    u1 = f[3]
    u2 = f[4]
    # The last two values ride in registers: reading them back from b would put a store-to-load
    # forwarding delay on each sweep's critical path (the same operations in the same order).
    if n > 1:
        b[1] -= l1[1] * b[0]
    p2 = b[0]
    p1 = b[1] if n > 1 else 0.0
    for r in range(2, n):
        cur = (b[r] - l2[r] * p2) - l1[r] * p1
        b[r] = cur
        p2 = p1
        p1 = cur
    b[n - 1] *= inv[n - 1]
    if n > 1:
        b[n - 2] = b[n - 2] * inv[n - 2] - u1[n - 2] * b[n - 1]
    q2 = b[n - 1]
    q1 = b[n - 2] if n > 1 else 0.0
    for i in range(n - 3, -1, -1):
        cur = (b[i] * inv[i] - u2[i] * q2) - u1[i] * q1
        b[i] = cur
        q2 = q1
        q1 = cur


# ------------------------------------------------------------------ the time loop


@numba.njit(cache=True)
def _funnel_breach(case, t, y, n, k):
    """The proposed law's breach index at (t, y) (0 inside its funnels, or for the other cases)."""
    if case != 2:
        return 0
    lam1, lam2, lam3 = _bounds(t, k)
    if abs(y[0] - k[laws.K_THD]) >= lam1:
        return 1
    if abs(y[1] - k[laws.K_RD]) >= lam2:
        return 2
    if abs(y[1 + n]) >= lam3:
        return 3
    return 0


@numba.njit(cache=True)
def _march_implicit(case, y, step0, dt, n_steps, every, n, w0, k, nodes, weights, masses,
                    states, inputs, sample_index, crossed, lu, x1, x2, border, accel, stats, kv, noise=None):
    """Advance ``y`` by up to ``n_steps`` implicit midpoint steps in place.

    The interface mirrors the RK4 core's: a sample (state and the law's
    inputs there) is stored whenever the global step count is a multiple of
    ``every``; ``crossed`` receives the first time each |e_i| >= lambda_i.
    ``lu`` holds the factors of the link block W (:func:`_band_split`), ``x1``, ``x2`` the solves
    W^-1 (mu x) and W^-1 mu, ``border`` = (h c00 + h^2 k00, h c11 + h^2 k11,
    (mu x).x1, (mu x).x2, mu.x1, mu.x2), ``accel`` the midpoint
    accelerations of the last two steps (the next step's first guess), updated in place;
    ``stats[0]`` counts the Newton iterations, ``stats[1]`` is the last contraction rate.
    ``kv`` = eta EI_eff [N m^2 s] is the Kelvin-Voigt coefficient (0 undamped): the force
    -kv Khat w_t (:func:`fd.apply_stiffness`) acts on the link at the midpoint, and a state of
    size 2N + 8 integrates its dissipated power into its last entry [J] by the same midpoint rule
    (so that energy plus dissipated work is conserved as the energy is).
    ``noise`` is None (the law sees the exact state) or the sensor noise of
    :meth:`~vfm_analysis.simulation.sensing.NoiseSource.kernel_argument`: the law is then evaluated
    on the measured state (:func:`_law_measured`), held over the step, and its integral states
    integrate the measured errors.
    Returns (status, steps_taken, next_sample_index, breach_index): status 0
    completed, 1 funnel breach, 2 diverged (the state became non-finite), 3 the
    step's Newton iteration did not converge in :data:`MAX_ITERATIONS` (the
    state is that of the last step, finite).
    """
    size = y.size
    prev_err = 1.0
    iv = 2 + n  # offset of the rates
    iz = 4 + 2 * n  # offset of z
    h = 0.5 * dt
    ym = y.copy()  # the midpoint state
    v0 = np.empty(n + 2)
    vm = np.empty(n + 2)
    res = np.empty(2)
    rw = np.empty(n)
    kappa = np.zeros(n + 1)
    f_w = np.zeros(n)
    w_tt = np.zeros(n)
    khat_v = np.zeros(n)  # Khat w_t of the Kelvin-Voigt force
    dx = k[laws.K_DX]
    I_h = k[laws.K_IH]
    m_tot = k[laws.K_MTOT]
    S1 = k[laws.K_S1]
    g = k[laws.K_G]
    thd = k[laws.K_THD]
    rd = k[laws.K_RD]
    J0 = I_h
    for j in range(n):
        J0 += masses[j] * nodes[j] * nodes[j]
    extra0, extra1, p11, p12, p21, p22 = border[0], border[1], border[2], border[3], border[4], border[5]
    if noise is not None:
        y_meas = np.empty(size)
        dw = np.empty(n)
        khat_n = np.empty(n)

    for step in range(n_steps):
        t0 = (step0 + step) * dt
        tm = t0 + h
        if noise is not None:  # the step's sensor sample (rates by differences take its positions here)
            _law_measured(case, t0, y, n, w0, k, weights, kappa, f_w, noise, step0 + step, True, y_meas, dw, khat_n)
            xi_1 = _position_noise(noise, step0 + step, 0)
            xi_2 = _position_noise(noise, step0 + step, 1)
            xi_3 = _position_noise(noise, step0 + step, 1 + n)
        for i in range(n + 2):
            v0[i] = y[iv + i]
            # First guess: the midpoint accelerations extrapolated linearly from the last two steps.
            guess = 2.0 * accel[i] - accel[n + 2 + i]
            accel[n + 2 + i] = accel[i]
            vm[i] = v0[i] + h * guess
        converged = False
        for it in range(MAX_ITERATIONS):
            stats[0] += 1.0
            # The midpoint state from the midpoint rates.
            for i in range(n + 2):
                ym[i] = y[i] + h * vm[i]
                ym[iv + i] = vm[i]
            if noise is None:
                ym[iz] = y[iz] + h * (ym[0] - thd)
                ym[iz + 1] = y[iz + 1] + h * (ym[1] - rd)
                ym[iz + 2] = y[iz + 2] + h * ym[1 + n]
                tau, u_m, u_L, breach = _law(case, tm, ym, n, w0, k, weights, kappa, f_w)
            else:  # the law on the measured midpoint; its integrals of the measured errors
                ym[iz] = y[iz] + h * (ym[0] + xi_1 - thd)
                ym[iz + 1] = y[iz + 1] + h * (ym[1] + xi_2 - rd)
                ym[iz + 2] = y[iz + 2] + h * (ym[1 + n] + xi_3)
                tau, u_m, u_L, breach = _law_measured(case, tm, ym, n, w0, k, weights, kappa, f_w, noise,
                                                      step0 + step, False, y_meas, dw, khat_n)
            if breach != 0:
                return FUNNEL_BREACH, step, sample_index, breach
            if kv != 0.0:  # Kelvin-Voigt: -kv Khat w_t at the midpoint rates
                fd.apply_stiffness(vm[2 : 2 + n], dx, kappa, khat_v)
                for j in range(n):
                    f_w[j] -= kv * khat_v[j]
            theta = ym[0]
            s = np.sin(theta)
            c = np.cos(theta)
            wm = ym[2 : 2 + n]
            th_tt, r_tt = fd.accelerations(s, c, vm[0], wm, ym[iv + 2 : iv + 2 + n], tau, u_m, f_w, masses,
                                           nodes, I_h, m_tot, S1, g, w_tt)
            accel[0] = th_tt
            accel[1] = r_tt
            res[0] = vm[0] - v0[0] - h * th_tt
            res[1] = vm[1] - v0[1] - h * r_tt
            # One pass: the residual R of the link, the mass matrix's moments and rhs = M(q_m) R
            # (border and diagonal link block; the border rows are completed after the pass).
            A = 0.0
            B = 0.0
            mxr = 0.0
            mr = 0.0
            for j in range(n):
                mu = masses[j]
                accel[2 + j] = w_tt[j]
                r_j = vm[2 + j] - v0[2 + j] - h * w_tt[j]
                A += mu * wm[j] * wm[j]
                B += mu * wm[j]
                mxr += mu * nodes[j] * r_j
                mr += mu * r_j
                rw[j] = mu * (nodes[j] * res[0] - s * res[1] + r_j)
            m00 = J0 + A
            m01 = -(S1 * s + c * B)
            rb0 = m00 * res[0] + m01 * res[1] + mxr
            rb1 = m01 * res[0] + m_tot * res[1] - s * mr
            # Solve (M + h C + h^2 K) delta = rhs: the link block by its factors, then the 2 x 2 Schur system.
            _band_solve(lu, rw)
            mx_y = 0.0
            m_y = 0.0
            for j in range(n):
                mx_y += masses[j] * nodes[j] * rw[j]
                m_y += masses[j] * rw[j]
            a11 = m00 + extra0 - p11
            a12 = m01 + s * p12
            a21 = m01 + s * p21
            a22 = m_tot + extra1 - s * s * p22
            b1 = rb0 - mx_y
            b2 = rb1 + s * m_y
            det = a11 * a22 - a12 * a21
            d_th = (a22 * b1 - a12 * b2) / det
            d_r = (a11 * b2 - a21 * b1) / det
            vm[0] -= d_th
            vm[1] -= d_r
            # The update against the rounding floor of the residual: |v| + h |a| for theta and r,
            # |v| + |w| / h for the link (its stiff modes, see NEWTON_RTOL), the largest of the three.
            upd = max(abs(d_th), abs(d_r))
            floor = max(abs(vm[0]) + h * abs(th_tt), abs(vm[1]) + h * abs(r_tt))
            big_v = 0.0
            big_w = 0.0
            for j in range(n):
                d = rw[j] - x1[j] * d_th + s * x2[j] * d_r
                vm[2 + j] -= d
                upd = max(upd, abs(d))
                big_v = max(big_v, abs(vm[2 + j]))
                big_w = max(big_w, abs(wm[j]))
            floor = max(floor, big_v + big_w / h)
            # Absolute at small states: as the run settles, |v|, |a| and |w| decay towards 0 and the
            # relative floor with them, while the rounding of the residual does not (it is set by the
            # positions theta ~ theta_d, r ~ r_d). The update then only has to move the positions
            # (by h upd) by less than NEWTON_RTOL Q_ABS (1 + |q|), far below any physical scale.
            floor = max(floor, Q_ABS * (1.0 + max(abs(ym[0]), abs(ym[1]))) / h)
            err = upd / floor
            if not np.isfinite(err):  # the midpoint state became non-finite: the run diverged
                return NON_FINITE, step, sample_index, 0
            # Simplified Newton converges linearly: the error left after this update is about
            # eta err with eta = rate / (1 - rate), the rate measured from successive updates
            # (Hairer & Wanner, Solving ODEs II, IV.8); the first update uses the last step's rate.
            if it > 0:
                rate = err / prev_err
                if err <= NEWTON_RTOL:  # at the rounding floor, whatever the ratio says
                    converged = True
                    break
                if rate >= 1.0:  # not contracting
                    if err > 1e-3:
                        break
                else:
                    # Floored: a second update at the rounding floor says nothing of the rate.
                    stats[1] = min(max(rate, RATE_FLOOR), 0.9)
            eta = stats[1] / (1.0 - stats[1])
            if eta * err <= NEWTON_RTOL:
                converged = True
                break
            prev_err = err
        if not converged:  # the iteration failed; the state is still the finite one of the last step
            return NEWTON_FAILED, step, sample_index, 0
        # y_{n+1} = 2 y_m - y_n, with the midpoint of the final rates.
        total = 0.0
        for i in range(n + 2):
            qm = y[i] + h * vm[i]
            y[i] = 2.0 * qm - y[i]
            y[iv + i] = 2.0 * vm[i] - v0[i]
            total += y[i] + y[iv + i]
        # z_m = z_n + h e(q_m) with the final q_m = (q_n + q_{n+1}) / 2.
        z_rates = (y[0] - h * vm[0] - thd, y[1] - h * vm[1] - rd, y[1 + n] - h * vm[2 + n - 1])
        if noise is not None:  # the measured errors
            z_rates = (z_rates[0] + xi_1, z_rates[1] + xi_2, z_rates[2] + xi_3)
        for i in range(3):
            y[iz + i] += dt * z_rates[i]
            total += y[iz + i]
        if kv != 0.0 and size > iz + 3:  # the dissipated work: dt times the power at the midpoint rates
            fd.apply_stiffness(vm[2 : 2 + n], dx, kappa, khat_v)
            power = 0.0
            for j in range(n):
                power += kv * vm[2 + j] * khat_v[j]
            y[iz + 3] += dt * power
            total += y[iz + 3]
        if not np.isfinite(total):
            return NON_FINITE, step + 1, sample_index, 0
        t1 = (step0 + step + 1) * dt
        lam1, lam2, lam3 = _bounds(t1, k)
        monitor_funnels(t1, y[0] - thd, y[1] - rd, y[1 + n], lam1, lam2, lam3, crossed)
        if noise is not None:  # the next step's measurements: the sample's inputs and the law's breach test
            _law_measured(case, t1, y, n, w0, k, weights, kappa, f_w, noise, step0 + step + 1, True, y_meas, dw,
                          khat_n)
        if sample_index < states.shape[0] and (step0 + step + 1) % every == 0:
            for i in range(size):
                states[sample_index, i] = y[i]
            if noise is None:
                tau, u_m, u_L, breach = _law(case, t1, y, n, w0, k, weights, kappa, f_w)
            else:
                tau, u_m, u_L, breach = _law_measured(case, t1, y, n, w0, k, weights, kappa, f_w, noise,
                                                      step0 + step + 1, True, y_meas, dw, khat_n)
            inputs[sample_index, 0] = tau
            inputs[sample_index, 1] = u_m
            inputs[sample_index, 2] = u_L
            sample_index += 1
        if noise is None:
            breach = _funnel_breach(case, t1, y, n, k)
        else:
            breach = _funnel_breach(case, t1, y_meas, n, k)
        if breach != 0:
            return FUNNEL_BREACH, step + 1, sample_index, breach
    return COMPLETED, n_steps, sample_index, 0


# ------------------------------------------------------------------ set-up


def _probe_jacobians(code, y, t, n, w0, k, weights):
    """Banded Jacobians of the link forces: K = -df_w/dw (5 diagonals), C = -df_w/dw_t, and the border's.

    Probed from the law itself (:func:`_law`) by coloured central
    differences: columns five apart never share a row of a 5-diagonal
    matrix. The laws are affine in w and w_t apart from the proposed law's
    Pi(e3, lambda3) at the tip, so the probe is exact up to rounding for the
    stiff part. Returns (K band, C band, (k00, c00, k11, c11)).
    """
    kappa = np.zeros(n + 1)
    base = y.copy()
    iv = 4 + n

    def forces(state):
        f = np.zeros(n)
        tau, u_m, _, breach = _law(code, t, state, n, w0, k, weights, kappa, f)
        return f, tau, u_m, breach

    Kb = np.zeros((5, n))
    Cb = np.zeros((5, n))
    scale_w = 1e-7 * max(1.0, float(np.max(np.abs(base[2 : 2 + n]), initial=0.0)) / 1e-3)
    for offset, band in ((2, Kb), (iv, Cb)):
        eps = scale_w if offset == 2 else 1e-5
        for color in range(5):
            cols = np.arange(color, n, 5)
            plus = base.copy()
            minus = base.copy()
            plus[offset + cols] += eps
            minus[offset + cols] -= eps
            fp, _, _, bp = forces(plus)
            fm, _, _, bm = forces(minus)
            if bp or bm:
                continue
            diff = -(fp - fm) / (2 * eps)
            for col in cols:
                for row in range(max(0, col - 2), min(n, col + 3)):
                    band[col - row + 2, row] = diff[row]
    border = []
    for index, eps, which in ((0, 1e-7, 1), (2 + n, 1e-5, 1), (1, 1e-7, 2), (3 + n, 1e-5, 2)):
        plus = base.copy()
        minus = base.copy()
        plus[index] += eps
        minus[index] -= eps
        _, tp, up, bp = forces(plus)
        _, tm, um, bm = forces(minus)
        if bp or bm:
            border.append(0.0)
            continue
        border.append(-((tp - tm) if which == 1 else (up - um)) / (2 * eps))
    return Kb, Cb, tuple(max(0.0, b) for b in border)


class ImplicitStepper(Stepper):
    """The implicit midpoint integrator of one run: set-up once, then :meth:`march` in chunks.

    The ``implicit`` entry of :data:`vfm_analysis.simulation.steppers.METHODS` (its interface, :class:`Stepper`).

    Parameters
    ----------
    code : int
        Case code (:data:`laws.CASES`).
    grid : fd.Grid
    dt : float
        Time step [s].
    w0 : ndarray (N,)
        Initial deflection [m] (Case 2's integral term).
    k : ndarray
        Packed constants (:func:`laws.pack_constants`).
    y : ndarray
        Initial state; the Jacobians are probed there, at t = 0.
    sensors : NoiseSource, optional
        The run's sensor noise (:mod:`vfm_analysis.simulation.sensing`; None: the law sees the exact state).
    """

    def __init__(self, code, grid, dt, w0, k, y, sensors=None):
        n = grid.intervals
        self.code = int(code)
        self.grid = grid
        self.dt = float(dt)
        self.w0 = w0
        self.k = k
        self.sensors = sensors
        h = 0.5 * self.dt
        Kb, Cb, (k00, c00, k11, c11) = _probe_jacobians(self.code, y, 0.0, n, w0, k, grid.weights)
        # Kelvin-Voigt damping of the short-circuit link (a plant property, as in the RK4 kernel): its
        # exact Jacobian joins the law's damping band.
        self.kv = float(k[layout.K_ETA] * k[layout.K_EIEFF])
        Cb = Cb + self.kv * _stiffness_band(n, grid.dx)
        lu = h * Cb + h * h * Kb
        lu[2] += grid.masses
        if not _band_factor(lu):
            raise ValueError(f"dt = {dt:g} s: the implicit step's link matrix is singular")
        lu = _band_split(lu)
        mx = grid.masses * grid.nodes
        x1 = mx.copy()
        _band_solve(lu, x1)
        x2 = grid.masses.copy()
        _band_solve(lu, x2)
        self.lu, self.x1, self.x2 = lu, x1, x2
        self.border = np.array([h * c00 + h * h * k00, h * c11 + h * h * k11,
                                mx @ x1, mx @ x2, grid.masses @ x1, grid.masses @ x2])
        self.accel = np.zeros(2 * (n + 2))  # the last two steps' midpoint accelerations
        self.stats = np.array([0.0, 0.5])  # Newton iterations so far, the last measured contraction rate
        # The first guess of the first step: the accelerations at the initial state.
        f_w = np.zeros(n)
        tau, u_m, _, breach = _law(self.code, 0.0, y, n, w0, k, grid.weights, np.zeros(n + 1), f_w)
        if breach == 0:
            w_tt = np.zeros(n)
            th, rr = fd.accelerations(np.sin(y[0]), np.cos(y[0]), y[2 + n], y[2 : 2 + n], y[4 + n : 4 + 2 * n],
                                      tau, u_m, f_w, grid.masses, grid.nodes, k[laws.K_IH],
                                      k[laws.K_MTOT], k[laws.K_S1], k[laws.K_G], w_tt)
            if np.all(np.isfinite(w_tt)) and np.isfinite(th) and np.isfinite(rr):
                self.accel[:] = np.tile(np.concatenate([[th, rr], w_tt]), 2)

        # Load (or compile) the time loop now, outside the run's timing: a call of no steps.
        self.march(y.copy(), 0, 0, 1, np.zeros((0, y.size)), np.zeros((0, 3)), 0, np.full(3, np.nan))

    cost_per_step = COST_PER_STEP

    def evaluate(self, y, t=0.0):
        """The law's inputs (tau, u_m, u_L) at (t, y) and its breach index (0 inside the funnels).

        Parameters
        ----------
        y : ndarray
            A state of the run's layout.
        t : float
            The time [s] (the law's bounds and, with sensor noise, the step whose noise it sees).

        Returns
        -------
        (ndarray (3,), int)
            tau [N m], u_m [N], u_L [N] (zeros at a breach), and the breach index.
        """
        n = self.grid.intervals
        if self.sensors is None:
            tau, u_m, u_L, breach = _law(self.code, float(t), y, n, self.w0, self.k, self.grid.weights,
                                         np.zeros(n + 1), np.zeros(n))
        else:  # the measurements of the step at t
            step = int(round(float(t) / self.dt))
            tau, u_m, u_L, breach = _law_measured(self.code, float(t), y, n, self.w0, self.k, self.grid.weights,
                                                  np.zeros(n + 1), np.zeros(n), self.sensors.kernel_argument(step, 0),
                                                  step, True, np.empty(y.size), np.empty(n), np.empty(n))
        if breach:
            return np.zeros(3), int(breach)
        return np.array([tau, u_m, u_L]), 0

    def march(self, y, step0, n_steps, every, states, inputs, sample_index, crossed):
        """Up to ``n_steps`` implicit midpoint steps in place (see :meth:`Stepper.march`).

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
            (status code of :data:`~vfm_analysis.simulation.kernel.STATUS_OF`, steps taken, next sample row,
            breach index).
        """
        g = self.grid
        if self.sensors is None:
            return _march_implicit(self.code, y, step0, self.dt, n_steps, every, g.intervals, self.w0, self.k,
                                   g.nodes, g.weights, g.masses, states, inputs, sample_index, crossed,
                                   self.lu, self.x1, self.x2, self.border, self.accel, self.stats, self.kv)
        # With sensor noise: marches whose noise tables stay small (the run does not depend on the split).
        done, most = 0, self.sensors.max_steps()
        while True:
            todo = min(most, n_steps - done)
            status, taken, sample_index, breach = _march_implicit(
                self.code, y, step0 + done, self.dt, todo, every, g.intervals, self.w0, self.k, g.nodes, g.weights,
                g.masses, states, inputs, sample_index, crossed, self.lu, self.x1, self.x2, self.border, self.accel,
                self.stats, self.kv, self.sensors.kernel_argument(step0 + done, todo))
            done += taken
            if status != 0 or done >= n_steps:
                return status, done, sample_index, breach
