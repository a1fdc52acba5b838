"""The finite-difference scheme: second-order convergence, symmetry, operators."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vfm_analysis.model import fd, physics
from vfm_analysis.model.params import paper


def clamped_fd_frequencies(plant, intervals, count):
    """Frequencies of the clamped link (hub, cart held) from the FD stiffness and node masses."""
    grid = fd.Grid.make(plant, intervals)
    K = fd.stiffness_matrix(grid)
    scale = 1.0 / np.sqrt(grid.masses)
    eig = np.linalg.eigvalsh(plant.EI_eff * scale[:, None] * K * scale[None, :])
    return np.sqrt(np.sort(eig)[:count])


def test_clamped_frequencies_converge_at_second_order():
    plant = paper().plant
    exact = physics.clamped_frequencies(plant, 3)
    grids = np.array([10, 20, 40, 80])
    errors = np.array([np.abs(clamped_fd_frequencies(plant, n, 3) / exact - 1) for n in grids])
    dx = plant.L / grids
    for k in range(3):
        slope = np.polyfit(np.log(dx), np.log(errors[:, k]), 1)[0]
        assert slope >= 1.8, f"mode {k + 1}: observed order {slope:.3f}"


def test_stiffness_operator_matches_the_matrix_and_is_symmetric():
    grid = fd.Grid.make(paper().plant, 12)
    K = fd.stiffness_matrix(grid)
    assert np.allclose(K, K.T)
    assert np.all(np.linalg.eigvalsh(K) > 0)
    rng = np.random.default_rng(1)
    w = rng.standard_normal(12)
    out = fd.apply_stiffness(w, grid.dx, np.zeros(13), np.zeros(12))
    assert np.allclose(out, K @ w)


def test_interior_rows_are_the_five_point_stencil():
    grid = fd.Grid.make(paper().plant, 10)
    K = fd.stiffness_matrix(grid) * grid.dx**3
    assert np.allclose(K[4, 2:7], [1, -4, 6, -4, 1])
    # Mirror ghost at the clamp: w_{-1} = w_1, w_0 = 0.
    assert np.allclose(K[0, :3], [7, -4, 1])


def test_stiffness_is_exact_on_the_static_tip_load_shape():
    # The cubic w = (3 L x^2 - x^3) / (2 L^3) has w'''' = 0 and w''(L) = 0:
    # interior forces vanish and the tip force is the shear -EI w'''(L) = 3 EI / L^3.
    grid = fd.Grid.make(paper().plant, 16)
    L = grid.length
    w = fd.static_tip_shape(grid.nodes, L)
    f = fd.stiffness_matrix(grid) @ w
    assert np.allclose(f[1:-1], 0.0, atol=1e-9)
    assert f[-1] == pytest.approx(3.0 / L**3, rel=1e-12)
    assert fd.tip_shear(w, grid.dx) == pytest.approx(-3.0 / L**3, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(theta=st.floats(-3.0, 3.0), seed=st.integers(0, 10_000))
def test_mass_matrix_is_symmetric_positive_and_matches_the_kinetic_energy(theta, seed):
    p = paper()
    grid = fd.Grid.make(p.plant, 8)
    rng = np.random.default_rng(seed)
    w = 0.1 * rng.standard_normal(8)
    q_t = rng.standard_normal(10)
    M = fd.mass_matrix(grid, p.plant, theta, w)
    assert np.allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    ke = fd.kinetic_energy(grid, p.plant, theta, w, q_t[0], q_t[1], q_t[2:])
    assert ke == pytest.approx(0.5 * q_t @ M @ q_t, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(theta=st.floats(-3.0, 3.0), seed=st.integers(0, 10_000))
def test_schur_solve_matches_a_dense_solve(theta, seed):
    """accelerations() must equal M(q)^-1 F with F assembled independently from (9)-(11)."""
    p = paper()
    pl = p.plant
    grid = fd.Grid.make(pl, 8)
    rng = np.random.default_rng(seed)
    w, w_t = 0.05 * rng.standard_normal(8), rng.standard_normal(8)
    theta_t, tau, u_m = rng.standard_normal(3)
    f_ext = rng.standard_normal(8)
    mu, x = grid.masses, grid.nodes
    s, c = np.sin(theta), np.cos(theta)
    S1 = pl.rho * pl.L**2 / 2 + pl.M * pl.L
    B = mu @ w
    F = np.empty(10)
    F[0] = tau - 2 * theta_t * (mu @ (w * w_t)) - pl.g * (S1 * c - s * B)
    F[1] = u_m + (S1 * c - s * B) * theta_t**2 + 2 * c * theta_t * (mu @ w_t)
    F[2:] = f_ext + mu * (theta_t**2 * w - pl.g * c)
    expected = np.linalg.solve(fd.mass_matrix(grid, pl, theta, w), F)
    out = np.zeros(8)
    m_tot = pl.m + pl.M + pl.rho * pl.L
    th_tt, r_tt = fd.accelerations(s, c, theta_t, w, w_t, tau, u_m, f_ext, mu, x, pl.I_h, m_tot,
                                   grid.first_moment, pl.g, out)
    assert np.allclose([th_tt, r_tt, *out], expected, rtol=1e-10, atol=1e-10)


def test_grid_refuses_too_few_intervals():
    with pytest.raises(ValueError, match="intervals"):
        fd.Grid.make(paper().plant, 3)
