"""Analysis of the linear models: eigenvalue summaries and their accuracy, convergence orders,
FD-modal agreement, frequency data, and the nonlinear cross-validation under Case 3."""

import json

import control as ct
import numpy as np
import pytest

from vfm_analysis import paper
from vfm_analysis.linear import analysis, models
from vfm_analysis.model.physics import clamped_frequencies

PAPER = paper()


def test_shift_invert_eigenvalues_match_lapack_on_a_well_conditioned_matrix():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((30, 30))
    ours = analysis.sort_eigenvalues(analysis.eigenvalues(A))
    ref = analysis.sort_eigenvalues(np.linalg.eigvals(A))
    assert np.max(np.abs(ours - ref)) < 1e-10 * np.max(np.abs(ref))


def _factored_clamped_frequencies(n):
    """omega_k of the FD clamped link as singular values of sqrt(EI nuc) D / sqrt(mu).

    Khat = D^T diag(nuc) D (fd.py): the SVD of the factor gets the small omega_k to a
    relative error of about eps omega_max / omega_k, far below what any eigen-solver
    can do on the assembled Khat (eps (omega_max / omega_k)^2).
    """
    from vfm_analysis.model import fd

    grid = fd.Grid.make(PAPER.plant, n)
    dx = grid.dx
    D = np.zeros((n + 1, n))
    D[0, 0] = 2.0  # ghost w_{-1} = w_1 at the clamp
    for i in range(1, n):
        for offset, coef in ((-1, 1.0), (0, -2.0), (1, 1.0)):
            if 1 <= i + offset <= n:
                D[i, i + offset - 1] = coef
    D /= dx * dx
    nuc = np.full(n + 1, dx)
    nuc[0] = nuc[-1] = dx / 2
    factor = np.sqrt(PAPER.plant.EI_eff * nuc)[:, None] * D / np.sqrt(grid.masses)[None, :]
    return np.sort(np.linalg.svd(factor, compute_uv=False))


