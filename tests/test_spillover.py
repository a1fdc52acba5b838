"""Spillover measures and the paper's control on truth models."""

import dataclasses
import json

import numpy as np
import pytest
import scipy.linalg

from vfm_analysis import paper

from vfm_analysis.model import fd

from vfm_analysis.linear import models as linear
from vfm_analysis.spillover import models as sp
from vfm_analysis.spillover import simulation as ss
from vfm_analysis.cli import main


@pytest.fixture(scope="module")
def params():
    return paper()


@pytest.fixture(scope="module")
def fd_truth(params):
    return sp.plant_model("fd", 40, params)


def decoupled_truth(design: sp.PlantModel, residual_omegas) -> sp.PlantModel:
    """The design model plus residual modes that no actuator drives and no sensor sees."""
    so = design.second_order
    r = len(residual_omegas)
    M = scipy.linalg.block_diag(so.mass, np.eye(r))
    K = scipy.linalg.block_diag(so.stiffness, np.diag(np.square(residual_omegas)))
    B = np.vstack([so.input_matrix, np.zeros((r, so.input_matrix.shape[1]))])
    C = np.hstack([so.output_matrix, np.zeros((so.output_matrix.shape[0], r))])
    names = so.coordinates + tuple(f"res[{k}]" for k in range(r))
    so_t = dataclasses.replace(so, size=so.size + r, coordinates=names, mass=M, damping=np.zeros_like(M),
                               stiffness=K, input_matrix=B, output_matrix=C)
    omega2, shapes = scipy.linalg.eigh(K, M)
    order = np.argsort(omega2)
    strain = np.hstack([design.strain_rows, np.zeros((design.strain_rows.shape[0], r))])
    return dataclasses.replace(design, size=design.size + r, second_order=so_t,
                               frequencies=np.sqrt(np.clip(omega2[order], 0, None)), shapes=shapes[:, order],
                               strain_rows=strain)


def test_no_spillover_when_residual_modes_are_unobservable_and_uncontrollable(params):
    design = sp.plant_model("modal", 2, params)
    residual = np.array([2e3, 5e3, 9e3])
    truth = decoupled_truth(design, residual)
    controller = sp.lqr_observer(design, params)
    ev = sp.evaluate(controller, truth)
    assert np.allclose(ev.residual_frequencies, residual)
    assert np.max(ev.control_spillover) < 1e-12
    assert np.max(ev.observation_spillover) < 1e-12
    assert ev.h2_residual < 1e-12
    # The residual eigenvalues +/- i omega are there unchanged, and the rest is the design's closed loop.
    assert ev.residual_shift < 1e-9
    expected = np.concatenate([ev.eigenvalues_design, 1j * residual, -1j * residual])
    got = ev.eigenvalues_truth
    assert got.size == expected.size
    for s in expected:
        assert np.min(np.abs(got - s)) < 1e-6 * max(1.0, abs(s))


def test_observer_design_stable_on_its_model_is_unstable_on_the_truth(params, fd_truth):
    controller = sp.lqr_observer(sp.plant_model("modal", 2, params), params, strain=True)
    ev = sp.evaluate(controller, fd_truth)
    assert ev.stable_design
    assert not ev.stable_truth
    assert ev.spectral_abscissa_truth > 1.0
    assert ev.residual_min_damping < 0
    assert np.max(ev.observation_spillover) > 0 and np.max(ev.control_spillover) > 0
    assert ev.residual_shift > 0.01


def test_weak_destabilisation_agrees_with_first_order_perturbation(params, fd_truth):
    """Eigen-solver and perturbation theory agree on how far spillover pushes residual modes.

    For a mass-normalised residual mode phi with s^2 + omega^2 = g(s), g = phi^T B H(s) C phi under
    output feedback u = H(s) y, the shift is ds = g(i omega) / (2 i omega) to first order.
    """
    controller = sp.lqr_observer(sp.plant_model("modal", 2, params), params, strain=False)
    ev = sp.evaluate(controller, fd_truth)
    H = controller.system
    B = controller.actuation(fd_truth)
    C = controller.measurement(fd_truth)
    nq = fd_truth.nq
    predicted = []
    for k in range(4, nq):
        w, phi = fd_truth.frequencies[k], fd_truth.shapes[:, k]
        Hjw = H.C @ np.linalg.solve(1j * w * np.eye(H.nstates) - H.A, H.B) + H.D
        g = phi @ B @ Hjw @ (C[:, :nq] @ phi + 1j * w * (C[:, nq:] @ phi))
        predicted.append((w, (g / (2j * w)).real))
    predicted = np.array(predicted)
    worst = predicted[np.argmax(predicted[:, 1])]
    eig = ev.eigenvalues_truth
    nearest = eig[np.argmin(np.abs(eig - 1j * worst[0]))]
    assert worst[1] > 0  # a residual mode is destabilised
    assert nearest.real == pytest.approx(worst[1], rel=0.1)
    assert ev.spectral_abscissa_truth == pytest.approx(np.max(predicted[:, 1]), rel=0.1)


