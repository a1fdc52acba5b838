"""Derived quantities against independent computations.

Each quantity the reports conclude from (the piezo voltage, the Lyapunov
function V term by term, the kinetic energy, the patch averages of the
spillover study, its observation measure) is checked against a separately
written computation: the physics it must satisfy, a closed form, or an
independent quadrature. Tolerances are derived in the comments; each test
was checked to fail with the bug named in its docstring planted.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from vfm_analysis.controllers import laws
from vfm_analysis.model import fd
from vfm_analysis.model.params import paper
from vfm_analysis.simulation import observables

P = paper()
PL = P.plant
N = 40  # grid of the quadrature tests: dx = L/40 = 0.015 m
GRID = fd.Grid.make(PL, N)
L = PL.L
# The static tip shape phi = (3 L x^2 - x^3) / (2 L^3): phi(0) = phi'(0) = 0 and phi''(L) = 0,
# so the scheme's boundary stencils (mirror ghost at the clamp, kappa_N = 0) are consistent with it.
PHI = Polynomial([0.0, 0.0, 3.0 * L, -1.0]) / (2.0 * L**3)


def _trapezoid_bound(f: Polynomial, dx: float) -> float:
    """|error| of the composite trapezoidal rule for int_0^L f: L dx^2 / 12 max|f''| (the classical bound)."""
    xs = np.linspace(0.0, L, 2001)
    return L * dx**2 / 12.0 * float(np.max(np.abs(f.deriv(2)(xs))))


def _second_difference(v: np.ndarray, dx: float) -> np.ndarray:
    """(v[j-1] - 2 v[j] + v[j+1]) / dx^2 at the interior points, along the last axis."""
    return (v[..., :-2] - 2.0 * v[..., 1:-1] + v[..., 2:]) / dx**2


# ---------------------------------------------------------------- the voltage


@pytest.mark.parametrize("theta", [0.0, 0.2, 1.1])
def test_voltage_gravity_term_cancels_the_links_weight(theta):
    """Planted bug caught: the gravity sign of the voltage (26) (+ g rho c1 x^2 c / 2)."""
    # With w = w_t = 0 the law leaves only its gravity term; in (11) the piezo load
    # (b h_L/beta_L) v_xx must cancel the link's weight g rho cos(theta) (model.md 4).
    # v is quadratic in x, so its second difference is exact up to rounding: |v| <= 40 V,
    # 4 eps |v| / dx^2 ~ 2e-10 V/m^2 against g rho c1 ~ 1e3 V/m^2.
    zero = np.zeros((1, N + 1))
    for case in ("proposed", "pid"):
        v = observables.voltage(case, P, GRID, np.array([theta]), zero, zero)[0]
        load = PL.piezo_gain * _second_difference(v, GRID.dx)
        np.testing.assert_allclose(load, -PL.g * PL.rho * np.cos(theta), rtol=1e-9, err_msg=case)
    # The clamp carries no voltage, and at the tip v = -g rho c1 L^2 cos/2 (closed form).
    v = observables.voltage("proposed", P, GRID, np.array([theta]), zero, zero)[0]
    assert v[0] == 0.0
    assert v[-1] == pytest.approx(-PL.g * PL.rho * PL.c1 * L**2 * np.cos(theta) / 2.0, rel=1e-12)


def _piezo_force(case, theta, w, w_t, w0):
    """Generalised piezo forces on the link nodes from laws.law_inputs: the link force minus the elastic
    part (EI_eff Khat w) and minus the tip force u_L."""
    k = laws.pack_constants(P, GRID)
    kappa = np.zeros(N + 1)
    f_w = np.zeros(N)
    _, _, u_L, breach = laws.law_inputs(laws.CASES[case], 0.0, theta, P.setpoint.r_d, w, 0.0, 0.0, w_t,
                                        np.zeros(3), w0, k, GRID.weights, kappa, f_w)
    assert breach == 0
    elastic = -PL.EI_eff * (fd.stiffness_matrix(GRID) @ w)
    force = f_w - elastic
    force[-1] -= u_L
    return force


@pytest.mark.parametrize("case", ["proposed", "pid"])
def test_voltage_agrees_with_the_kernels_piezo_force(case):
    """Planted bug caught: the gravity sign of the voltage; a gain of (26)/(65) mis-typed in the voltage."""
    # The voltage acts on the link only through -(b h_L/beta_L) v_xx weighted by the quadrature
    # weights (laws module docstring). Evaluate v from observables.voltage on a smooth state and
    # difference it twice; compare with the force the control law applies.
    theta = P.setpoint.theta_d + 0.01
    a, b = 2e-3, -1e-3
    w_x = a * PHI(GRID.x)  # includes the clamp column
    w_t_x = b * PHI(GRID.x)
    w0_x = 0.5 * w_x
    v = observables.voltage(case, P, GRID, np.array([theta, theta]), np.vstack([w0_x, w_x]),
                            np.vstack([np.zeros(N + 1), w_t_x]))[1]
    from_voltage = -PL.piezo_gain * GRID.weights[:-1] * _second_difference(v, GRID.dx)
    force = _piezo_force(case, theta, w_x[1:], w_t_x[1:], w0_x[1:])
    if case == "proposed":
        # The curvature part c2 w_xx of (26) with (38) is -(h_L^2/beta_L) Khat w (the softening cancels);
        # its v_xx = c2 w_xxxx vanishes for the cubic phi, but the scheme's Khat w does not near the clamp.
        force = force + PL.h_L**2 / PL.beta_L * (fd.stiffness_matrix(GRID) @ w_x[1:])
    # Interior nodes 1..N-1 (the tip carries the boundary law (38) instead). The double integral is
    # the trapezoidal rule applied twice: exact for the gravity term (quadratic), and for a cubic w
    # its second difference differs from w by at most dx^2/12 max|w''| = dx^2/12 * 3/L^2 * |a| (per
    # unit gain); times the largest gain (20) and c1 (250), times pg and dx: tol below.
    # For Case 3 node x_1 is left out: the second difference of c2 w_xx there reaches the mirror-ghost
    # curvature kappa_0 of the clamp, which the weak form (Khat) treats as a half cell instead.
    gain = 20.0 * PL.c1 * max(abs(a), abs(b))
    tol = PL.piezo_gain * GRID.dx * gain * GRID.dx**2 / 12.0 * 3.0 / L**2 * 4.0  # 4: II twice, w and w_t
    first = 1 if case == "proposed" else 0
    np.testing.assert_allclose(from_voltage[first:], force[first:-1], rtol=0, atol=tol)
    assert np.max(np.abs(force[:-1])) > 1e3 * tol  # the comparison is not trivially small


# ---------------------------------------------------------------- energies and V


def _kinetic_reference(w_t_poly: Polynomial, theta_t: float, r_t: float, theta: float, w_poly: Polynomial):
    """E_k of (5) by exact polynomial integration: P = (r + x c - w s, x s + w c) (model.md 3)."""
    s, c = np.sin(theta), np.cos(theta)
    x = Polynomial([0.0, 1.0])
    # P_t = (r_t - (x s + w c) theta_t - w_t s, (x c - w s) theta_t + w_t c)
    px = r_t - (x * s + w_poly * c) * theta_t - w_t_poly * s
    py = (x * c - w_poly * s) * theta_t + w_t_poly * c
    integrand = px**2 + py**2
    link = PL.rho * (integrand.integ()(L) - integrand.integ()(0.0))
    tip = PL.M * integrand(L)
    return 0.5 * PL.I_h * theta_t**2 + 0.5 * link + 0.5 * tip + 0.5 * PL.m * r_t**2, integrand


def test_kinetic_energy_against_the_continuous_integral():
    """Planted bugs caught: a dropped coupling term of E_k, a wrong tip mass in the grid's masses."""
    theta, theta_t, r_t = 0.3, 0.7, -0.4
    w_poly, w_t_poly = 3e-3 * PHI, -0.05 * PHI
    expected, integrand = _kinetic_reference(w_t_poly, theta_t, r_t, theta, w_poly)
    got = fd.kinetic_energy(GRID, PL, theta, w_poly(GRID.nodes), theta_t, r_t, w_t_poly(GRID.nodes))
    # The grid's masses are the trapezoidal rule (rho dx, ..., rho dx/2) plus M at the tip; the
    # cart's share rho L r_t^2 is exact (m_tot). The remaining error is the trapezoidal rule's.
    tol = 0.5 * PL.rho * _trapezoid_bound(integrand, GRID.dx)
    assert abs(got - expected) <= tol
    assert tol < 1e-3 * abs(expected)


