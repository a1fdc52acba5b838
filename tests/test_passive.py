"""The sampled free-end law with the piezo's passive part (spillover.passive)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from vfm_analysis.model.params import paper
from vfm_analysis.spillover.models import plant_model, realisation_eigenvalues, sampled_eigenvalues
from vfm_analysis.spillover.passive import (
    lowpass_cutoff_hz,
    paper_sampled_passive,
    sampled_loop,
    sampled_loop_eigenvalues,
)


def matched_distance(a, b):
    """Largest |a_i - b_j| over the best one-to-one pairing of two equal-sized sets."""
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


@pytest.mark.parametrize("filt", [None, "modal_lowpass"])
def test_the_active_form_is_the_existing_sampled_realisation(filt):
    truth = plant_model("fd", 16, paper())
    for rate in (1e3, 1e4):
        ours, r1 = sampled_loop_eigenvalues(truth, rate, filter=filt)
        theirs, r2 = sampled_eigenvalues(truth, rate, filt)
        assert r1 == pytest.approx(r2, rel=1e-12)
        assert matched_distance(np.exp(ours / rate), np.exp(theirs / rate)) < 1e-10


@pytest.mark.parametrize("intervals,rate", [(10, 1e3), (20, 1e4), (20, 2e2)])
def test_with_c2_passive_and_nothing_else_sampled_the_sampled_loop_is_the_continuous_loop(intervals, rate):
    """kp4 = kd4 = 0: nothing is held, so the one-period map is e^(A T) of the continuous free-end loop.

    The continuous eigenvalues come from the weak-form realisation of (26) from the free end
    (models.realisation_eigenvalues: curvature rows, double integrals), assembled apart from the
    sampled loop's (h_L^2/beta_L) Khat.
    """
    params = paper().replace(proposed={"kp4": 0.0, "kd4": 0.0})
    truth = plant_model("fd", intervals, params)
    z = np.linalg.eigvals(sampled_loop(truth, rate, passive_piezo=True).matrix)
    s = realisation_eigenvalues(truth, "free_end")
    z_link = z[np.abs(z) > 1e-8]                 # the held-sample states are at z = 0
    assert z_link.size == s.size and np.sum(np.abs(z) <= 1e-8) == intervals
    assert matched_distance(z_link, np.exp(s / rate)) < 1e-9
    # whereas the same loop with c2 w_xx sampled is not e^(A T) of it
    z_active = np.linalg.eigvals(sampled_loop(truth, rate).matrix)
    assert matched_distance(z_active[np.argsort(-np.abs(z_active))][: s.size], np.exp(s / rate)) > 1e-3


def test_the_passive_sampled_loop_tends_to_the_continuous_law_as_the_period_shrinks():
    truth = plant_model("fd", 10, paper())
    s_cont = realisation_eigenvalues(truth, "free_end")
    slow = np.sort_complex(s_cont[np.abs(s_cont) < 200])
    errors = []
    for rate in (1e4, 1e5):
        s, _ = sampled_loop_eigenvalues(truth, rate, passive_piezo=True)
        near = [s[np.argmin(np.abs(s - x))] for x in slow]
        errors.append(max(abs(a - b) for a, b in zip(near, slow)))
    assert errors[1] < 0.2 and errors[1] < errors[0] / 5      # first order in T (a hold lag)


def test_the_cutoff_is_a_parameter():
    truth = plant_model("fd", 20, paper())
    default = sampled_loop(truth, 1e4, filter="modal_lowpass")
    explicit = sampled_loop(truth, 1e4, filter="modal_lowpass", cutoff_hz=1e3)
    assert default.cutoff_hz == 1e3 and np.array_equal(default.matrix, explicit.matrix)
    kept = [sampled_loop(truth, 1e4, filter="modal_lowpass", cutoff_hz=c).kept_modes for c in (100.0, 300.0, 1e3)]
    assert kept[0] < kept[1] < kept[2]
    # a cutoff above every mode keeps them all: the unfiltered loop
    everything = sampled_loop(truth, 1e4, filter="modal_lowpass", cutoff_hz=1e9)
    assert everything.kept_modes == 20
    assert np.allclose(everything.matrix, sampled_loop(truth, 1e4).matrix, rtol=1e-9, atol=1e-9)
    assert lowpass_cutoff_hz(5e3) == 500.0
    with pytest.raises(ValueError, match="cutoff_hz"):
        sampled_loop(truth, 1e4, cutoff_hz=300.0)
    with pytest.raises(ValueError, match="cutoff_hz"):
        sampled_loop(truth, 1e4, filter="modal_lowpass", cutoff_hz=-1.0)
    with pytest.raises(ValueError, match="sample_rate"):
        sampled_loop(truth, 0.0)
    with pytest.raises(ValueError, match="FD truth"):
        sampled_loop(plant_model("modal", 4, paper()), 1e4)


def test_the_evaluation_carries_the_contract_fields():
    ev = paper_sampled_passive(16, 1e4, paper(), filter="modal_lowpass", cutoff_hz=300.0)
    d = ev.as_dict()
    assert d["passive_piezo"] is True and d["filter"] == {"kind": "modal_lowpass", "cutoff_hz": 300.0}
    assert d["kind"] == "paper_sampled" and d["sample_rate_hz"] == 1e4
    plain = paper_sampled_passive(16, 1e4, paper(), passive_piezo=False).as_dict()
    assert plain["passive_piezo"] is False and plain["filter"] is None


def test_the_passive_form_removes_the_sampling_instability_on_a_coarse_grid():
    # N = 20, 10 kHz, undamped: the whole voltage sampled grows; with c2 w_xx from the layer it does not
    for intervals in (16, 20):
        truth = plant_model("fd", intervals, paper())
        active, _ = sampled_loop_eigenvalues(truth, 1e4)
        passive, _ = sampled_loop_eigenvalues(truth, 1e4, passive_piezo=True)
        assert active.real.max() > 10 and passive.real.max() < 0


@pytest.mark.parametrize("rate", [1e3, 1e4])
@pytest.mark.parametrize("passive", [False, True])
def test_the_hold_lag_rule_separates_stable_from_unstable_cutoffs(rate, passive):
    """Below the rule's cutoff (0.7 x) the filtered sampled loop is stable, above it (1.5 x) it grows."""
    from vfm_analysis.spillover.passive import hold_lag_cutoff_hz

    truth = plant_model("fd", 40, paper())
    rule = hold_lag_cutoff_hz(paper(), rate, passive_piezo=passive)
    below, _ = sampled_loop_eigenvalues(truth, rate, passive_piezo=passive, filter="modal_lowpass",
                                        cutoff_hz=0.7 * rule)
    above, _ = sampled_loop_eigenvalues(truth, rate, passive_piezo=passive, filter="modal_lowpass",
                                        cutoff_hz=1.5 * rule)
    assert below.real.max() < 1e-3 < 1.0 < above.real.max()


