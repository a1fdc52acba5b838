"""Structural damping (Kelvin-Voigt eta, modal zeta) in the linear FD and modal models.

References are the analytic eigenvalues of the damped clamped link
(:func:`vfm_analysis.model.physics.damped_clamped_eigenvalues`, from the
frequency equation) and, for the FD grid, the FD model's own undamped
frequencies pushed through the scalar damped-oscillator formula.
"""

import json

import numpy as np
import pytest

from vfm_analysis import paper
from vfm_analysis.cli import main
from vfm_analysis.linear import models
from vfm_analysis.model.physics import clamped_frequencies, damped_clamped_eigenvalues


def _params(**plant):
    return paper().replace(plant=plant)


def _upper_sorted(eig):
    """Eigenvalues with Im >= 0 (and real ones), sorted by |s|."""
    eig = np.asarray(eig)
    return eig[np.argsort(np.abs(eig))]


def _roots_of_modes(omega, zeta, eta):
    """Both roots of s^2 + (2 zeta w + eta w^2) s + w^2 = 0 for each w, by numpy.roots (independent)."""
    return np.array([np.sort_complex(np.roots([1.0, 2 * zeta * w + eta * w * w, w * w])) for w in omega])


@pytest.mark.parametrize("eta, zeta", [(1e-4, 0.0), (0.0, 0.02), (2e-5, 0.01), (2e-3, 0.0)])
def test_modal_clamped_link_decays_at_the_analytic_rates(eta, zeta):
    """The modal model of the clamped link is exact for its modes: every eigenvalue to rounding."""
    p = _params(eta=eta, zeta=zeta)
    n = 6
    eig = np.linalg.eigvals(models.state_space("clamped", "modal", p, modes=n).A)
    expected = damped_clamped_eigenvalues(p.plant, n).ravel()
    # Same formula through numpy.roots of each mode's characteristic polynomial: a second reference.
    assert np.allclose(np.sort_complex(expected),
                       np.sort_complex(_roots_of_modes(clamped_frequencies(p.plant, n), zeta, eta).ravel()),
                       rtol=1e-10)
    for s in expected:
        # 1e-9 relative: the modal matrices are built to ~1e-13 (Gauss quadrature), eigvals to ~1e-12.
        assert np.min(np.abs(eig - s)) < 1e-9 * abs(s)


def test_kelvin_voigt_rate_formula_and_overdamped_branch():
    """s = -eta w^2/2 +/- i w sqrt(1 - (eta w/2)^2), and real roots once eta w/2 > 1."""
    p = _params(eta=1e-3)
    omega = clamped_frequencies(p.plant, 4)
    s = damped_clamped_eigenvalues(p.plant, 4)
    under = 1e-3 * omega / 2 < 1
    assert np.allclose(s[under, 0], -1e-3 * omega[under] ** 2 / 2
                       + 1j * omega[under] * np.sqrt(1 - (1e-3 * omega[under] / 2) ** 2))
    p = _params(eta=2e-2)  # eta w_1 / 2 = 0.063, eta w_3 / 2 = 1.75: modes 3, 4 overdamped
    s = damped_clamped_eigenvalues(p.plant, 4)
    assert np.all(np.abs(s[2:].imag) == 0) and np.all(s[2:].real < 0)
    assert np.allclose(s[2:, 0] * s[2:, 1], clamped_frequencies(p.plant, 4)[2:] ** 2)  # product of roots w^2


@pytest.mark.parametrize("N", [40, 160])
def test_fd_clamped_link_is_stiffness_and_mass_proportionally_damped(N):
    """FD: each grid mode obeys the scalar damped-oscillator formula with its own undamped frequency,
    and the first three approach the analytic eigenvalues (second-order scheme)."""
    eta, zeta = 2e-5, 0.01
    p = _params(eta=eta, zeta=zeta)
    eig = np.linalg.eigvals(models.state_space("clamped", "fd", p, intervals=N).A)
    omega_fd = np.sort(np.abs(np.linalg.eigvals(models.state_space("clamped", "fd", paper(), intervals=N).A)))[::2]
    expected = _roots_of_modes(omega_fd, zeta, eta).ravel()
    big = np.max(np.abs(eig))
    for s in expected:
        # Backward-stable eigvals: absolute error ~ eps ||A|| ~ eps max|s| times a conditioning factor
        # (measured ~1e-13 max|s| at N = 160; 1e-11 allows 100x that), plus 1e-10 relative.
        assert np.min(np.abs(eig - s)) < 1e-10 * abs(s) + 1e-11 * big
    if N == 160:
        exact = damped_clamped_eigenvalues(p.plant, 3)[:, 0]
        got = _upper_sorted(eig[eig.imag > 0])[:3]
        # The undamped FD frequencies are second order: (k pi / N)^2 ~ 4e-3 for k = 3 is a bound.
        assert np.allclose(got, exact, rtol=4e-3)