def _lyapunov(theta, r, w_poly, w_t_poly, theta_t, r_t, t):
    w = np.atleast_2d(w_poly(GRID.nodes))
    w_t = np.atleast_2d(w_t_poly(GRID.nodes))
    return float(observables.lyapunov(P, GRID, np.array([t]), np.array([theta]), np.array([r]), w,
                                      np.array([theta_t]), np.array([r_t]), w_t)[0])


def _v3_reference(e, bound, t):
    """One term of V3 (30) with lambda of (16) and eps = 1/2 ln((lambda + e)/(lambda - e)) (21), written out."""
    lam0, laminf, rate = bound
    lam = (lam0 - laminf) * np.exp(-rate * t) + laminf
    eps = 0.5 * np.log((lam + e) / (lam - e))
    return 0.5 * (lam**2 - e**2) * e * eps + 0.5 * e**2 * lam


def test_lyapunov_rigid_terms_exactly():
    """Planted bugs caught: a dropped term of V3; kp_i e_i^2/2 of V2 with a wrong gain."""
    # w = 0 and all rates 0: V1 = 0 and V = sum kp_i e_i^2/2 + V3 exactly (no quadrature); rtol 1e-12
    # is a few hundred ulps of sums of O(1e-3) terms.
    g = P.proposed
    t = 0.25
    e1, e2 = 0.05, -0.12
    got = _lyapunov(P.setpoint.theta_d + e1, P.setpoint.r_d + e2, Polynomial([0.0]), Polynomial([0.0]),
                    0.0, 0.0, t)
    bounds = P.performance.bounds()
    expected = (0.5 * g.kp1 * e1**2 + 0.5 * g.kp2 * e2**2
                + _v3_reference(e1, bounds[0], t) + _v3_reference(e2, bounds[1], t))
    assert got == pytest.approx(expected, rel=1e-12)
    # Each V3 term is a sizeable share of V, so dropping either of its two parts shows.
    assert _v3_reference(e2, bounds[1], t) > 0.01 * expected