def test_the_hold_lag_rule_by_hand():
    from vfm_analysis.spillover.passive import hold_lag_cutoff_hz

    p = paper()
    # passive: f_s / 4 on the EI link, sqrt(0.12 / 0.2) of it on the EI_eff modes the filter selects
    assert hold_lag_cutoff_hz(p, 1e4, passive_piezo=True) == pytest.approx(2500 * np.sqrt(0.6), rel=1e-12)
    # sampled: at slow sampling 0.1 omega^2 T ~ kd4 / (2 rho) = 125 1/s, omega ~ sqrt(1250 f_s); the exact root
    # of 125 cos(omega T) = 0.2 omega sin(omega T / 2) lies below it
    f = hold_lag_cutoff_hz(p, 1e5, passive_piezo=False) / np.sqrt(0.6)
    omega = 2 * np.pi * f
    assert 125 * np.cos(omega * 1e-5) == pytest.approx(0.2 * omega * np.sin(omega * 5e-6), rel=1e-8)
    assert omega < np.sqrt(1250 * 1e5)
    with pytest.raises(ValueError, match="kd4"):
        hold_lag_cutoff_hz(p.replace(proposed={"kd4": 0.0}), 1e4, passive_piezo=False)


def test_the_cutoff_map_rechecks_the_cells_next_to_its_stability_boundary():
    import dataclasses

    from vfm_analysis.spillover.cutoff_map import check_map_row, cutoff_map_row
    from vfm_analysis.spillover.passive import SampledLoopSpec
    from vfm_analysis.spillover.verdicts import _map_verdict

    params = paper()
    row = cutoff_map_row(plant_model("fd", 16, params), 1e3, passive_piezo=False)
    checked = check_map_row(row, plant_model("fd", 32, params))
    assert [dataclasses.replace(p, check_intervals=None, check_stable=None, check_critical_zeta=None,
                                resolved=None) for p in checked] == list(row)      # the first grid is untouched
    done = [p for p in checked if p.resolved is not None]
    rule = next(p for p in checked if p.origin == "rule")
    assert rule in done and all(p.check_intervals == 32 for p in done)
    boundary = [i for i in range(len(row) - 1) if row[i].stable != row[i + 1].stable]
    assert {i for i, p in enumerate(checked) if p.resolved is not None} >= {j for i in boundary for j in (i, i + 1)}
    for p in done:   # the second grid's own answer, solved apart here
        loop = SampledLoopSpec.make(1e3, "modal_lowpass", cutoff_hz=p.cutoff_hz)
        s = loop.eigenvalues(plant_model("fd", 32, params))
        assert p.check_stable == bool(s.real.max() <= 1e-10 * np.abs(s).max())
    # a second "grid" that differs (no damper in the law: the held loop is unstable at every cutoff) marks the
    # stable cells it checks unresolved, and the verdict says so
    other = plant_model("fd", 32, params.replace(proposed={"kd4": 0.0}))
    bad = check_map_row(row, other)
    assert any(p.resolved is False for p in bad)
    assert "unresolved" in _map_verdict(bad).text
    planted = tuple(dataclasses.replace(p, resolved=False) if p.origin == "rule" else p for p in checked)
    assert "second grid differs" in _map_verdict(planted).heading
    assert "second grid differs" not in _map_verdict(tuple(dataclasses.replace(p, resolved=True) if p.origin == "rule"
                                                           else p for p in checked)).heading
