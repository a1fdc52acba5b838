"""Assumed modes: the stable shapes against the textbook form, the frequency equation's
boundary conditions, the beam ODE, orthogonality and exact integral identities."""

import numpy as np
import pytest

from vfm_analysis.linear import modal
from vfm_analysis.model import physics
from vfm_analysis.model.params import Plant

PLANT = Plant()
L, RHO, M = PLANT.L, PLANT.rho, PLANT.M


@pytest.mark.parametrize("k", [1, 2, 3, 4])
@pytest.mark.parametrize("derivative", [0, 1, 2, 3])
def test_stable_form_equals_the_textbook_form_for_low_modes(k, derivative):
    # For low modes cosh - cos - sigma (sinh - sin) is still accurate: same function.
    x = np.linspace(0.0, L, 41)
    beta = np.array(physics.frequency_roots(M / (RHO * L), k))[-1:] / L
    stable = modal.shape_functions(beta, L, x, derivative)[0]
    textbook = physics.mode_shape(PLANT, k, x, derivative)
    scale = np.max(np.abs(textbook))
    assert np.max(np.abs(stable - textbook)) < 1e-11 * scale


def test_boundary_conditions_hold_for_sixty_modes():
    # Clamp phi(0) = phi'(0) = 0, free end phi''(L) = 0, and the tip-mass shear
    # EI phi'''(L) = -omega^2 M phi(L), i.e. phi'''(L) = -beta^4 (M/rho) phi(L).
    basis = modal.mode_basis(PLANT, 60)
    b = basis.beta
    x = np.linspace(0.0, L, 801)
    size = np.max(np.abs(basis.shape(x)), axis=1)
    ends = [basis.shape([0.0, L], d) for d in range(4)]
    assert np.all(np.abs(ends[0][:, 0]) < 1e-13 * size)
    assert np.all(np.abs(ends[1][:, 0]) < 1e-13 * size * b)
    assert np.all(np.abs(ends[2][:, 1]) < 1e-12 * size * b**2)
    shear_residual = ends[3][:, 1] + b**4 * (M / RHO) * ends[0][:, 1]
    assert np.all(np.abs(shear_residual) < 1e-10 * size * b**3)


def test_high_modes_stay_bounded_where_the_textbook_form_cancels():
    # Mode 40 has beta L ~ 125: cosh(beta L) ~ 1e54 and the textbook form has no digit left.
    basis = modal.mode_basis(PLANT, 40)
    x = np.linspace(0.0, L, 2001)
    phi = basis.shape(x)[-1]
    assert np.all(np.isfinite(phi))
    assert np.max(np.abs(phi)) < 3.0  # normalised: modal mass rho L + M, phi of order one
    # The textbook form has lost every digit near the tip; the stable one still meets phi''(L) = 0.
    textbook = physics.mode_shape(PLANT, 40, x)
    stable = modal.shape_functions(basis.beta[-1:], L, x)[0]
    assert np.max(np.abs(textbook - stable)) > 0.1
    assert abs(basis.shape([L], 2)[-1, 0]) < 1e-12 * basis.beta[-1] ** 2


def test_shapes_solve_the_beam_equation():
    # phi'''' = beta^4 phi inside the link (EI phi'''' = rho omega^2 phi).
    basis = modal.mode_basis(PLANT, 30)
    x = np.linspace(0.01, L - 0.01, 200)
    lhs = basis.shape(x, 4)
    rhs = basis.beta[:, None] ** 4 * basis.shape(x)
    assert np.max(np.abs(lhs - rhs) / (basis.beta[:, None] ** 4)) < 1e-11


def test_modes_are_orthogonal_with_respect_to_the_mass_distribution():
    g = modal.galerkin(PLANT, 40)
    m_ref = RHO * L + M
    assert np.max(np.abs(g.mass - m_ref * np.eye(40))) < 1e-11 * m_ref


def test_bending_matrix_is_diagonal_with_the_frequency_equation_values():
    # int phi_k'' phi_l'' = omega_k^2 m_kl / EI = beta_k^4 (rho L + M) / rho delta_kl.
    g = modal.galerkin(PLANT, 40)
    diag = g.basis.beta**4 * (RHO * L + M) / RHO
    scale = np.sqrt(np.outer(diag, diag))
    assert np.max(np.abs(g.bending - np.diag(diag)) / scale) < 1e-11


def test_coupling_integrals_match_their_closed_forms():
    # Integrating phi'''' = beta^4 phi by parts:
    #   int phi = (phi'''(L) - phi'''(0)) / beta^4,  int x phi = (L phi'''(L) + phi''(0)) / beta^4.
    g = modal.galerkin(PLANT, 25)
    b4 = g.basis.beta**4
    d2 = g.basis.shape([0.0, L], 2)
    d3 = g.basis.shape([0.0, L], 3)
    int_phi = (d3[:, 1] - d3[:, 0]) / b4
    int_x_phi = (L * d3[:, 1] + d2[:, 0]) / b4
    assert g.mass_sum == pytest.approx(RHO * int_phi + M * g.tip, rel=1e-10, abs=1e-13)
    assert g.moment == pytest.approx(RHO * int_x_phi + M * L * g.tip, rel=1e-10, abs=1e-13)
    assert g.hub_inertia == pytest.approx(PLANT.I_h + RHO * L**3 / 3 + M * L**2, rel=1e-15)


def test_frequencies_are_the_frequency_equation_s():
    basis = modal.mode_basis(PLANT, 12)
    assert basis.frequencies() == pytest.approx(physics.clamped_frequencies(PLANT, 12), rel=1e-14)
    assert basis.frequencies(PLANT.EI) == pytest.approx(physics.clamped_frequencies(PLANT, 12, PLANT.EI), rel=1e-14)


def test_nearly_massless_tip_gives_the_cantilever():
    # M -> 0: beta_1 L -> 1.8751 (textbook) and the unnormalised tip value -> 2.
    light = Plant(M=1e-12)
    basis = modal.mode_basis(light, 1)
    assert basis.beta[0] * light.L == pytest.approx(1.87510407, abs=1e-8)
    assert modal.shape_functions(basis.beta, light.L, [light.L])[0, 0] == pytest.approx(2.0, abs=1e-8)


@pytest.mark.parametrize("count", [0, -1, modal.MAX_MODES + 1, 2.5, True, "3"])
def test_bad_mode_counts_are_refused(count):
    with pytest.raises(ValueError, match="modes"):
        modal.mode_basis(PLANT, count)


def test_bad_derivative_is_refused():
    with pytest.raises(ValueError, match="derivative"):
        modal.shape_functions([1.0], 1.0, [0.5], 5)
