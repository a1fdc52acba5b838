"""Spillover measures and the paper's control on truth models."""

import dataclasses
import json

import numpy as np
import pytest
import scipy.linalg

from vfm_analysis import paper
from vfm_analysis.cli import main
from vfm_analysis.linear import models
from vfm_analysis.model import fd
from vfm_analysis.spillover import models as sp
from vfm_analysis.spillover import simulation as ss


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
    # Every oscillatory flexible mode decays at least at the distributed damper's rate kd4 / (2 rho).
    flexible = ev.eigenvalues[np.abs(ev.eigenvalues.imag) > 100]
    assert np.max(flexible.real) < -0.99 * params.proposed.kd4 / (2 * params.plant.rho)


def test_first_two_link_modes_of_the_paper_loop_are_overdamped(params):
    """Hub and cart held: the link block has two slow real branches, not 125 1/s (issue 10)."""
    from vfm_analysis.spillover.verdicts import link_block_rates

    rates = link_block_rates(params, 80)
    assert rates["overdamped"]
    slow = sorted(-s.real for s in rates["slowest"])
    # Independent reference: the same link block from the Galerkin (analytic clamped modes) model.
    so = models.second_order("proposed", "modal", params, modes=12)
    A, _ = sp._first_order(so.mass[2:, 2:], so.damping[2:, 2:], so.stiffness[2:, 2:], np.zeros((12, 1)))
    ref = np.linalg.eigvals(A)
    ref = np.sort(-ref.real[np.abs(ref.imag) < 1e-9])[:2]
    # FD at N = 80 against 12 modes: both discretisation errors are below 1e-3 relative for these modes.
    assert np.allclose(slow, ref, rtol=5e-3)
    assert 1.0 < slow[0] < 5.0 and 10.0 < slow[1] < 50.0  # "near -2.5 and -23 1/s" of the issue
    assert rates["slowest_oscillatory_decay"] == pytest.approx(params.proposed.kd4 / (2 * params.plant.rho), rel=1e-3)


def test_weak_form_of_the_curvature_feedback_restores_EI(params):
    # With kp4 = kd4 = 0 the voltage is c2 w_xx; through the piezo's weak form it must give exactly the
    # closed loop that linear.py assembles independently from (11) and (38): EI instead of EI_eff.
    p = params.replace(proposed={"kp4": 0.0, "kd4": 0.0})
    weak = np.sort_complex(sp.paper_patches(20, None, p).eigenvalues)
    reference = np.sort_complex(np.linalg.eigvals(models.state_space("proposed", "fd", p, intervals=20).A))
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
                 "--sample-rates", "1e5", "--modal-truth", "6", "--no-simulate", "--convergence-intervals", "20,40",
                 "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    kinds = {d["kind"] for d in summary["designs"]}
    assert kinds == {"lqr_observer", "modal_pd", "lqg_rolloff", "collocated_rate", "residual_mode_filter", "paper",
                     "paper_patches", "paper_sampled"}
    for d in summary["designs"]:
        for key in ("name", "kind", "design_modes", "patches", "truth", "spectral_abscissa_design",
                    "spectral_abscissa_truth", "realisation", "sample_rate", "reduction", "critical_damping",
                    "convergence"):
            assert key in d
        assert set(d["truth"]) >= {"model", "intervals", "eta", "zeta"}
        assert d["truth"]["eta"] == 0 and d["truth"]["zeta"] == 0
        crit = d["critical_damping"]
        assert set(crit) >= {"eta", "zeta", "eta_max", "zeta_max"}
        for which in ("eta", "zeta"):
            assert crit[which] is None or crit[which] >= 0
        if d["kind"].startswith("paper"):
            assert d["realisation"] in ("as_printed", "free_end", "collocated_patches")
            assert d["reduction"] is None
        else:
            assert d["realisation"] is None and d["reduction"] in ("modal", "balanced")
            assert ("hankel_bound" in d) == (d["reduction"] == "balanced")
        if d["truth"]["model"] == "fd" and d["kind"] != "paper":
            assert d["convergence"]["intervals"] == [20, 40]
            assert len(d["convergence"]["critical_eta"]) == 2
    realisations = {(d["realisation"], d["patches"]) for d in summary["designs"] if d["kind"] == "paper_patches"}
    assert realisations == {("as_printed", None), ("as_printed", 2), ("free_end", None), ("free_end", 2),
                            ("collocated_patches", 2)}
    assert {d["sample_rate"] for d in summary["designs"] if d["kind"] == "paper_sampled"} == {1e5}
    # CSV rows are distinguishable by their columns.
    import csv as _csv

    rows = list(_csv.DictReader((out / "spillover.csv").read_text().splitlines()))
    columns = ("kind", "design_modes", "reduction", "observer_scale", "strain", "realisation", "patches",
               "sample_rate_hz", "passive_piezo", "filter", "filter_cutoff_hz", "truth_model", "truth_size")
    keys = [tuple(r[k] for k in columns) for r in rows]
    assert len(keys) == len(set(keys)) == len(summary["designs"])
    assert json.loads((out / "spillover.json").read_text()) == summary
    assert (out / "abscissa_vs_modes.png").stat().st_size > 0


