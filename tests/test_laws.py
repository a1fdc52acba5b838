"""Prescribed-performance tools: (16), (18)-(22) and the Pi term."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vfm_analysis.controllers import laws


@settings(max_examples=200, deadline=None)
@given(lam=st.floats(1e-6, 10.0), frac=st.floats(-0.999999, 0.999999))
def test_transformation_inverts(lam, frac):
    e = frac * lam
    eps = laws.transform(e, lam)
    assert np.isfinite(eps)
    assert laws.untransform(eps, lam) == pytest.approx(e, rel=1e-9, abs=1e-15 * lam)


@settings(max_examples=100, deadline=None)
@given(lam=st.floats(1e-3, 10.0), a=st.floats(-0.99, 0.99), b=st.floats(-0.99, 0.99))
def test_transformation_is_odd_and_increasing(lam, a, b):
    # Strictly increasing as a real function; in floating point only for arguments that differ by more
    # than rounding (hypothesis found a = 0, b = 5e-324: b * lam underflows to 0, the same argument).
    assume(b - a > 1e-9)
    assert laws.transform(-a * lam, lam) == pytest.approx(-laws.transform(a * lam, lam))
    assert laws.transform(a * lam, lam) < laws.transform(b * lam, lam)


@settings(max_examples=100, deadline=None)
@given(lam0=st.floats(0.01, 5.0), ratio=st.floats(0.001, 0.99), rate=st.floats(0.01, 10.0),
       t=st.floats(0.0, 50.0))
def test_performance_function_properties(lam0, ratio, rate, t):
    laminf = ratio * lam0
    lam, lam_t = laws.performance(t, lam0, laminf, rate)
    # Between lambda_inf and lambda_0 (up to rounding of the sum).
    assert laminf * (1 - 1e-12) <= lam <= lam0 * (1 + 1e-12)
    assert lam_t <= 0.0
    assert laws.performance(0.0, lam0, laminf, rate)[0] == pytest.approx(lam0)
    # lambda_t is the derivative of lambda (central difference, independent of the formula).
    h = 1e-6
    t0 = max(t - h, 0.0)
    upper, lower = laws.performance(t + h, lam0, laminf, rate)[0], laws.performance(t0, lam0, laminf, rate)[0]
    numeric = (upper - lower) / (t + h - t0)
    assert lam_t == pytest.approx(numeric, rel=1e-4, abs=1e-9)


def test_transform_rate_is_the_time_derivative():
    lam = lambda t: 0.3 * np.exp(-2 * t) + 0.1  # noqa: E731
    e = lambda t: 0.2 * np.sin(t)  # noqa: E731
    t, h = 0.4, 1e-6
    numeric = (laws.transform(e(t + h), lam(t + h)) - laws.transform(e(t - h), lam(t - h))) / (2 * h)
    analytic = laws.transform_rate(e(t), 0.2 * np.cos(t), lam(t), -0.6 * np.exp(-2 * t))
    assert analytic == pytest.approx(numeric, rel=1e-7)


@settings(max_examples=50, deadline=None)
@given(lam=st.floats(1e-4, 1.0))
def test_pi_term_linearises_to_minus_two_lambda(lam):
    e = 1e-5 * lam
    assert laws.pi_term(e, lam) / e == pytest.approx(-2.0 * lam, rel=1e-6)
    assert laws.pi_term(0.0, lam) == 0.0


@settings(max_examples=25, deadline=None)
@given(case=st.sampled_from(["open", "pid", "proposed"]), seed=st.integers(0, 10_000),
       t=st.floats(0.0, 3.0))
def test_fused_kernel_equals_the_reference_laws_and_solve(case, seed, t):
    """simulate's fused right-hand side against laws.law_inputs composed with fd.accelerations."""
    from vfm_analysis import paper
    from vfm_analysis.model import fd
    from vfm_analysis.simulation.kernel import _derivative

    p = paper()
    grid = fd.Grid.make(p.plant, 8)
    n = grid.intervals
    rng = np.random.default_rng(seed)
    # Errors inside their funnels at time t, where the proposed law is defined.
    lam = [laws.performance(t, *b)[0] for b in p.performance.bounds()]
    theta = p.setpoint.theta_d + rng.uniform(-0.8, 0.8) * lam[0]
    r = p.setpoint.r_d + rng.uniform(-0.8, 0.8) * lam[1]
    w = fd.static_tip_shape(grid.nodes, p.plant.L) * rng.uniform(-0.8, 0.8) * lam[2]
    w = w + 1e-7 * lam[2] * rng.standard_normal(n)
    theta_t, r_t = rng.standard_normal(2)
    w_t = 1e-3 * rng.standard_normal(n)
    z = rng.standard_normal(3)
    y = np.concatenate([[theta, r], w, [theta_t, r_t], w_t, z])
    k = laws.pack_constants(p, grid)
    w0 = np.zeros(n)
    code = laws.CASES[case]

    dy = np.zeros_like(y)
    fused_inputs = np.zeros(3)
    assert _derivative(code, t, y, dy, n, w0, k, grid.nodes, grid.weights, grid.masses,
                       np.zeros(n + 1), np.zeros(n), fused_inputs) == 0

    f_w = np.zeros(n)
    tau, u_m, u_L, breach = laws.law_inputs(code, t, theta, r, w, theta_t, r_t, w_t, z, w0, k, grid.weights,
                                            np.zeros(n + 1), f_w)
    assert breach == 0
    w_tt = np.zeros(n)
    m_tot = p.plant.m + p.plant.M + p.plant.rho * p.plant.L
    th_tt, r_tt = fd.accelerations(np.sin(theta), np.cos(theta), theta_t, w, w_t, tau, u_m, f_w, grid.masses,
                                   grid.nodes, p.plant.I_h, m_tot, grid.first_moment, p.plant.g, w_tt)
    assert np.allclose(fused_inputs, [tau, u_m, u_L], rtol=1e-10, atol=1e-12)
    expected = np.concatenate([[theta_t, r_t], w_t, [th_tt, r_tt], w_tt,
                               [theta - p.setpoint.theta_d, r - p.setpoint.r_d, w[-1]]])
    assert np.allclose(dy, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
@pytest.mark.parametrize("seed", [0, 1])
def test_each_law_force_function_gives_the_reference_laws_forces(case, seed):
    """The compiled force function a law supplies to its march (kernel.FORCES) against laws.law_inputs.

    Its coefficients make the nodal forces -EI_x Khat w - nu (a_w w + a_v w_t + a_i (w - w0) - a_0) plus the tip
    force, and its point inputs are the law's without the gravity torque the march adds: both must be the
    reference law's, written separately.
    """
    from vfm_analysis import paper
    from vfm_analysis.model import fd
    from vfm_analysis.simulation import kernel

    p = paper().replace(controller={"c2_tip_ratio": 1.3})  # also the tip term beyond c2 w_xx
    grid = fd.Grid.make(p.plant, 8)
    n, t = grid.intervals, 0.3
    rng = np.random.default_rng(seed)
    lam = [laws.performance(t, *b)[0] for b in p.performance.bounds()]
    theta = p.setpoint.theta_d + rng.uniform(-0.8, 0.8) * lam[0]
    r = p.setpoint.r_d + rng.uniform(-0.8, 0.8) * lam[1]
    w = fd.static_tip_shape(grid.nodes, p.plant.L) * rng.uniform(-0.8, 0.8) * lam[2] + 1e-7 * rng.standard_normal(n)
    theta_t, r_t = rng.standard_normal(2)
    w_t, z, w0 = 1e-3 * rng.standard_normal(n), rng.standard_normal(3), 1e-4 * rng.standard_normal(n)
    k = laws.pack_constants(p, grid)
    f_ref = np.zeros(n)
    tau, u_m, u_L, breach = laws.law_inputs(laws.CASES[case], t, theta, r, w, theta_t, r_t, w_t, z, w0, k,
                                            grid.weights, np.zeros(n + 1), f_ref)
    assert breach == 0
    c = np.cos(theta)
    g_law, rho, M = k[laws.K_G_LAW], k[laws.K_RHO], k[laws.K_M]
    inv = 1.0 / grid.dx**2
    out = kernel.FORCES[laws.CASES[case]](
        k, theta - p.setpoint.theta_d, r - p.setpoint.r_d, w[-1], theta_t, r_t, w_t[-1], *z, *lam, c, g_law * c,
        w[-1], w[-2], w[-3], inv, grid.dx, k[laws.K_PIEZO_RATIO], k[laws.K_TIP_EXTRA], g_law, rho, M)
    got_breach, stiffness, a_w, a_v, a_i, a_0, f_tau, f_um, f_uL, tip = out
    khat = np.zeros(n)
    fd.apply_stiffness(w, grid.dx, np.zeros(n + 1), khat)
    f = -stiffness * khat - grid.weights * (a_w * w + a_v * w_t + a_i * (w - w0) - a_0)
    f[-1] += tip
    scale = np.max(np.abs(f_ref))
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12 * scale)
    gravity = 0.0 if case == "open" else g_law * (k[laws.K_S1_LAW] * c - np.sin(theta) * (
        M * w[-1] + rho * grid.weights @ w))
    assert got_breach == 0
    np.testing.assert_allclose([f_tau + gravity, f_um, f_uL], [tau, u_m, u_L], rtol=1e-12, atol=1e-12)


