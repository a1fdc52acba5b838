"""The fair comparators (vfm_analysis.spillover.comparators): LQG with roll-off, collocated rate feedback,
the LQR + Kalman design with a residual-mode filter.

References are independent of the code under test: the Butterworth closed
form |F(i w)| = 1 / sqrt(1 + (w / wc)^4) and its poles wc exp(+-3 i pi / 4);
the separation principle (the loop of an LQG on its own design model has the
LQR loop's eigenvalues); the closed loop rebuilt with python-control's
``feedback`` on the named systems; the single-mode damping of a rate
feedback zeta = k phi(L)^2 / (2 omega) (mass-normalised phi, first order in
k) with phi from scipy's own eigensolver; and, for the rate feedback on the
truths, the passivity argument (dual sensor and actuator: the loop adds a
symmetric positive semi-definite damping) checked on the matrices, with
the eigenvalues recomputed from the second-order form.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
import scipy.linalg

from vfm_analysis.model.params import paper
from vfm_analysis.spillover import comparators as cmp
from vfm_analysis.spillover.models import ACTUATORS, lqr_observer, plant_model, stability_tolerance
from vfm_analysis.spillover.reduction import evaluate_design


@pytest.fixture(scope="module")
def modal20():
    return plant_model("modal", 20)


@pytest.fixture(scope="module")
def fd80():
    return plant_model("fd", 80)


# ------------------------------------------------------------------ the roll-off filter


def test_butterworth_response_matches_the_closed_form():
    wc = 250.0
    f = cmp.butterworth_lowpass(wc, ["theta", "w_L"])
    omega = np.logspace(-2, 3, 41) * wc
    resp = ct.frequency_response(f, omega)
    mag = resp.magnitude  # (outputs, inputs, omega)
    closed = 1.0 / np.sqrt(1.0 + (omega / wc) ** 4)
    for i in range(2):
        np.testing.assert_allclose(mag[i, i], closed, rtol=1e-10)
        np.testing.assert_allclose(mag[i, 1 - i], 0.0, atol=1e-14)  # channels not coupled
    np.testing.assert_allclose(ct.dcgain(f), np.eye(2), rtol=1e-12)
    # -3 dB at the cutoff and -40 dB per decade well above it.
    # (three points: python-control reads a list of two as the limits of a range)
    mid = ct.frequency_response(f, np.array([wc / 10, wc, 10 * wc])).magnitude[0, 0]
    assert 20 * np.log10(mid[1]) == pytest.approx(-10 * np.log10(2), abs=1e-9)
    hi = ct.frequency_response(f, np.array([10, 100, 1000]) * wc).magnitude[0, 0]
    assert 20 * np.log10(hi[2] / hi[1]) == pytest.approx(-40.0, abs=1e-3)
    assert 20 * np.log10(hi[1] / hi[0]) == pytest.approx(-40.0, abs=1e-2)
    # Its poles: wc exp(+-3 i pi / 4), twice.
    expected = np.sort_complex(np.repeat(wc * np.exp(np.array([3j, -3j]) * np.pi / 4), 2))
    np.testing.assert_allclose(np.sort_complex(f.poles()), expected, rtol=1e-10)
    assert f.output_labels == ["theta_f", "w_L_f"] and f.input_labels == ["theta", "w_L"]


@pytest.mark.parametrize("bad", [0.0, -1.0, np.inf, np.nan])
def test_butterworth_refuses_a_bad_cutoff(bad):
    with pytest.raises(ValueError, match="cutoff"):
        cmp.butterworth_lowpass(bad, ["theta"])


# ------------------------------------------------------------------ LQG with roll-off


@pytest.mark.parametrize("n", [1, 2, 4])
def test_lqg_rolloff_on_its_design_model_is_stable_by_separation(n):
    design = plant_model("modal", n)
    c = cmp.lqg_rolloff(design)
    omega_n = design.frequencies[1 + n]
    wc = c.settings["cutoff_rad_s"]
    assert wc == pytest.approx(cmp.ROLLOFF_MULTIPLE * omega_n)
    ev = evaluate_design(c, plant_model("modal", 8))
    assert ev.spectral_abscissa_design < 0
    # Separation: the loop's eigenvalues contain those of the LQR loop A - B K (K the LQR gain of
    # lqr_observer) and the filter's poles wc exp(+-3 i pi / 4).
    lqr = lqr_observer(design)
    Cp, names = design.measurement_rows(True)
    plant = design.state_space(ACTUATORS, Cp, np.zeros_like(Cp), names)
    K = -np.asarray(lqr.system.C)
    expected = np.concatenate([np.linalg.eigvals(plant.A - plant.B @ K),
                               np.repeat(wc * np.exp(np.array([3j, -3j]) * np.pi / 4), len(names))])
    got = ev.eigenvalues_design
    for lam in expected:
        assert np.min(np.abs(got - lam)) <= 1e-6 * max(1.0, abs(lam))


def test_lqg_rolloff_loop_rebuilt_from_the_named_systems():
    # The same closed loop by python-control's feedback on the named controller and the truth's state space.
    design = plant_model("modal", 2)
    truth = plant_model("fd", 20)
    c = cmp.lqg_rolloff(design)
    Cp, names = truth.measurement_rows(True)
    plant = truth.state_space(ACTUATORS, Cp, np.zeros_like(Cp), names)
    assert c.system.input_labels == list(names) and c.system.output_labels == list(ACTUATORS)
    loop = ct.feedback(plant, c.system, sign=+1)
    ref = np.sort_complex(loop.poles())
    got = np.sort_complex(evaluate_design(c, truth).eigenvalues_truth)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())


@pytest.mark.parametrize("n", [1, 2, 4])
def test_lqg_rolloff_instability_is_the_links_not_the_grids(n, fd80, modal20):
    # Evidence, not expected values: the undamped FD truth (N = 80) and the modal truth (20 modes) are
    # independent discretisations of the link; where they agree on the growth rate and on the frequency
    # of the deciding eigenvalue, and that frequency is a few of the link's lowest modes, the instability
    # belongs to the link. Measured (default cutoff 5 omega_n): abscissa 25.0, 117.3, 244.1 1/s (n = 1, 2, 4)
    # on both truths, at 116, 915 and 671 rad/s, against the FD grid's top frequency of 8.7e4 rad/s.
    c = cmp.lqg_rolloff(plant_model("modal", n))
    evs = [evaluate_design(c, t) for t in (fd80, modal20)]
    worst = [ev.eigenvalues_truth[np.argmax(ev.eigenvalues_truth.real)] for ev in evs]
    assert evs[0].spectral_abscissa_truth == pytest.approx(evs[1].spectral_abscissa_truth, rel=1e-2)
    assert abs(worst[0].imag) == pytest.approx(abs(worst[1].imag), rel=1e-2)
    assert abs(worst[0].imag) < fd80.frequencies[2 + 8]  # among the link's lowest modes


# ------------------------------------------------------------------ collocated rate feedback


def _pd_only_stiffness():
    """The paper's parameters with the rigid loops' rate gains set to zero (their PD's stiffness kept)."""
    return paper().replace(proposed={"kd1": 0.0, "kd2": 0.0})


@pytest.mark.parametrize("zeta", [1e-3, 4e-3])
def test_rate_feedback_damps_one_mode_as_the_closed_form(zeta):
    # Modal model with one flexible mode; rigid loops as springs kp1, kp2 only, so that the only damping is
    # the tip's. phi: the mass-normalised first flexible mode of (K + diag(kp1, kp2, 0), M) from scipy.
    params = _pd_only_stiffness()
    design = plant_model("modal", 1, params)
    so = design.second_order
    K = so.stiffness.copy()
    K[0, 0] += params.proposed.kp1
    K[1, 1] += params.proposed.kp2
    w2, shapes = scipy.linalg.eigh(K, so.mass)
    # Three modes; the flexible one carries most of its kinetic energy in the link coordinate.
    link = [shapes[2:, i] @ so.mass[2:, 2:] @ shapes[2:, i] for i in range(3)]
    i = int(np.argmax(link))
    assert link[i] > 0.5
    omega, phi = np.sqrt(w2[i]), shapes[:, i]
    phi_L = so.output_matrix[2] @ phi
    k = 2 * zeta * omega / phi_L**2
    ev = evaluate_design(cmp.collocated_rate(design, params, gain=k), plant_model("modal", 2, params))
    lam = ev.eigenvalues_design[np.argmin(np.abs(ev.eigenvalues_design - 1j * omega))]
    got = -lam.real / abs(lam)
    # First order in k: the error is O(zeta^2) relative to zeta's size, well below 1 %.
    assert got == pytest.approx(k * phi_L**2 / (2 * omega), rel=1e-2)
    assert got == pytest.approx(zeta, rel=1e-2)


def test_rate_gain_gives_the_first_mode_its_damping():
    # rate_gain's k gives the first flexible mode of the loaded design model the requested damping ratio
    # to first order in k (checked small, where the first order holds).
    params = _pd_only_stiffness()
    design = plant_model("modal", 1, params)
    c = cmp.collocated_rate(design, params, damping=2e-3)
    ev = evaluate_design(c, plant_model("modal", 2, params))
    omega, _ = cmp.first_flexible_mode(design)
    lam = ev.eigenvalues_design[np.argmin(np.abs(ev.eigenvalues_design - 1j * omega))]
    assert -lam.real / abs(lam) == pytest.approx(2e-3, rel=1e-2)


@pytest.mark.parametrize("truth_spec", [("fd", 20), ("fd", 40), ("fd", 80), ("modal", 20)])
def test_rate_feedback_is_passive_and_stable_on_every_undamped_truth(truth_spec):
    truth = plant_model(*truth_spec)
    assert truth.eta == 0 and truth.zeta == 0
    c = cmp.collocated_rate(plant_model("modal", 2))
    B = c.actuation(truth)
    C = c.measurement(truth)
    Dk = np.asarray(c.system.D)
    nq = truth.nq
    # The loop's added stiffness and damping, -B D_k C split in its position and rate parts.
    added = -B @ Dk @ C
    Kc, Dc = added[:, :nq], added[:, nq:]
    for mat in (Kc, Dc):
        np.testing.assert_allclose(mat, mat.T, atol=1e-12 * np.abs(mat).max())  # collocated and dual
        assert np.linalg.eigvalsh(0.5 * (mat + mat.T)).min() >= -1e-12 * np.abs(mat).max()
    so = truth.second_order
    Kt = so.stiffness + Kc
    assert np.linalg.eigvalsh(0.5 * (Kt + Kt.T)).min() > 0  # the PD holds theta and r: no rigid mode left
    # Energy E = q_t' M q_t / 2 + q' (K + Kc) q / 2 decays as -q_t' Dc q_t <= 0: no eigenvalue right of
    # the axis. The eigenvalues, recomputed from the quadratic eigenproblem of the second-order form:
    Z, eye = np.zeros((nq, nq)), np.eye(nq)
    ref = scipy.linalg.eigvals(np.block([[Z, eye], [-Kt, -(so.damping + Dc)]]), np.block([[eye, Z], [Z, so.mass]]))
    ev = evaluate_design(c, truth)
    assert ev.eigenvalues_truth.size == ref.size
    assert ev.spectral_abscissa_truth == pytest.approx(ref.real.max(), abs=10 * stability_tolerance(ref))
    assert ev.stable_truth and ref.real.max() <= stability_tolerance(ref)


def test_rate_feedback_is_one_law_for_every_design_order():
    gains = [cmp.collocated_rate(plant_model("modal", n)).settings["gain"] for n in (1, 2, 4)]
    # The gain comes from the first mode only; it moves with n only as the modal model's first mode does.
    np.testing.assert_allclose(gains, gains[0], rtol=1e-2)


@pytest.mark.parametrize("kwargs,match", [({"gain": -1.0}, "gain"), ({"gain": np.nan}, "gain"),
                                          ({"damping": 0.0}, "damping"), ({"damping": 1.5}, "damping")])
def test_rate_feedback_refuses_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cmp.collocated_rate(plant_model("modal", 1), **kwargs)


# ------------------------------------------------------------------ evaluations on the study's truths


def test_comparator_evaluations_on_the_truths():
    evs = cmp.comparator_evaluations(intervals=(20,), modal_truth_modes=6, orders=(1, 2))
    assert [(e.kind, e.design_modes, e.truth_model, e.truth_size) for e in evs] == [
        (kind, n, model, size) for n in (1, 2) for kind in ("lqg_rolloff", "collocated_rate", "residual_mode_filter")
        for model, size in (("fd", 20), ("modal", 6))]
    d = evs[0].as_dict()
    assert d["kind"] == "lqg_rolloff" and d["settings"]["cutoff_rad_s"] > 0


def test_comparator_evaluations_refuse_a_small_modal_truth():
    with pytest.raises(ValueError, match="modal_truth_modes = 2"):
        cmp.comparator_evaluations(intervals=(20,), modal_truth_modes=2, orders=(1, 2))


def test_lqg_rolloff_without_the_filter_in_the_design_is_the_lqg_after_the_filter():
    # K(s) F(s): the plain LQG's frequency response times the Butterworth closed form on every column.
    design = plant_model("modal", 2)
    c = cmp.lqg_rolloff(design, filter_in_design=False, multiple=3.0)
    wc = c.settings["cutoff_rad_s"]
    assert wc == pytest.approx(3.0 * design.frequencies[3])
    lqg = lqr_observer(design)
    omega = np.array([0.1, 1.0, 10.0]) * wc
    got = ct.frequency_response(c.system, omega).complex
    base = ct.frequency_response(lqg.system, omega).complex
    s = 1j * omega
    F = wc**2 / (s**2 + np.sqrt(2) * wc * s + wc**2)
    np.testing.assert_allclose(got, base * F[None, None, :], rtol=1e-8, atol=1e-10 * np.abs(base).max())


def test_lqg_rolloff_controller_rolls_off_two_orders_faster_than_the_lqg():
    # The plain LQG (strictly proper) falls at -20 dB/decade far above its poles; after a second-order
    # low-pass, at -60 dB/decade: each measurement-to-actuator gain, between 100 and 1000 times its poles.
    design = plant_model("modal", 1)
    c = cmp.lqg_rolloff(design)
    lqg = lqr_observer(design)
    wc = c.settings["cutoff_rad_s"]
    top = max(np.abs(np.linalg.eigvals(np.asarray(c.system.A))).max(), wc)
    omega = np.array([1e2, 1e3, 2e3]) * top
    for sysk, slope in ((lqg.system, -20.0), (c.system, -60.0)):
        mag = ct.frequency_response(sysk, omega).magnitude
        big = mag[..., 0] > 1e-9 * mag[..., 0].max()  # the channels that do not vanish
        db = 20 * np.log10(mag[..., 1][big] / mag[..., 0][big])
        np.testing.assert_allclose(db, slope, atol=0.05)


# ------------------------------------------------------------------ the residual-mode filter


@pytest.mark.parametrize("n", [1, 2])
def test_the_residual_mode_filter_cancels_the_residual_modes_it_models(n):
    """On the (n + 2)-mode truth, the plant's own two highest modes (scipy's eigh, hub and cart free) are
    what the filter predicts: the LQR + Kalman design, unstable there, becomes marginal, its residual modes
    left at their own frequencies (neither controlled nor observed once cancelled)."""
    params = paper()
    design = plant_model("modal", n, params)
    truth = plant_model("modal", n + 2, params)
    rmf = cmp.residual_mode_filter(design, params)
    plain = evaluate_design(lqr_observer(design, params), truth)
    filtered = evaluate_design(rmf, truth)
    assert plain.spectral_abscissa_truth > 1.0                       # spillover of the two residual modes
    s = filtered.eigenvalues_truth
    assert filtered.spectral_abscissa_truth < 1e-6 * np.abs(s).max()  # marginal: a double undamped pair
    so = truth.second_order
    omega = np.sqrt(scipy.linalg.eigh(so.stiffness, so.mass, eigvals_only=True)[-2:])
    assert rmf.settings["residual_frequencies_rad_s"] == pytest.approx(list(omega), rel=1e-12)
    for w in omega:   # each residual mode is in the loop twice (the plant's and the filter's), undamped
        near = s[np.abs(s - 1j * w) < 1e-6 * w]
        assert near.size == 2
    # with the filter's model wrong (the residual modes of another link) the cancellation is lost
    other = cmp.residual_mode_filter(design, params.replace(plant={"EI": 2 * params.plant.EI}))
    assert evaluate_design(other, truth).spectral_abscissa_truth > 1e-3


def test_the_residual_mode_filter_refuses_a_bad_count():
    with pytest.raises(ValueError, match="residual"):
        cmp.residual_mode_filter(plant_model("modal", 1), residual=0)