def test_lyapunov_link_terms_against_independent_quadrature():
    """Planted bugs caught: EI_eff for EI in V1; kp4/2 int w^2 dropped from V2; e3 = w(L) mis-indexed."""
    g = P.proposed
    t = 0.0  # e3 = A must lie inside lambda3(t): lambda3(0) = 2e-3 m
    A, B = 1.5e-3, -0.02
    w_poly, w_t_poly = A * PHI, B * PHI
    theta, r = P.setpoint.theta_d, P.setpoint.r_d
    got = _lyapunov(theta, r, w_poly, w_t_poly, 0.0, 0.0, t)
    kinetic, k_integrand = _kinetic_reference(w_t_poly, 0.0, 0.0, theta, w_poly)
    curvature_sq = w_poly.deriv(2) ** 2
    elastic = 0.5 * PL.EI * (curvature_sq.integ()(L) - curvature_sq.integ()(0.0))  # EI/2 int w_xx^2, (27)
    w_sq = w_poly**2
    spring = 0.5 * g.kp4 * (w_sq.integ()(L) - w_sq.integ()(0.0))
    e3 = A  # phi(L) = 1
    expected = kinetic + elastic + 0.5 * g.kp3 * e3**2 + spring + _v3_reference(e3, P.performance.bounds()[2], t)
    # Tolerance: the scheme's int w_xx^2 is the trapezoidal rule on the nodal curvatures with the
    # mirror ghost at the clamp, where kappa_0 = 2 w_1/dx^2 = (3L - dx)/L^3 A against 3A/L^2: a half
    # cell of error 2 kappa dkappa dx/2 = 3 A^2 dx^2/L^5; plus the trapezoidal bounds of the three
    # integrals (link kinetic energy, int w_xx^2, int w^2).
    tol = (0.5 * PL.EI * (3.0 * A**2 * GRID.dx**2 / L**5 + _trapezoid_bound(curvature_sq, GRID.dx))
           + 0.5 * PL.rho * _trapezoid_bound(k_integrand, GRID.dx)
           + 0.5 * g.kp4 * _trapezoid_bound(w_sq, GRID.dx))
    assert abs(got - expected) <= tol
    # The EI - EI_eff difference of V1 is far above the tolerance, so EI_eff in V1 would fail.
    assert (PL.EI - PL.EI_eff) / PL.EI * elastic > 10 * tol
    assert 0.5 * g.kp4 * (w_sq.integ()(L)) > 10 * tol


