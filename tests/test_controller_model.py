"""The laws' own plant values ([controller]): nominal laws on a different plant."""

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.controllers.paper import Unfused
from vfm_analysis.linear.models import second_order
from vfm_analysis.model import fd
from vfm_analysis.model.params import from_toml, to_toml
from vfm_analysis.spillover.models import _first_order, plant_model, realisation_matrices

FIELDS = ("theta", "theta_t", "r", "r_t", "w", "w_t", "tau", "u_m", "u_L", "v", "energy")
PLANT_VALUES = {"rho": 0.08, "M": 0.03, "g": 9.8, "h_L": 2.0, "beta_L": 50.0, "c2_tip_ratio": 1.0}


@pytest.mark.parametrize("case", ["pid", "proposed"])
@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_controller_equal_to_the_plant_gives_todays_trajectories_bit_for_bit(case, integrator):
    p = paper()
    q = p.replace(controller=PLANT_VALUES)
    assert q.controller != p.controller  # given explicitly, not the defaults
    base = simulate(case, p, t_end=0.3, integrator=integrator)
    same = simulate(case, q, t_end=0.3, integrator=integrator)
    for name in FIELDS:
        assert np.array_equal(getattr(base, name), getattr(same, name)), name


def test_the_law_uses_its_own_gravity_and_payload():
    """At t = 0 (theta = 0, w = 0) tau holds g S1 and u_L holds M g: with the law's g and M, not the plant's."""
    p = paper()
    pl = p.plant
    base = simulate("proposed", p, t_end=0.01)
    S1 = pl.rho * pl.L**2 / 2 + pl.M * pl.L  # the grid's first moment is exact for the trapezoidal weights
    no_g = simulate("proposed", p.replace(controller={"g": 0.0}), t_end=0.01)
    assert no_g.tau[0] == pytest.approx(base.tau[0] - pl.g * S1, abs=1e-12)
    heavy = simulate("proposed", p.replace(controller={"M": 0.05}), t_end=0.01)
    assert heavy.u_L[0] == pytest.approx(base.u_L[0] + (0.05 - pl.M) * pl.g, abs=1e-12)
    assert heavy.tau[0] == pytest.approx(base.tau[0] + pl.g * (0.05 - pl.M) * pl.L, abs=1e-12)
    light = simulate("pid", p.replace(controller={"rho": 0.04}), t_end=0.01)
    pid = simulate("pid", p, t_end=0.01)
    assert light.tau[0] == pytest.approx(pid.tau[0] + pl.g * (0.04 - pl.rho) * pl.L**2 / 2, abs=1e-12)


@pytest.mark.parametrize("case", ["pid", "proposed"])
def test_kernel_and_reference_law_agree_with_a_nominal_model(case):
    """The fused kernel against laws.law_inputs (Unfused, generic path) with every nominal value changed."""
    p = paper().replace(controller={"rho": 0.09, "M": 0.025, "g": 9.7, "h_L": 2.2, "beta_L": 45.0,
                                    "c2_tip_ratio": 0.7})
    fused = simulate(case, p, t_end=0.2)
    generic = simulate(Unfused(case), p, t_end=0.2)
    assert fused.status == generic.status == "completed"
    np.testing.assert_allclose(fused.w, generic.w, rtol=0, atol=1e-10 * np.max(np.abs(fused.w)))
    np.testing.assert_allclose(fused.theta, generic.theta, rtol=0, atol=1e-11)
    np.testing.assert_allclose(fused.tau, generic.tau, rtol=0, atol=1e-9)
    base = simulate(case, paper(), t_end=0.2)
    assert np.max(np.abs(base.w - fused.w)) > 1e-6  # the nominal values matter


def _weak_form_loop(params, n, ratio):
    """Closed-loop (M, D, K) of the proposed law with c2_tip_ratio ``ratio``, assembled from the weak form.

    The free-end voltage of (26) (spillover.models.realisation_matrices) plus, for (38) with r c2, the field
    (r - 1) c2 w_xxx(L) (x - L), which changes v_x(L) alone; it acts by -(b h_L/beta_L) D^T diag(nuc) v.
    """
    truth = plant_model("fd", n, params)
    M, D, K = realisation_matrices(truth, "free_end")
    pl = params.plant
    grid = fd.Grid.make(pl, n)
    curv = fd.curvature_matrix(n, grid.dx)
    nuc = np.full(n + 1, grid.dx)
    nuc[0] = nuc[-1] = grid.dx / 2
    act = pl.piezo_gain * curv.T @ np.diag(nuc)
    shear = -curv[n - 1] / grid.dx  # w_xxx(L) = (kappa_N - kappa_{N-1}) / dx, kappa_N = 0
    field = np.outer(grid.x - pl.L, shear)  # v per unit w: (x - L) w_xxx(L)
    K = K.copy()
    K[2:, 2:] += act @ ((ratio - 1.0) * pl.c2 * field)
    return M, D, K


@pytest.mark.parametrize("ratio", [0.5, 1.5])
def test_a_c2_tip_ratio_mismatch_moves_the_eigenvalues_as_the_weak_form_predicts(ratio):
    n = 16
    p = paper().replace(controller={"c2_tip_ratio": ratio})
    model = second_order("proposed", "fd", p, intervals=n)
    A, _, _, _ = model.state_matrices()
    got = np.sort_complex(np.linalg.eigvals(A))
    M, D, K = _weak_form_loop(paper(), n, ratio)
    want = np.sort_complex(np.linalg.eigvals(_first_order(M, D, K, np.zeros((M.shape[0], 1)))[0]))
    scale = np.max(np.abs(want))
    assert np.max(np.abs(got - want)) < 1e-9 * scale
    M0, D0, K0 = _weak_form_loop(paper(), n, 1.0)
    before = np.sort_complex(np.linalg.eigvals(_first_order(M0, D0, K0, np.zeros((M0.shape[0], 1)))[0]))
    assert np.max(np.abs(before - want)) > 1e-4 * scale  # the mismatch moves them, 1e5 times the agreement
    nominal = np.sort_complex(np.linalg.eigvals(second_order("proposed", "fd", paper(), intervals=n)
                                                .state_matrices()[0]))
    assert np.max(np.abs(before - nominal)) < 1e-9 * scale  # and at ratio 1 both are the paper's loop


def test_the_linear_models_linearise_about_the_shifted_rest_or_say_there_is_none():
    """g = 9.0 in the law leaves 0.8 m/s^2 of gravity uncompensated: the proposed law's static tip error
    would exceed lambda3_inf (no rest inside its funnel), PID's integrators hold it (tests/test_equilibrium.py)."""
    p = paper().replace(controller={"g": 9.0})
    with pytest.raises(ValueError, match="no equilibrium of the proposed loop with the law's values g = 9 "):
        second_order("proposed", "fd", p, intervals=8)
    A = second_order("pid", "fd", p, intervals=8).state_matrices()[0]
    assert np.max(np.linalg.eigvals(A).real) < 0


def test_controller_table_in_toml():
    q = paper().replace(controller={"M": 0.05, "c2_tip_ratio": 2})
    assert q.controller.c2_tip_ratio == 2.0
    assert from_toml(to_toml(q)) == q
    with pytest.raises(ValueError, match="controller.h_L must be positive"):
        paper().replace(controller={"h_L": 0.0})