def test_collocated_modal_pd_has_spillover_but_stays_stable(params, fd_truth):
    for n in (1, 3):
        ev = sp.evaluate(sp.modal_pd(sp.plant_model("modal", n, params), params), fd_truth)
        assert ev.stable_design
        assert np.max(ev.control_spillover) > 0
        # Passive: no eigenvalue leaves the closed left half-plane (up to rounding of undamped modes).
        assert ev.spectral_abscissa_truth < 1e-6


@pytest.mark.parametrize("intervals", [10, 20, 40, 80, 160])
def test_paper_control_is_stable_on_every_fd_truth(params, intervals):
    ev = sp.paper_on_truth(intervals, params)
    assert ev.stable
    assert ev.min_damping > 0
    # Every flexible mode decays at least at the distributed damper's rate kd4 / (2 rho).
    flexible = ev.eigenvalues[np.abs(ev.eigenvalues.imag) > 100]
    assert np.max(flexible.real) < -0.99 * params.proposed.kd4 / (2 * params.plant.rho)


def test_weak_form_of_the_curvature_feedback_restores_EI(params):
    # With kp4 = kd4 = 0 the voltage is c2 w_xx; through the piezo's weak form it must give exactly the
    # closed loop that linear.py assembles independently from (11) and (38): EI instead of EI_eff.
    p = params.replace(proposed={"kp4": 0.0, "kd4": 0.0})
    weak = np.sort_complex(sp.paper_patches(20, None, p).eigenvalues)
    reference = np.sort_complex(np.linalg.eigvals(linear.state_space("proposed", "fd", p, intervals=20).A))
    assert np.allclose(weak, reference, rtol=1e-7, atol=1e-6)


def test_sampled_law_converges_to_the_continuous_one(params):
    continuous = sp.paper_on_truth(10, params).spectral_abscissa
    sampled = sp.paper_sampled(10, 1e5, params)
    assert sampled.spectral_radius < 1
    assert sampled.spectral_abscissa == pytest.approx(continuous, rel=1e-6)


def test_patches_must_divide_the_grid(params):
    with pytest.raises(ValueError, match="must divide"):
        sp.paper_patches(20, 3, params)


def test_residual_energy_split_of_a_single_mode(params):
    grid = fd.Grid.make(params.plant, 12)
    omega, shapes = ss.clamped_modes(grid, params.plant)
    t = np.linspace(0, 1, 50)
    w = np.outer(np.cos(omega[2] * t), shapes[:, 2]) * 1e-3
    w_t = np.outer(-omega[2] * np.sin(omega[2] * t), shapes[:, 2]) * 1e-3
    assert ss.residual_energy("m3", t, w, w_t, grid, params.plant, 2).weighted_share == pytest.approx(1.0)
    assert ss.residual_energy("m3", t, w, w_t, grid, params.plant, 3).weighted_share == pytest.approx(0.0, abs=1e-12)


def test_cli_writes_the_summary(tmp_path, capsys):
    out = tmp_path / "sp"
    code = main(["spillover", "--intervals", "20", "--modes", "1,2", "--patches", "2", "--paper-intervals", "10",
                 "--sample-rates", "1e5", "--modal-truth", "6", "--no-simulate", "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    kinds = {d["kind"] for d in summary["designs"]}
    assert kinds == {"lqr_observer", "modal_pd", "paper", "paper_patches", "paper_sampled"}
    for d in summary["designs"]:
        for key in ("name", "kind", "design_modes", "patches", "truth", "spectral_abscissa_design",
                    "spectral_abscissa_truth"):
            assert key in d
    assert json.loads((out / "spillover.json").read_text()) == summary
    assert (out / "abscissa_vs_modes.png").stat().st_size > 0


def test_cli_refuses_bad_lists(tmp_path, capsys):
    code = main(["spillover", "--modes", "0,2", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "positive integers" in err[0]
    assert not (tmp_path / "x").exists()