def test_potential_energy_uses_eieff_and_gravity():
    """Planted bugs caught: EI for EI_eff in E_p, the gravity potential's sign."""
    theta = 0.4
    A = 2e-3
    got = float(fd.potential_energy(GRID, PL, theta, A * PHI(GRID.nodes)))
    curvature_sq = (A * PHI).deriv(2) ** 2
    elastic = 0.5 * PL.EI_eff * (curvature_sq.integ()(L))
    # Gravity: g (rho int P_y + M P_y(L)) with P_y = x sin + w cos; int x = L^2/2 exactly (trapezoid
    # is exact for linear), int phi by the trapezoidal rule (bound below).
    phi_int = PHI.integ()(L)
    gravity = PL.g * (np.sin(theta) * (PL.rho * L**2 / 2 + PL.M * L) + np.cos(theta) * A * (PL.rho * phi_int + PL.M))
    tol = (0.5 * PL.EI_eff * (3.0 * A**2 * GRID.dx**2 / L**5 + _trapezoid_bound(curvature_sq, GRID.dx))
           + PL.g * PL.rho * A * _trapezoid_bound(PHI, GRID.dx))
    assert abs(got - (elastic + gravity)) <= tol


# ---------------------------------------------------------------- the spillover study


@pytest.mark.parametrize("patches", [1, 2, 5])
def test_patch_averages_are_means_over_the_patch(patches):
    """Planted bug caught: the end weights of _patch_operators (dx for dx/2) or the patch length."""
    from vfm_analysis.spillover.models import _patch_operators

    grid = fd.Grid.make(PL, 20)
    average, spread = _patch_operators(grid, patches)
    # The trapezoidal mean of a linear function is its value at the patch's midpoint, exactly.
    f = 3.0 - 2.0 * grid.x
    width = L / patches
    mids = (np.arange(patches) + 0.5) * width
    np.testing.assert_allclose(average @ f, 3.0 - 2.0 * mids, rtol=1e-13)
    # Spreading gives every grid point its patch's value (shared end points the mean of two).
    np.testing.assert_allclose(spread @ np.ones(patches), np.ones(grid.intervals + 1), rtol=0, atol=1e-15)


def test_observation_spillover_counts_rates_with_the_modes_frequency():
    """Planted bug caught: the rate rows of the observation spillover (omega dropped, or the position rows twice).

    The measure is the signal-to-noise ratio of a free residual mode at the reference energy E_ref in
    the controller's measurements: mode k at energy E_ref is q(t) = a phi_k cos(omega t) with
    a = sqrt(2 E_ref) / omega (phi_k mass-normalised), seen as y(t) = a (C_pos phi cos - omega C_rate
    phi sin) / sigma; over one period 2 mean|y|^2 = a^2 (|C_pos phi|^2 + omega^2 |C_rate phi|^2) / sigma^2
    exactly (sampled uniformly, >= 3 points).
    """
    from vfm_analysis.spillover.models import REFERENCE_ENERGY, evaluate, modal_pd, plant_model

    design = plant_model("modal", 2)
    truth = plant_model("fd", 16)
    controller = modal_pd(design)
    ev = evaluate(controller, truth)
    C = controller.measurement(truth)
    sigma = np.ones(C.shape[0]) if controller.measurement_noise is None else controller.measurement_noise
    Cs = C / sigma[:, None]
    nq = truth.nq
    residual = np.arange(2 + controller.design_modes, nq)
    for k, omega, measured in zip(residual, ev.residual_frequencies, ev.observation_spillover):
        phi = truth.shapes[:, k]
        a = np.sqrt(2.0 * REFERENCE_ENERGY) / omega
        ts = np.arange(8) / 8 * 2 * np.pi / omega
        y = a * (np.outer(np.cos(omega * ts), Cs[:, :nq] @ phi)
                 - omega * np.outer(np.sin(omega * ts), Cs[:, nq:] @ phi))
        expected = np.sqrt(2.0 * np.mean(np.sum(y**2, axis=1)))
        assert measured == pytest.approx(expected, rel=1e-10)
    # The collocated filters see rates through the same rows: the rate part alone is a lower bound.
    rate_part = np.sqrt(2.0 * REFERENCE_ENERGY) * np.linalg.norm(Cs[:, nq:] @ truth.shapes[:, residual], axis=0)
    assert np.all(ev.observation_spillover >= rate_part * (1 - 1e-12))


