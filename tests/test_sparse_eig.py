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


@pytest.mark.parametrize("case", CASES)
def test_sparse_matrices_are_the_dense_ones(case):
    sm = eigen.sparse_second_order(case, intervals=40)
    dm = models.second_order(case, "fd", intervals=40)
    pairs = [(sm.mass, dm.mass), (sm.damping, dm.damping), (sm.stiffness, dm.stiffness)]
    if case == "pid":
        pairs += [(sm.integral_force, dm.integral_force), (sm.integral_rate, dm.integral_rate)]
    for sparse, dense in pairs:
        # The same terms in the same order: equal to rounding of the 5-point products (1e-15 relative).
        assert np.allclose(sparse.toarray(), dense, rtol=1e-14, atol=1e-14 * np.max(np.abs(dense)))


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("n", [40, 80])
def test_slowest_eigenvalues_match_the_dense_ones(case, n):
    k = 12
    s = eigen.slowest_eigenvalues(case, intervals=n, count=k)
    dense = eigen_summary(case, "fd", intervals=n).eigenvalues  # sorted by modulus
    assert s.eigenvalues.size == k
    # The dense routine's own accuracy for the slow eigenvalues is 3e-10 (N = 80) to 6e-9 (N = 160)
    # (see linear.analysis.eigenvalues); 1e-8 relative to max(|lambda|, 1 1/s) covers both routes.
    for z in s.eigenvalues:
        assert np.min(np.abs(dense[:k] - z)) <= 1e-8 * max(abs(z), 1.0)
    # The same set: each dense slow eigenvalue is found.
    for z in dense[:k]:
        if abs(abs(z) - abs(dense[k - 1])) < 1e-9 * abs(z) and z.imag != 0:
            continue  # a pair cut at the end of the list may come out as its conjugate
        assert np.min(np.abs(s.eigenvalues - z)) <= 1e-8 * max(abs(z), 1.0)
    assert s.residual < 1e-10
    assert s.spectral_abscissa == pytest.approx(max(z.real for z in dense[:k]), abs=1e-8)
    # Listed by decreasing real part.
    assert np.all(np.diff(np.round(s.eigenvalues.real, 9)) <= 0)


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
    re = [z[0] for z in data["eigenvalues"]]
    assert re == sorted(re, reverse=True) and data["spectral_abscissa"] == re[0] < 0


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