def test_the_proposed_force_function_stops_outside_its_funnels():
    from vfm_analysis.simulation import kernel

    k = np.zeros(200)
    lam = (0.1, 0.2, 0.3)
    for i, errors in enumerate([(0.1, 0.0, 0.0), (0.0, -0.2, 0.0), (0.0, 0.0, 0.35)], start=1):
        out = kernel.FORCES[laws.CASES["proposed"]](k, *errors, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *lam, 1.0, 9.8, 0.0,
                                                    0.0, 0.0, 1.0, 0.1, 1.0, 0.0, 9.8, 0.2, 0.1)
        assert out[0] == i and out[6:9] == (0.0, 0.0, 0.0)


def test_each_law_march_is_loaded_from_numba_disk_cache_in_a_new_process():
    """One march per law, built by one factory: a second process loads each from the disk cache.

    (Closures and jitted functions passed as arguments were compiled anew in every process.)
    """
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = ("from vfm_analysis import simulate, paper\n"
            "for case in ('open', 'pid', 'proposed'):\n    simulate(case, paper(), t_end=0.001)\n")
    env = dict(os.environ, NUMBA_DEBUG_CACHE="1", PYTHONPATH=str(root))
    runs = [subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True,
                           timeout=900) for _ in range(2)]
    assert all(run.returncode == 0 for run in runs), runs[-1].stderr[-2000:]
    second = runs[1].stdout + runs[1].stderr
    for name in ("_march_open", "_march_pid", "_march_proposed"):
        assert f"kernel.{name}-" in second and "data loaded" in second, name
        saved = [line for line in second.splitlines() if "data saved" in line and f"kernel.{name}-" in line]
        assert not saved, saved