# ---------------------------------------------------------------- the voltage in closed form


def _double_integral_poly(f: Polynomial) -> Polynomial:
    """int_0^x int_0^chi f exactly (both antiderivatives vanish at 0)."""
    return f.integ(2)


def _double_trapezoid_bound(f: Polynomial, dx: float) -> float:
    """Bound of the twice-applied cumulative trapezoidal rule on [0, L]: the inner rule's error is at
    most x dx^2/12 max|f''|, integrated over x it gives L^2/2 of that; the outer rule's own error is at
    most L dx^2/12 max|F''| with F' = f."""
    xs = np.linspace(0.0, L, 2001)
    return (L**2 / 2.0 * dx**2 / 12.0 * float(np.max(np.abs(f.deriv(2)(xs))))
            + L * dx**2 / 12.0 * float(np.max(np.abs(f.deriv(1)(xs)))))


@pytest.mark.parametrize("case, sign_choice", [("proposed", "compensating"), ("pid", "compensating"),
                                               ("pid", "as_printed")])
def test_voltage_against_its_closed_form(case, sign_choice):
    """Planted bugs caught: the sign of c2 w_xx in (26), a gain of (26)/(65), the PID gravity sign choice."""
    params = P.replace(choices={"pid_gravity_sign": sign_choice})
    theta = 0.3
    A = B = 1.5e-3
    w, w_t = A * PHI, B * PHI
    # Two samples: the first is the run's start w(x, 0) (the k12 term of (65) integrates w - w(x, 0)).
    w_rows = np.vstack([0.5 * w(GRID.x), w(GRID.x)])
    w_t_rows = np.vstack([np.zeros(N + 1), w_t(GRID.x)])
    v = observables.voltage(case, params, GRID, np.array([theta, theta]), w_rows, w_t_rows)[1]
    x = GRID.x
    gravity = PL.g * PL.rho * PL.c1 * x**2 * np.cos(theta) / 2.0
    if case == "proposed":
        g = params.proposed
        # (26): kp4 c1 II[w] + kd4 c1 II[w_t] - g rho c1 x^2 cos/2 + c2 w_xx
        expected = (g.kp4 * PL.c1 * _double_integral_poly(w)(x) + g.kd4 * PL.c1 * _double_integral_poly(w_t)(x)
                    - gravity + PL.c2 * w.deriv(2)(x))
        tol = (g.kp4 * PL.c1 * _double_trapezoid_bound(w, GRID.dx)
               + g.kd4 * PL.c1 * _double_trapezoid_bound(w_t, GRID.dx))
    else:
        k = params.pid
        sign = 1.0 if sign_choice == "compensating" else -1.0  # "as_printed" is the paper's "+" of (65)
        # (65): k10 II[w] + k11 II[w_t] + k12 II[w - w(x, 0)] -/+ g rho c1 x^2 cos/2
        expected = (k.k10 * _double_integral_poly(w)(x) + k.k11 * _double_integral_poly(w_t)(x)
                    + k.k12 * _double_integral_poly(0.5 * w)(x) - sign * gravity)
        tol = (k.k10 * _double_trapezoid_bound(w, GRID.dx) + k.k11 * _double_trapezoid_bound(w_t, GRID.dx)
               + k.k12 * _double_trapezoid_bound(0.5 * w, GRID.dx))
    # The clamp point is left out: the scheme's curvature there uses the mirror ghost ((3L - dx)/L^3 A,
    # not 3A/L^2); the nodal curvatures inside are exact for the cubic phi (central difference).
    np.testing.assert_allclose(v[1:], expected[1:], rtol=0, atol=tol + 1e-12 * np.max(np.abs(expected)))
    # The terms that a sign error would flip are far larger than the tolerance.
    assert PL.c2 * np.max(np.abs(w.deriv(2)(x))) > 100 * tol and np.max(gravity) > 100 * tol


