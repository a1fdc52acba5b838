"""Sparse eigen-analysis: the sparse FD matrices, the slowest eigenvalues and the banded stability bound.

References: the dense assembly of linear.models (a separately written
route), the dense eigenvalues of linear.analysis, and LAPACK's dense
symmetric eigensolver for the stability bound.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from vfm_analysis import paper
from vfm_analysis.linear import eigen, models
from vfm_analysis.linear.analysis import eigen_summary
from vfm_analysis.model import fd
from vfm_analysis.simulation import stability

CASES = ("clamped", "plant", "pid", "proposed")


@pytest.mark.parametrize("eta", [0.0, 1e-4])
@pytest.mark.parametrize("case", CASES)
def test_sparse_matrices_are_the_dense_ones(case, eta):
    p = paper().replace(plant={"eta": eta})
    sm = eigen.sparse_second_order(case, p, intervals=40)
    dm = models.second_order(case, "fd", p, intervals=40)
    pairs = [(sm.mass, dm.mass), (sm.damping, dm.damping), (sm.stiffness, dm.stiffness)]
    if case == "pid":
        pairs += [(sm.integral_force, dm.integral_force), (sm.integral_rate, dm.integral_rate)]
    for sparse, dense in pairs:
        # The same terms in the same order: equal to rounding of the 5-point products (1e-15 relative).
        assert np.allclose(sparse.toarray(), dense, rtol=1e-14, atol=1e-14 * np.max(np.abs(dense)))


VARIANTS = {
    "paper": None,
    "pid_boundary_zero": paper().replace(choices={"pid_boundary_voltage": "zero"}),
    "kelvin_voigt": paper().replace(plant={"eta": 1e-4}),
}


def _dense_rightmost(case, n, params, k):
    dense = eigen_summary(case, "fd", params, intervals=n).eigenvalues
    return eigen.rightmost(dense, k), dense


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("n", [40, 80])
@pytest.mark.parametrize("k", [1, 5, 12])
def test_slowest_eigenvalues_are_the_rightmost_of_the_dense_spectrum(variant, case, n, k):
    # The contract: the k eigenvalues of largest real part. The reference is the whole dense spectrum
    # (LAPACK, a separate route), ranked by the same rule. On these grids the dense real parts of the
    # grid-scale modes are accurate to about 1e-9 |lambda| (they degrade as N grows: at N = 160 the
    # dense top real parts of Case 2 are off by 6e-3, see test_grid_scale_real_parts_tend_to_the_limit).
    params = VARIANTS[variant]
    if variant == "pid_boundary_zero" and case != "pid":
        pytest.skip("a PID choice")
    s = eigen.slowest_eigenvalues(case, params, intervals=n, count=k)
    ref, dense = _dense_rightmost(case, n, params, k)
    scale = max(1.0, float(np.max(np.abs(dense))))
    assert s.eigenvalues.size == k and s.residual < 1e-10
    # The same real parts (ties included, which may be different members of a tied group)...
    assert np.allclose(np.sort(s.eigenvalues.real), np.sort(ref.real), rtol=0, atol=1e-8 * scale)
    # ...and, where the real parts are distinct, the same eigenvalues.
    for z in s.eigenvalues:
        tied = np.sum(np.abs(dense.real - z.real) <= 1e-8 * scale) > 2
        if not tied:
            assert np.min(np.abs(ref - z)) <= 1e-8 * max(abs(z), 1.0)
    assert s.spectral_abscissa == pytest.approx(np.max(dense.real), abs=1e-8 * scale)
    # Listed by decreasing real part, up to the tie tolerance.
    assert np.all(np.diff(s.eigenvalues.real) <= eigen.TIE_TOLERANCE * scale)


def test_case2_lists_grid_scale_modes_that_decay_slower_than_the_slow_end():
    # Case 2 at N = 40: after the slowest real mode (-0.113 1/s), the least damped modes are the link's
    # grid-scale modes near -pg k11 / (2 rho) = -0.5 1/s, not the next slow pair (-0.76 +/- 0.30j).
    p = paper()
    limit = -p.plant.piezo_gain * p.pid.k11 / (2 * p.plant.rho)
    s = eigen.slowest_eigenvalues("pid", p, intervals=40, count=5)
    assert s.eigenvalues[0].real == pytest.approx(-0.1126, abs=1e-4) and s.eigenvalues[0].imag == 0
    assert np.all(s.eigenvalues[1:].real < limit) and np.all(s.eigenvalues[1:].real > limit - 0.01)
    assert np.all(np.abs(s.eigenvalues[1:].imag) > 2e4)


@pytest.mark.parametrize("case", ["pid", "proposed"])
def test_grid_scale_real_parts_tend_to_the_limit_and_no_middle_mode_is_further_right(case):
    # At N = 400 (beyond the dense route's accuracy for the grid-scale modes) two independent checks:
    # (a) the grid-scale modes listed have real parts just below the analytic limit of the link's
    #     mass-proportional damping, -c / (2 rho) (c = pg k11 in Case 2, kd4 in Case 3), approached from
    #     below as the frequency rises (their tip and rigid-body participation, which damps more, vanishes);
    # (b) eigenvalues computed near shifts across the middle of the spectrum are never further right than
    #     the last one listed (the two ends hold the rightmost).
    import scipy.sparse.linalg as spla

    p = paper()
    c = p.plant.piezo_gain * p.pid.k11 if case == "pid" else p.proposed.kd4
    limit = -c / (2 * p.plant.rho)
    s = eigen.slowest_eigenvalues(case, p, intervals=400, count=20)
    fast = s.eigenvalues[np.abs(s.eigenvalues) > 1e5]
    assert fast.size >= 10
    assert np.all(fast.real <= limit + 1e-9 * 3e6) and np.all(fast.real >= limit - 1e-3 * abs(limit))
    m = eigen.sparse_second_order(case, p, intervals=400)
    A, E = eigen._pencil(m)
    top = eigen._top_frequency(m)
    for fraction in (0.02, 0.1, 0.3, 0.6, 0.9):
        sigma = complex(limit, fraction * top)
        lu = spla.splu((A - sigma * E).tocsc())
        op = spla.LinearOperator(A.shape, matvec=lambda x, lu=lu: lu.solve(E @ x), dtype=complex)
        middle = sigma + 1.0 / spla.eigs(op, k=10, which="LM", return_eigenvectors=False, tol=0)
        assert np.max(middle.real) <= s.eigenvalues[-1].real + 1e-9 * 3e6


def test_modal_damping_is_refused_by_the_sparse_model():
    with pytest.raises(ValueError, match="modal damping"):
        eigen.sparse_second_order("proposed", paper().replace(plant={"zeta": 0.01}), intervals=40)


def test_rightmost_keeps_multiple_eigenvalues_and_ties_by_modulus():
    # The plant's four rigid-body zeros are kept (not merged as repeats of one another), and with every
    # real part zero to rounding the slow end comes first.
    s = eigen.slowest_eigenvalues("plant", intervals=40, count=6)
    assert np.sum(np.abs(s.eigenvalues) < 1e-6) == 4
    assert np.allclose(np.abs(s.eigenvalues[4:]), 6.6072, atol=1e-4)


@pytest.mark.parametrize("n", [40, 80, 400])
def test_banded_stability_bound_equals_the_dense_one(n):
    p = paper()
    grid = fd.Grid.make(p.plant, n)
    scale = 1.0 / np.sqrt(grid.masses)
    stiff = max(p.plant.EI, p.plant.EI_eff)
    K = fd.stiffness_matrix(grid)
    dense = np.linalg.eigvalsh(stiff * scale[:, None] * K * scale[None, :])[-1]
    banded = stability._top_banded(stiff, scale, grid)
    # Both backward stable: the top eigenvalue to a few eps of itself.
    assert banded == pytest.approx(dense, rel=1e-12)


def test_stable_dt_above_the_dense_range_is_stable():
    # N = 400 uses the banded bound: RK4 just below it stays bounded on the undamped link (a bound
    # too large, e.g. from a wrong diagonal, would let the grid-scale modes grow).
    from vfm_analysis import simulate

    p = paper().replace(plant={"g": 0.0}, initial={"theta_t": 0.0, "w_L": 1e-3})
    assert 400 >= stability.DENSE_BELOW
    bound = stability.stable_dt(p, 400)
    ok = simulate("open", p, intervals=400, dt=bound * 0.999, t_end=2000 * bound, sample_rate=1.0 / (100 * bound))
    assert ok.status == "completed" and np.max(np.abs(ok.w)) < 1.0


def test_eig_slowest_cli_on_2000_intervals():
    out = subprocess.run([sys.executable, "-m", "vfm_analysis", "eig", "--case", "proposed", "--intervals", "2000",
                          "--slowest", "20", "--json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["count"] == 20 and len(data["eigenvalues"]) == 20 and data["intervals"] == 2000
    re = np.array([z[0] for z in data["eigenvalues"]])
    modulus = np.hypot(re, [z[1] for z in data["eigenvalues"]])
    # By decreasing real part up to the tie tolerance (the grid-scale modes share -kd4 / (2 rho)).
    assert np.all(np.diff(re) <= eigen.TIE_TOLERANCE * np.max(modulus))
    assert data["spectral_abscissa"] == max(re) < 0 and re[0] == pytest.approx(-2.1316, abs=1e-4)
    assert "largest real part" in data["order"]


def test_eig_slowest_refuses_a_bad_count():
    out = subprocess.run([sys.executable, "-m", "vfm_analysis", "eig", "--case", "pid", "--slowest", "0"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--slowest" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("n", [400, 2000])
def test_gershgorin_bound_is_a_tight_upper_bound(n):
    # Used from stability.GERSHGORIN_FROM intervals on: never below the top eigenvalue (the RK4 step
    # stays stable), and above it by O(1/N^2): measured 3.1e-5 (N = 400), 1.2e-6 (N = 2000).
    p = paper()
    grid = fd.Grid.make(p.plant, n)
    scale = 1.0 / np.sqrt(grid.masses)
    stiff = max(p.plant.EI, p.plant.EI_eff)
    exact = stability._top_banded(stiff, scale, grid)
    bound = stability._top_gershgorin(stiff, scale, grid)
    assert exact <= bound <= exact * (1 + 20.0 / n**2)