@pytest.mark.parametrize("model", ["fd", "modal"])
def test_undamped_limit_recovers_todays_eigenvalues(model):
    kw = dict(intervals=20) if model == "fd" else dict(modes=6)
    for case in models.CASES:
        base = models.second_order(case, model, paper(), **kw)
        zero = models.second_order(case, model, _params(eta=0.0, zeta=0.0), **kw)
        assert np.array_equal(base.damping, zero.damping)
        assert not np.any(models.fd_operators(paper().plant, 10).structural_damping)
        tiny = np.linalg.eigvals(models.second_order(case, model, _params(eta=1e-12, zeta=1e-12), **kw)
                                 .state_matrices()[0])
        ref = np.linalg.eigvals(base.state_matrices()[0])
        for s in ref:
            # A damping of 1e-12 moves eigenvalues by at most (eta w^2 + 2 zeta w)/2 ~ 1e-12 w^2.
            assert np.min(np.abs(tiny - s)) < 1e-6 * max(1.0, abs(s))


def test_damping_enters_every_closed_loop():
    """The link's damping adds to the controller's in pid and proposed (kd4 not overwritten)."""
    p = _params(eta=1e-4)
    ops = models.fd_operators(p.plant, 10)
    for case in ("plant", "pid", "proposed"):
        d = models.second_order(case, "fd", p, intervals=10).damping
        d0 = models.second_order(case, "fd", paper(), intervals=10).damping
        assert np.allclose(d[2:, 2:] - d0[2:, 2:], ops.damping)


def test_cli_eig_clamped_with_zeta_has_that_damping_ratio(tmp_path, capsys):
    cfg = tmp_path / "damped.toml"
    cfg.write_text("[plant]\nzeta = 0.015\n", encoding="utf-8")
    assert main(["eig", "--case", "clamped", "--config", str(cfg), "--json", "--intervals", "20"]) == 0
    out = json.loads(capsys.readouterr().out)
    text = json.dumps(out)
    assert "eigenvalues" in text or "real" in text
    values = _eigs_from_json(out)
    assert len(values) == 40
    ratio = -values.real / np.abs(values)
    assert np.allclose(ratio, 0.015, rtol=1e-6)


def _eigs_from_json(out):
    eig = out["eigenvalues"] if isinstance(out, dict) else out
    return np.array([complex(e["real"], e["imag"]) if isinstance(e, dict) else complex(*e) for e in eig])


def test_frequency_response_of_a_damped_mode_peaks_at_the_analytic_height():
    """One clamped mode with modal damping zeta: |H(j w1)| from u_L to w_L = phi(L)^2 / (2 zeta w1^2 m*)."""
    from vfm_analysis.linear import modal

    zeta = 0.01
    p = _params(zeta=zeta)
    so = models.second_order("clamped", "modal", p, modes=1)
    basis = modal.mode_basis(p.plant, 1)
    w1 = basis.frequencies()[0]
    tip = basis.shape([p.plant.L])[0, 0]
    H = so.frequency_response([w1], "u_L", "w_L")[0]
    assert abs(H) == pytest.approx(tip**2 / (2 * zeta * w1**2 * basis.modal_mass), rel=1e-9)


def test_cli_bode_reads_the_damping_from_the_config(tmp_path, capsys):
    cfg = tmp_path / "damped.toml"
    cfg.write_text("[plant]\nzeta = 0.02\n", encoding="utf-8")
    out0, out1 = tmp_path / "b0", tmp_path / "b1"
    common = ["bode", "--case", "clamped", "--input", "u_L", "--output", "w_L", "--model", "modal"]
    assert main(common + ["--out", str(out0)]) == 0
    assert main(common + ["--config", str(cfg), "--out", str(out1)]) == 0
    capsys.readouterr()
    files0 = sorted(p.name for p in out0.iterdir())
    data = [f for f in files0 if f.endswith((".csv", ".json"))]
    assert data, files0
    assert (out0 / data[0]).read_bytes() != (out1 / data[0]).read_bytes()