@pytest.mark.parametrize("h_L", [2.0, 1.5])  # h_L = 2 makes h_L^2 = 2 h_L: a second value tells them apart
@pytest.mark.parametrize("sign_choice", ["compensating", "as_printed"])
@pytest.mark.parametrize("boundary", ["law38", "zero"])
def test_pid_choices_reach_the_control_law(sign_choice, boundary, h_L):
    """Planted bugs caught: the PID gravity sign or the boundary-voltage switch packed wrongly for the kernel;
    h_L^2/beta_L of (38) mis-typed; the set point theta_d not packed."""
    params = P.replace(choices={"pid_gravity_sign": sign_choice, "pid_boundary_voltage": boundary},
                       plant={"h_L": h_L})
    PL = params.plant  # noqa: N806 (this test's plant)
    theta = 0.3
    w = 1.5e-3 * PHI(GRID.nodes)
    k = laws.pack_constants(params, GRID)
    f_w = np.zeros(N)
    zeros = np.zeros(N)
    tau, _, u_L, _ = laws.law_inputs(laws.CASES["pid"], 0.0, theta, params.setpoint.r_d, w, 0.0, 0.0, zeros,
                                     np.zeros(3), w, k, GRID.weights, np.zeros(N + 1), f_w)
    # (62) at rest with no integral: -k1 e1 + g (S1 cos - sin (M w_L + rho int w)), S1 = rho L^2/2 + M L.
    gravity = PL.g * ((PL.rho * L**2 / 2 + PL.M * L) * np.cos(theta)
                      - np.sin(theta) * (PL.M * w[-1] + PL.rho * (GRID.weights @ w)))
    assert tau == pytest.approx(-params.pid.k1 * (theta - params.setpoint.theta_d) + gravity, rel=1e-12)
    elastic = PL.EI_eff * (fd.stiffness_matrix(GRID) @ w)
    piezo = f_w + elastic
    piezo[-1] -= u_L
    # Recovering the piezo part subtracts the elastic force again, computed here by another route
    # (a dense product, the kernel uses its band): each entry is a 5-point stencil with coefficients of
    # absolute sum 16/dx^3, so the two differ by rounding of up to a few eps EI_eff 16 max|w| / dx^3.
    atol = 16 * np.finfo(float).eps * PL.EI_eff * 16 * np.max(np.abs(w)) / GRID.dx**3
    # Interior nodes: -(b h_L/beta_L) weights v_xx with v_xx = k10 w -/+ g rho c1 cos (w_t = 0, w = w(x, 0)).
    sign = 1.0 if sign_choice == "compensating" else -1.0
    v_xx = params.pid.k10 * w - sign * PL.g * PL.rho * PL.c1 * np.cos(theta)
    np.testing.assert_allclose(piezo[:-1], -PL.piezo_gain * GRID.weights[:-1] * v_xx[:-1], rtol=1e-12, atol=atol)
    # The tip: the same distributed term plus, under (38), the force (h_L^2/beta_L) w_xxx(L) of v_x(L).
    tip = -PL.piezo_gain * GRID.weights[-1] * v_xx[-1]
    if boundary == "law38":
        tip += PL.h_L**2 / PL.beta_L * fd.tip_shear(w, GRID.dx)
    assert piezo[-1] == pytest.approx(tip, rel=1e-12, abs=atol)
    assert abs(PL.h_L**2 / PL.beta_L * fd.tip_shear(w, GRID.dx)) > 1e-3 * abs(tip)


# ---------------------------------------------------------------- V along a trajectory