def test_cli_refuses_bad_lists(tmp_path, capsys):
    code = main(["spillover", "--modes", "0,2", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "positive integers" in err[0]
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------ realisations of (26)


@pytest.mark.parametrize("N", [10, 20, 40, 80])
def test_free_end_realisation_through_the_weak_form_is_the_papers_closed_loop(params, N):
    """(26) from the free end through -(b h/beta) D^T diag(nuc) v equals (11)+(13)+(38) as linear.py assembles it."""
    truth = sp.plant_model("fd", N, params)
    M, D, K = sp.realisation_matrices(truth, "free_end")
    ref = models.second_order("proposed", "fd", params, intervals=N)
    # To rounding: entries of K reach EI * 6/dx^4 ~ 1e8 at N = 80; 1e-13 relative is a few ulps.
    assert np.allclose(M, ref.mass, rtol=0, atol=1e-15)
    assert np.max(np.abs(K - ref.stiffness)) <= 1e-13 * np.max(np.abs(ref.stiffness))
    assert np.max(np.abs(D - ref.damping)) <= 1e-13 * np.max(np.abs(ref.damping))
    # ... and as printed it is not: the linear function of x it adds acts at the free end only.
    _, _, Kp = sp.realisation_matrices(truth, "as_printed")
    diff = np.abs(Kp - ref.stiffness) > 1e-9 * np.max(np.abs(ref.stiffness))
    assert diff.any()


def test_double_integrals_from_either_end_are_second_order_and_exact_for_constants(params):
    L = params.plant.L
    for N in (10, 40):
        grid = fd.Grid.make(params.plant, N)
        one = np.ones(N)
        x = grid.x
        assert np.allclose(sp.double_integral_matrix(grid, "free_end") @ one, (L - x) ** 2 / 2, atol=1e-15)
    # w = cos(k x): int_x^L int_chi^L w = (cos(kL) - cos(kx))/k^2 + (L - x) sin(kL)/k  (by hand).
    k = 3.0
    errors = []
    for N in (20, 40, 80):
        grid = fd.Grid.make(params.plant, N)
        x = grid.x
        exact = (np.cos(k * L) - np.cos(k * x)) / k**2 + (L - x) * np.sin(k * L) / k
        errors.append(np.max(np.abs(sp.double_integral_matrix(grid, "free_end") @ np.cos(k * grid.nodes) - exact)))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(rates > 1.8)
    # From the clamp, w = sin(k x) (w(0) = 0): int_0^x int_0^chi w = x/k - sin(kx)/k^2.
    errors = []
    for N in (20, 40, 80):
        grid = fd.Grid.make(params.plant, N)
        exact = grid.x / k - np.sin(k * grid.x) / k**2
        errors.append(np.max(np.abs(sp.double_integral_matrix(grid, "clamp") @ np.sin(k * grid.nodes) - exact)))
    assert np.all(np.log2(np.array(errors[:-1]) / np.array(errors[1:])) > 1.8)


def test_collocated_patch_law_is_passive_and_stable(params):
    truth = sp.plant_model("fd", 40, params)
    for P in (1, 2, 4, 8):
        _, D, K = sp.realisation_matrices(truth, "collocated_patches", P)
        # Symmetric additions (collocated): K and D stay symmetric, D positive semi-definite.
        assert np.allclose(K, K.T, atol=1e-9 * np.abs(K).max())
        assert np.allclose(D, D.T, atol=1e-9 * np.abs(D).max())
        assert np.min(np.linalg.eigvalsh(0.5 * (D + D.T))) > -1e-9 * np.abs(D).max()
        assert sp.paper_patches(patches=P, realisation="collocated_patches", truth=truth).stable


def test_realisation_arguments_are_checked(params):
    truth = sp.plant_model("fd", 20, params)
    with pytest.raises(ValueError, match="realisation"):
        sp.realisation_matrices(truth, "sideways")
    with pytest.raises(ValueError, match="patches"):
        sp.realisation_matrices(truth, "collocated_patches")
    with pytest.raises(ValueError, match="filter"):
        sp.sampled_eigenvalues(truth, 1e3, "gaussian")


# ------------------------------------------------------------------ critical damping


def _unstable_for_every_damping(params):
    """A modal PD whose theta loop has a negative stiffness: a rigid-body instability no link damping reaches."""
    c = sp.modal_pd(sp.plant_model("modal", 2, params), params)
    Dk = np.array(c.system.D, dtype=float)
    Dk[0, 0] = +params.proposed.kp1  # tau = +kp1 (theta - theta_d): an unstable real root sqrt(kp1 / J0)
    import control as ct

    system = ct.ss(np.zeros((0, 0)), np.zeros((0, Dk.shape[1])), np.zeros((Dk.shape[0], 0)), Dk)
    return dataclasses.replace(c, system=system)


def test_critical_damping_zero_none_and_a_bracketed_value(params):
    from vfm_analysis.spillover import critical as cr

    truth = sp.plant_model("fd", 20, params)
    stable = cr.critical_damping(cr.LoopSpec.design(sp.modal_pd(sp.plant_model("modal", 2, params), params)),
                                 truth, "eta")
    assert stable.value == 0 and stable.marginal  # passive: residual modes undamped, not growing
    bad = cr.LoopSpec.design(_unstable_for_every_damping(params))
    for which in ("eta", "zeta"):
        c = cr.critical_damping(bad, truth, which)
        assert c.value is None
        assert c.upper == (cr.ETA_MAX if which == "eta" else cr.ZETA_MAX)
    lqr = cr.LoopSpec.design(sp.lqr_observer(sp.plant_model("modal", 2, params), params, strain=False))
    c = cr.critical_damping(lqr, truth, "eta")
    assert c.value is not None and cr.ETA_MIN < c.value < cr.ETA_MAX
    # The answer is stable and 5 % less is not: checked here by direct eigenvalues.
    for value, expect in ((c.value, True), (c.value / (1 + cr.BISECTION_RTOL), False)):
        eig = sp.design_eigenvalues(lqr.controller, truth.damped(eta=value))
        assert bool(np.max(eig.real) <= sp.stability_tolerance(eig)) is expect
    # A guess from a coarser grid reaches the same bracket.
    assert cr.critical_damping(lqr, truth, "eta", guess=c.value * 3).value == pytest.approx(c.value, rel=0.11)


def test_damped_truth_carries_its_damping_into_every_loop(params):
    truth = sp.plant_model("fd", 20, params).damped(eta=1e-5)
    assert truth.eta == 1e-5 and truth.zeta == 0
    ops = models.fd_operators(params.replace(plant={"eta": 1e-5}).plant, 20)
    assert np.allclose(truth.second_order.damping[2:, 2:], ops.damping)
    ev = sp.paper_on_truth(truth=truth)
    assert ev.truth_eta == 1e-5
    # The paper's loop with damping: its oscillatory modes decay faster than undamped.
    und = sp.paper_on_truth(truth=sp.plant_model("fd", 20, params))
    assert np.max(ev.eigenvalues[np.abs(ev.eigenvalues.imag) > 100].real) < \
        np.max(und.eigenvalues[np.abs(und.eigenvalues.imag) > 100].real)


# ------------------------------------------------------------------ verdicts


@pytest.fixture(scope="module")
def small_study():
    from vfm_analysis.spillover.study import run

    return run(intervals=20, modes=(2,), patches=(2,), paper_intervals=(10, 20), observer_scales=(1.0,),
               sample_rates=(1e4,), modal_truth_modes=8, convergence_intervals=(20, 40), simulate=False,
               progress=False)


def _plant_unstable(ev, rate=5.0):
    """The same evaluation with one planted eigenvalue growing at ``rate`` [1/s]."""
    planted = np.append(ev.eigenvalues, rate + 300j)
    return dataclasses.replace(ev, eigenvalues=planted, spectral_abscissa=float(np.max(planted.real)))


def test_verdicts_flip_with_a_planted_instability(small_study):
    from vfm_analysis.spillover.verdicts import verdicts

    v = verdicts(small_study)
    assert v["paper_model"].status == "holds"
    assert v["realisation"].status == "free_end_is_paper"
    assert v["truncation"].status == "spills"
    papers = tuple(_plant_unstable(p) if p.variant == "distributed" and p.intervals == 20 else p
                   for p in small_study.paper)
    planted = dataclasses.replace(small_study, paper=papers)
    w = verdicts(planted)
    assert w["paper_model"].status == "fails"
    assert w["paper_model"].heading != v["paper_model"].heading
    assert w["realisation"].status == "free_end_differs"  # the free-end loop no longer equals the paper's
    assert w["answer"].status == "fails"
    # Truncation designs made stable on the truth: the verdict says there is no spillover.
    calm = tuple(dataclasses.replace(d, spectral_abscissa_truth=-1.0,
                                     eigenvalues_truth=-1.0 - np.abs(d.eigenvalues_truth))
                 for d in small_study.designs)
    assert verdicts(dataclasses.replace(small_study, designs=calm))["truncation"].status == "no_spillover"


def test_convergence_verdict_flips_when_a_value_moves(small_study):
    from vfm_analysis.spillover import critical as cr
    from vfm_analysis.spillover.verdicts import verdicts

    stab = list(small_study.paper_stability)
    i = next(i for i, p in enumerate(small_study.paper)
             if p.variant == "patches" and p.realisation == "free_end" and p.patches is None)
    c = stab[i].convergence
    moved = dataclasses.replace(c, abscissa=(-1.0, -7.0))  # planted: the rate changes 7-fold from N = 20 to 40
    stab[i] = dataclasses.replace(stab[i], convergence=moved)
    before = verdicts(small_study)["convergence"].text
    after = verdicts(dataclasses.replace(small_study, paper_stability=tuple(stab)))["convergence"]
    assert "from the free end, distributed (rate, grids disagree)" in after.text
    assert "from the free end, distributed (rate" not in before
    assert cr.Convergence((1, 2), (-1.0, -1.05), (), ()).abscissa_converged


def test_report_renders_the_verdicts_it_is_given(small_study):
    from vfm_analysis.reporting.spillover import render
    from vfm_analysis.spillover.verdicts import verdicts

    text = render(small_study, "figs")
    for item in verdicts(small_study).items:
        assert item.heading in text
    assert "125 1/s for every N" not in text


def test_a_design_on_any_reduced_model_reuses_the_same_measures(params, fd_truth):
    """design_plant: a design model built from any reduced second-order model goes through the same path."""
    from vfm_analysis.spillover import critical as cr

    modal_design = sp.plant_model("modal", 2, params)
    other = sp.design_plant(modal_design.second_order, modal_design.ops, params, modal_design.strain_rows,
                            reduction="balanced")
    assert other.reduction == "balanced"
    a = sp.evaluate(sp.lqr_observer(modal_design, params, strain=False), fd_truth)
    b = sp.evaluate(sp.lqr_observer(other, params, strain=False), fd_truth)
    assert b.reduction == "balanced" and b.as_dict()["reduction"] == "balanced"
    assert b.spectral_abscissa_truth == pytest.approx(a.spectral_abscissa_truth, rel=1e-9)
    loop = cr.LoopSpec.design(sp.lqr_observer(other, params, strain=False))
    assert cr.critical_damping(loop, fd_truth, "zeta").value is not None


def test_spillover_reads_the_truth_damping_from_the_config(tmp_path, capsys):
    cfg = tmp_path / "damped.toml"
    cfg.write_text("[plant]\neta = 2e-6\nzeta = 0.001\n", encoding="utf-8")
    out = tmp_path / "sp"
    code = main(["spillover", "--intervals", "20", "--modes", "2", "--patches", "2", "--paper-intervals", "10",
                 "--sample-rates", "1e4", "--modal-truth", "6", "--no-simulate", "--convergence-intervals", "none",
                 "--config", str(cfg), "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert {(d["truth"]["eta"], d["truth"]["zeta"]) for d in summary["designs"]} == {(2e-6, 0.001)}
    assert summary["settings"]["eta"] == 2e-6
    assert all(d["convergence"] is None for d in summary["designs"])


def test_patch_and_sampling_verdicts_follow_the_data(small_study):
    from vfm_analysis.spillover.verdicts import verdicts

    v = verdicts(small_study)
    assert v["patches"].heading == "Patch averages of the paper's law are unstable"
    assert v["sampled"].heading == "The sampled law is unstable undamped"

    def calm(p):
        if p.variant == "distributed" or (p.variant == "patches" and p.patches is None):
            return p
        s = -1.0 - np.abs(p.eigenvalues.real) + 1j * p.eigenvalues.imag
        return dataclasses.replace(p, eigenvalues=s, spectral_abscissa=float(np.max(s.real)))

    w = verdicts(dataclasses.replace(small_study, paper=tuple(calm(p) for p in small_study.paper)))
    assert w["patches"].heading == "Patch averages of the paper's law are stable"
    assert w["sampled"].heading == "The sampled law is stable"


def test_the_study_keeps_its_parameters_and_its_verdicts_use_them():
    """The study's own parameters reach its verdicts (they were dropped: the paper's were used instead)."""
    from vfm_analysis.model.params import paper
    from vfm_analysis.spillover.study import run
    from vfm_analysis.spillover.verdicts import verdicts

    p = paper().replace(proposed={"kd4": 40.0})
    study = run(p, intervals=20, modes=(1,), patches=(1,), paper_intervals=(10,), observer_scales=(1.0,),
                sample_rates=(1e4,), sampling_filters=(None,), modal_truth_modes=8, convergence_intervals=(),
                simulate=False, balanced=False, progress=False)
    assert study.params is p
    text = next(v.text for v in verdicts(study).items if v.key == "paper_model")
    assert f"kd4/(2 rho) = {40.0 / (2 * p.plant.rho):.4g} 1/s" in text
    assert f"kd4/(2 rho) = {paper().proposed.kd4 / (2 * p.plant.rho):.4g} 1/s" not in text


@pytest.fixture(scope="module")
def tiny_study():
    from vfm_analysis.spillover.study import run

    return run(intervals=20, modes=(1,), patches=(2,), paper_intervals=(10,), observer_scales=(1.0, 0.01),
               sample_rates=(1e4,), modal_truth_modes=8, convergence_intervals=(), simulate=False, progress=False)


def test_json_entries_have_unique_names_and_explicit_statuses(tiny_study):
    from vfm_analysis.spillover.study import STATUSES

    entries = tiny_study.as_dict()["designs"]
    names = [e["name"] for e in entries]
    assert len(set(names)) == len(names) > 10
    for e in entries:
        crit = e["critical_damping"]
        expected = ("stable" if e["stable_truth"] else
                    "stabilised" if crit["eta"] is not None or crit["zeta"] is not None else "not stabilised")
        assert e["status"] == expected, e["name"]
        assert e["status"] in STATUSES
    assert {e["status"] for e in entries} == set(STATUSES)  # the tiny study has all three


def _planted_resolution(resolved=True, within=True, rate=5.0, frequency=30.0):
    from vfm_analysis.spillover import resolution as rs

    e = rs.TrackedEigenvalue(rates=(rate, rate), frequencies_rad_s=(frequency, frequency), agrees=resolved,
                             below_fraction=True, within_validity=within, intervals=(20, 40))
    return rs.Resolution((20, 40), (1e5, 4e5), rs.RESOLUTION_FRACTION, rs.AGREEMENT_RTOL, (e,))


def test_json_real_link_comparison_follows_the_critical_damping(tiny_study):
    """Planted critical dampings and unstable modes move each entry's real_links class: the ratio at the
    mode against the band where the mode is resolved and inside the validity band, else nothing decided."""
    import dataclasses

    from vfm_analysis.spillover.verdicts import ZETA_BAND

    ev, st = tiny_study.entries()[0]
    assert ev.kind == "lqr_observer" and not ev.stable_truth  # on the short-circuit link: the ratio is zeta

    def entry(zeta, resolution):
        planted = dataclasses.replace(st, zeta=dataclasses.replace(st.zeta, value=zeta), resolution=resolution)
        study = dataclasses.replace(tiny_study, designs=(ev,), design_stability=(planted,), paper=(),
                                    paper_stability=(), balanced=(), balanced_stability=())
        out = study.as_dict()
        assert out["settings"]["damping_band_at_mode"] == list(ZETA_BAND)
        return out["designs"][0]

    out = {z: entry(z, _planted_resolution())["real_links"]["zeta"]
           for z in (None, ZETA_BAND[0] / 2, ZETA_BAND[1] / 2, ZETA_BAND[1] * 2)}
    assert list(out.values()) == ["unstable", "below", "within", "above"]
    e = entry(ZETA_BAND[1] / 2, _planted_resolution())
    assert e["critical_damping"]["zeta_at_unstable_mode"]["zeta"] == pytest.approx(ZETA_BAND[1] / 2, rel=1e-3)
    assert e["unstable_mode"] == {"rate": 5.0, "frequency_rad_s": 30.0, "resolved": True, "within_validity": True}
    assert e["resolved_unstable"] == [[5.0, 30.0]]
    # An unresolved or out-of-band instability decides nothing, whatever its damping.
    assert entry(ZETA_BAND[1] * 2, _planted_resolution(resolved=False))["real_links"]["zeta"] == "unresolved"
    assert entry(ZETA_BAND[1] * 2, _planted_resolution(within=False))["real_links"]["zeta"] == "beyond validity"
    # Without a resolution (one grid) the entry's own unstable eigenvalue is unresolved.
    assert entry(ZETA_BAND[1] * 2, None)["unstable_mode"]["resolved"] is False


# ------------------------------------------------------------------ issue 20: the JSON contract, resolution

CONTRACT_KEYS = ("passive_piezo", "filter", "unstable_mode", "resolved_unstable")


def test_every_entry_carries_the_contract_fields(small_study):
    summary = small_study.as_dict()
    settings = summary["settings"]
    assert settings["parameter_set"] == "paper"
    assert settings["validity_cutoff_rad_s"] == pytest.approx(51.72, rel=1e-3)  # test_timoshenko derives it
    for d in summary["designs"]:
        for key in CONTRACT_KEYS:
            assert key in d, (d["name"], key)
        mode = d["unstable_mode"]
        assert (mode is None) == (d["stable_truth"] and (d["convergence"] is None or
                                                         d["convergence"]["spectral_abscissa"][-1] <= 0)), d["name"]
        if mode is not None:
            assert set(mode) == {"rate", "frequency_rad_s", "resolved", "within_validity"}
        if d["critical_damping"] is not None:
            assert "zeta_at_unstable_mode" in d["critical_damping"]
        if d["kind"] == "paper_sampled":
            assert d["passive_piezo"] in (True, False)
            assert d["filter"] is None or set(d["filter"]) == {"kind", "cutoff_hz"}
        else:
            assert d["passive_piezo"] is None
    forms = {(d["passive_piezo"], (d["filter"] or {}).get("kind")) for d in summary["designs"]
             if d["kind"] == "paper_sampled"}
    assert forms == {(False, None), (True, None), (False, "modal_lowpass"), (True, "modal_lowpass")}


def test_the_passive_form_in_the_study_is_the_passive_loop(small_study):
    """The study's passive entry carries the eigenvalues of passive.sampled_loop on its truth."""
    from vfm_analysis.spillover.passive import sampled_loop_eigenvalues

    ev = next(p for p in small_study.paper if p.variant == "sampled" and p.passive_piezo and p.filter is None)
    s, _ = sampled_loop_eigenvalues(sp.plant_model("fd", ev.intervals, paper()), ev.sample_rate, passive_piezo=True)
    assert np.max(np.abs(np.sort_complex(s) - np.sort_complex(ev.eigenvalues))) == 0.0


def test_a_planted_unresolved_eigenvalue_is_not_converged_and_leaves_the_counts(small_study):
    """A rate that grows with N (and a frequency that doubles) vetoes every converged flag of a loop whose
    grids otherwise agree, and moves the loop from the counted verdicts to the unresolved ones."""
    from vfm_analysis.model.timoshenko import validity_band
    from vfm_analysis.spillover import resolution as rs

    band = validity_band(paper().plant)
    i = next(i for i, p in enumerate(small_study.paper)
             if p.variant == "patches" and p.realisation == "free_end" and p.patches is None)
    st = small_study.paper_stability[i]
    name = small_study.as_dict()["designs"][len(small_study.designs) + i]["name"]

    def entry(resolution, crossing=None):
        stab = list(small_study.paper_stability)
        # without crossings (none computed) the undamped rightmost decides every value
        stab[i] = dataclasses.replace(st, resolution=resolution, crossing={} if crossing is None else crossing)
        summary = dataclasses.replace(small_study, paper_stability=tuple(stab)).as_dict()
        return next(d for d in summary["designs"] if d["name"] == name)

    before = small_study.as_dict()["designs"][len(small_study.designs) + i]
    assert before["convergence"]["converged"] == {"spectral_abscissa": True, "eta": True, "zeta": True}
    background = [-5.0 + 10j, -5.0 - 10j, -3.0]
    grown = rs.resolve({20: np.array(background + [180 + 2e4j, 180 - 2e4j]),
                        40: np.array(background + [216 + 4e4j, 216 - 4e4j])}, {20: 1e7, 40: 4e7}, validity=band)
    after = entry(grown)
    assert after["convergence"]["converged"] == {"spectral_abscissa": False, "eta": False, "zeta": False}
    # the critical dampings are decided by the eigenvalue crossing last: none here (the loop is stable
    # undamped on the finest grid), so the planted undamped eigenvalue vetoes the rate only
    assert st.crossing == {"eta": None, "zeta": None}
    own = entry(grown, st.crossing)
    assert own["convergence"]["converged"] == {"spectral_abscissa": False, "eta": True, "zeta": True}
    assert after["unstable_mode"]["resolved"] is False and after["resolved_unstable"] == []
    assert after["real_links"] == {"eta": "unresolved", "zeta": "unresolved"}
    assert rs.verdict_counts([after]).unresolved == 1 and rs.verdict_counts([after]).counted == 0
    agreed = rs.resolve({20: np.array(background + [215 + 4.0e4j, 215 - 4.0e4j]),
                         40: np.array(background + [216 + 4.01e4j, 216 - 4.01e4j])}, {20: 1e7, 40: 4e7},
                        validity=band)
    kept = entry(agreed)
    assert kept["convergence"]["converged"]["spectral_abscissa"] is True
    assert kept["resolved_unstable"] == [[216.0, 40100.0]]
    assert rs.verdict_counts([kept]) == rs.VerdictCounts(stable=0, unstable_within=0, unstable_beyond=1, unresolved=0)