@pytest.mark.parametrize("n", [40, 160])
def test_slow_eigenvalues_of_a_fine_grid_are_within_the_rounding_bound(n):
    sv = _factored_clamped_frequencies(n)
    ev = analysis.eigenvalues(models.state_space("clamped", "fd", PAPER, intervals=n).A)
    w = np.sort(ev.imag[ev.imag > 0])
    bound = np.finfo(float).eps * (sv[-1] / sv[:3]) ** 2
    assert np.all(np.abs(w[:3] / sv[:3] - 1) < bound)
    # and the factored form is the FD model: halving N quadruples its error against the PDE
    exact = clamped_frequencies(PAPER.plant, 1)[0]
    ratio = (1 - _factored_clamped_frequencies(n // 2)[0] / exact) / (1 - sv[0] / exact)
    assert 3.95 < ratio < 4.05


def test_sorting_is_by_modulus_then_imaginary_part():
    values = analysis.sort_eigenvalues([2j, -2j, 0.5, -3.0, 1 + 1j])
    assert values.tolist() == [0.5, 1 + 1j, -2j, 2j, -3.0]


def test_eigen_summary_of_the_clamped_link():
    s = analysis.eigen_summary("clamped", "modal", PAPER, modes=6)
    assert s.frequencies == pytest.approx(clamped_frequencies(PAPER.plant, 6), rel=1e-11)
    assert s.exact_frequencies == pytest.approx(clamped_frequencies(PAPER.plant, 6), rel=1e-15)
    d = s.as_dict()
    assert set(d) == {"case", "model", "intervals", "modes", "eigenvalues", "spectral_abscissa", "frequencies_rad_s",
                      "damping_ratios", "natural_frequencies_rad_s"}
    assert d["intervals"] is None and d["modes"] == 6 and len(d["eigenvalues"]) == 12
    json.dumps(d)


def test_eigen_summary_of_a_closed_loop_has_no_frequencies():
    s = analysis.eigen_summary("proposed", "fd", PAPER, intervals=12)
    assert s.frequencies is None and s.as_dict()["frequencies_rad_s"] is None
    assert s.spectral_abscissa < 0
    assert s.spectral_abscissa == pytest.approx(np.max(np.linalg.eigvals(
        models.state_space("proposed", "fd", PAPER, intervals=12).A).real), rel=1e-9)


def test_clamped_fd_convergence_is_second_order_and_modal_is_exact():
    fd_conv = analysis.eigen_convergence("clamped", "fd", [10, 20, 40, 80], PAPER, count=4)
    assert fd_conv.error_kind == "exact"
    assert np.all((fd_conv.orders > 1.9) & (fd_conv.orders < 2.1))
    modal_conv = analysis.eigen_convergence("clamped", "modal", [4, 8, 16, 32], PAPER, count=4)
    assert np.nanmax(modal_conv.errors) < 1e-12
    assert np.all(np.isnan(modal_conv.orders))


def test_closed_loop_fd_convergence_is_second_order():
    # No closed form: the change between doubling levels falls by 4 for the link-dominated poles.
    conv = analysis.eigen_convergence("proposed", "fd", [10, 20, 40, 80], PAPER, count=2)
    assert conv.error_kind == "successive"
    assert np.all(np.abs(conv.orders - 2.0) < 0.1)


def test_observed_order_stops_where_rounding_starts():
    sizes = [10, 20, 40, 80, 160]
    assert analysis.observed_order(sizes, [1e-4, 2.5e-5, 6.25e-6, 3e-6, 9e-6]) == pytest.approx(
        2.0 * 0 + np.polyfit(np.log(sizes[:4]), np.log([1e-4, 2.5e-5, 6.25e-6, 3e-6]), 1)[0] * -1)
    assert np.isnan(analysis.observed_order(sizes, [1e-15] * 5))


@pytest.mark.parametrize("case", models.CASES)
def test_slowest_eight_eigenvalues_agree_between_fd_and_modal(case):
    agree = analysis.slowest_agreement(case, PAPER, intervals=160, modes=32, count=8)
    assert agree.size == 8 and np.all(agree < 5e-3)


def test_modal_response_approaches_the_fd_response_as_modes_are_added():
    d = analysis.response_distance("proposed", "tau", "w_L", [1, 2, 4, 8, 16], PAPER, intervals=160,
                                   omega=np.logspace(-1, 3, 120))
    assert np.all(np.diff(d.distance) < 0)
    assert d.distance[-1] < 1e-3 < d.distance[0]


def test_bode_data_agrees_with_python_control():
    fd_data, modal_data = analysis.bode_data("plant", input="u_L", output="w_L", params=PAPER,
                                             intervals=10, modes=5, omega=np.logspace(0, 3, 25) * 1.01)
    sys = models.state_space("plant", "fd", PAPER, intervals=10)
    ref = ct.frequency_response(sys[sys.find_output("w_L"), sys.find_input("u_L")], fd_data.omega)
    assert np.allclose(fd_data.response, ref.complex.ravel(), rtol=1e-9)
    frd = modal_data.to_control()
    assert frd.input_labels == ["u_L"] and frd.output_labels == ["w_L"]
    assert np.allclose(frd.complex.ravel(), modal_data.response)
    lines = fd_data.csv_text().splitlines()
    assert lines[1] == "omega_rad_s,magnitude,phase_deg" and len(lines) == 27


def test_bode_data_refuses_bad_requests():
    with pytest.raises(ValueError, match="unknown input 'v_xx\\[1\\]'"):
        analysis.bode_data("plant", ("fd", "modal"), input="v_xx[1]", output="w_L", intervals=5, modes=2)
    with pytest.raises(ValueError, match="unknown model"):
        analysis.bode_data("plant", ("fem",), input="tau", output="theta")
    with pytest.raises(ValueError, match="modes = 3 applies to the modal model only"):
        analysis.bode_data("plant", ("fd",), input="tau", output="theta", modes=3)
    with pytest.raises(ValueError, match="low < high"):
        analysis.default_omega(10, 5.0, 1.0)


@pytest.fixture(scope="module")
def cross():
    return analysis.cross_validate(PAPER, intervals=10)


def test_small_step_nonlinear_and_time_varying_linear_responses_agree(cross):
    # The exact linearisation of the run (Pi -> -2 lambda_i(t) e) against the nonlinear FD model.
    assert cross.status == "completed"
    assert max(cross.errors_ltv.values()) < 1e-2


def test_small_step_nonlinear_and_t_infinity_linear_responses_agree_to_a_few_percent(cross):
    # The LTI model uses lambda_inf; early in the run 2 lambda_i0 / kp_i is up to 6 %.
    assert max(cross.errors_lti.values()) < 5e-2
    # theta and r settle on the new set points in both.
    for name, step in (("theta", cross.theta_step), ("r", cross.r_step)):
        assert cross.nonlinear[name][-1] == pytest.approx(step, rel=1e-2)
        assert cross.lti[name][-1] == pytest.approx(step, rel=1e-2)


def test_cross_validation_refuses_a_step_outside_the_funnel():
    with pytest.raises(ValueError, match="performance bound"):
        analysis.cross_validate(PAPER, intervals=6, theta_step=0.5, t_end=0.1)