def test_lyapunov_is_per_sample_and_undefined_outside_a_funnel():
    """Planted bugs caught: V summed over all samples; NaN not set where one error leaves its funnel."""
    t = np.array([0.0, 0.0, 0.0, 0.0])
    lam1 = float(laws.performance(0.0, *P.performance.bounds()[0])[0])
    e1 = np.array([0.01, 0.5, 0.01, lam1])  # sample 1 outside lambda1 = 0.4; sample 3 on the bound
    w = np.zeros((4, N))
    w[2] = 1.0e-3 * PHI(GRID.nodes)  # sample 2: only the link deflected (e3 inside lambda3(0) = 2e-3)
    zeros = np.zeros(4)
    V = observables.lyapunov(P, GRID, t, P.setpoint.theta_d + e1, P.setpoint.r_d + zeros, w, zeros, zeros,
                             np.zeros((4, N)))
    assert np.isnan(V[1]) and np.isnan(V[3]), V  # |e| >= lambda: (21) is undefined
    assert np.isfinite(V[0]) and np.isfinite(V[2])
    # Each sample is its own V: the first equals the single-sample value.
    single = observables.lyapunov(P, GRID, t[:1], P.setpoint.theta_d + e1[:1], P.setpoint.r_d + zeros[:1],
                                  w[:1], zeros[:1], zeros[:1], np.zeros((1, N)))
    assert V[0] == pytest.approx(single[0], rel=1e-14)
    assert V[2] > V[0] * 0 and V[2] != pytest.approx(V[0])


# ---------------------------------------------------------------- the continuous physics and the grid


@pytest.mark.parametrize("k", [1, 2, 3])
@pytest.mark.parametrize("derivative", [1, 2, 3])
def test_mode_shape_derivatives_are_derivatives(k, derivative):
    """Planted bug caught: a sign in the derivative table of mode_shape."""
    from vfm_analysis.model import physics

    x = np.linspace(0.1, 0.5, 9)
    h = 1e-5
    # Central difference of the (derivative - 1)-th derivative: error h^2/6 max|f'''| with
    # |f'''| <= beta^(derivative + 2) max|phi|; beta_3 L ~ 7.9, so beta^5 h^2 ~ 3e-1 * |phi|max.
    lower = physics.mode_shape(PL, k, np.concatenate([x - h, x + h]), derivative - 1)
    numeric = (lower[x.size:] - lower[:x.size]) / (2 * h)
    exact = physics.mode_shape(PL, k, x, derivative)
    beta = physics.frequency_roots(PL.M / (PL.rho * L), k)[-1] / L
    scale = np.max(np.abs(physics.mode_shape(PL, k, np.linspace(0, L, 200))))
    np.testing.assert_allclose(exact, numeric, rtol=0, atol=h**2 / 6 * beta ** (derivative + 2) * scale * 2
                               + 1e-9 * beta**derivative * scale)


def test_clamped_frequencies_scale_with_the_given_stiffness():
    """Planted bug caught: the EI argument of clamped_frequencies ignored."""
    from vfm_analysis.model import physics

    base = physics.clamped_frequencies(PL, 3)
    stiff = physics.clamped_frequencies(PL, 3, EI=PL.EI)
    # omega = beta^2 sqrt(EI/rho): the frequencies scale as sqrt(EI), the roots do not change.
    np.testing.assert_allclose(stiff / base, np.sqrt(PL.EI / PL.EI_eff), rtol=1e-13)


def test_potential_energy_per_sample_and_with_a_given_stiffness():
    """Planted bugs caught: E_p summed over samples; the EI argument ignored."""
    w = np.vstack([1e-3 * PHI(GRID.nodes), 2e-3 * PHI(GRID.nodes)])
    theta = np.array([0.0, 0.0])
    two = fd.potential_energy(GRID, PL, theta, w)
    each = [float(fd.potential_energy(GRID, PL, 0.0, row)) for row in w]
    # A matrix product over two rows against one row at a time: BLAS may sum in another order (a
    # few ulps of the largest term, the gravity part of ~1e-3 J).
    np.testing.assert_allclose(two, each, rtol=1e-13)
    no_gravity = PL.__class__(**{**PL.__dict__, "g": 0.0})
    elastic = fd.potential_energy(GRID, no_gravity, 0.0, w[0])
    assert fd.potential_energy(GRID, no_gravity, 0.0, w[0], EI=2 * PL.EI_eff) == pytest.approx(2 * elastic, rel=1e-14)


def test_grid_limits_and_read_only_arrays():
    """Planted bugs caught: the smallest grid (4 intervals) refused or 3 allowed; writable quadrature arrays."""
    grid = fd.Grid.make(PL, 4)
    assert grid.intervals == 4 and grid.weights.sum() == pytest.approx(L - grid.dx / 2)
    with pytest.raises(ValueError, match="at least 4"):
        fd.Grid.make(PL, 3)
    with pytest.raises(ValueError, match="must be an integer"):
        fd.Grid.make(PL, True)
    for name in ("x", "weights", "masses"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(grid, name)[0] = 1.0


def test_voltage_of_case_1_is_zero_and_unknown_cases_are_named():
    """Planted bugs caught: Case 1 given a voltage; the message of an unknown case."""
    w = np.ones((2, N + 1))
    assert np.array_equal(observables.voltage("open", P, GRID, np.zeros(2), w, w), np.zeros((2, N + 1)))
    with pytest.raises(ValueError, match="unknown case 'lqr'; allowed: open, pid, proposed"):
        observables.voltage("lqr", P, GRID, np.zeros(2), w, w)


def test_fourth_derivative_of_a_mode_is_beta4_times_the_mode():
    """Planted bug caught: the derivative table indexed beyond the third derivative."""
    from vfm_analysis.model import physics

    # The fourth derivative is beta^4 times the mode: the beam equation of each clamped mode.
    x = np.linspace(0.0, L, 7)
    for k in (1, 2):
        beta = physics.frequency_roots(PL.M / (PL.rho * L), k)[-1] / L
        np.testing.assert_allclose(physics.mode_shape(PL, k, x, 4), beta**4 * physics.mode_shape(PL, k, x),
                                   rtol=1e-9, atol=1e-9 * beta**4)


def test_curvatures_are_vectorised_over_leading_axes():
    """Planted bug caught: the grid size taken from the wrong axis."""
    w = np.arange(2 * 3 * 5, dtype=float).reshape(2, 3, 5) ** 2
    got = fd.curvatures(w, 0.1)
    assert got.shape == (2, 3, 6)
    np.testing.assert_allclose(got[1, 2], fd.curvatures(w[1, 2], 0.1), rtol=1e-12)  # BLAS order may differ


def test_frequency_roots_refuse_a_count_below_one():
    from vfm_analysis.model import physics

    with pytest.raises(ValueError, match="count must be at least 1, got 0"):
        physics.frequency_roots(0.0, 0)


def test_total_energy_is_kinetic_plus_potential_against_the_continuous_integrals():
    """Planted bugs caught: a wrong sign or a dropped part of the conserved energy E_k + E_p of Case 1."""
    theta, theta_t, r_t = 0.3, 0.7, -0.4
    A, B = 3e-3, -0.05
    kinetic, k_integrand = _kinetic_reference(B * PHI, theta_t, r_t, theta, A * PHI)
    curvature_sq = (A * PHI).deriv(2) ** 2
    elastic = 0.5 * PL.EI_eff * curvature_sq.integ()(L)
    gravity = PL.g * (np.sin(theta) * (PL.rho * L**2 / 2 + PL.M * L)
                      + np.cos(theta) * A * (PL.rho * PHI.integ()(L) + PL.M))
    got = observables.total_energy(P, GRID, np.array([theta]), np.atleast_2d(A * PHI(GRID.nodes)),
                                   np.array([theta_t]), np.array([r_t]), np.atleast_2d(B * PHI(GRID.nodes)))
    # The bounds of the two energy tests above, added.
    tol = (0.5 * PL.rho * _trapezoid_bound(k_integrand, GRID.dx)
           + 0.5 * PL.EI_eff * (3.0 * A**2 * GRID.dx**2 / L**5 + _trapezoid_bound(curvature_sq, GRID.dx))
           + PL.g * PL.rho * A * _trapezoid_bound(PHI, GRID.dx))
    assert abs(float(got[0]) - (kinetic + elastic + gravity)) <= tol


def test_grid_integrate_is_the_trapezoidal_rule():
    """Planted bug caught: the quadrature weights of the grid."""
    # f(x) = x on [0, L]: the trapezoidal rule is exact, L^2/2.
    assert GRID.integrate(GRID.nodes) == pytest.approx(L**2 / 2, rel=1e-14)
