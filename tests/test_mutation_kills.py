"""Tests that kill planted bugs and mutants no earlier test saw, each against an independent reference.

Written for ``reports/quality.md``: each test names the derived quantity it
pins and the reference it uses (a planted threshold known exactly, an energy
computed from the stiffness matrix instead of the frequencies, a count made by
hand from planted data).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers_loops import StandInTruth

from vfm_analysis.spillover import critical as cr

# ---------------------------------------------------------------- the critical damping's bisection


class _Threshold:
    """A loop stable exactly from ``eta_c`` on: growth rate eta_c - eta (a pair) and a stable real mode."""

    def __init__(self, eta_c):
        self.eta_c = eta_c

    def eigenvalues(self, truth):
        rate = (self.eta_c - truth.eta) * 1e6
        return np.array([rate + 50j, rate - 50j, -3.0])


@pytest.mark.parametrize("eta_c", [3.7e-9, 2.2e-6, 4.1e-4])
@pytest.mark.parametrize("guess", [None, "near", "far"])
def test_critical_damping_returns_the_stable_end_of_a_bracket_around_a_planted_threshold(eta_c, guess):
    """The answer is stable (>= eta_c) and within BISECTION_RTOL of it, with or without a guess."""
    g = {None: None, "near": eta_c * 1.3, "far": eta_c * 250.0}[guess]
    if g is not None and not cr.ETA_MIN < g < cr.ETA_MAX:
        g = None
    c = cr.critical_damping(_Threshold(eta_c), StandInTruth(), "eta", guess=g)
    assert c.value is not None
    assert eta_c <= c.value <= eta_c * (1.0 + cr.BISECTION_RTOL) * (1 + 1e-12)
    assert not c.marginal and not c.regains_instability
    assert c.abscissa_undamped == pytest.approx(eta_c * 1e6)
    assert (c.lower, c.upper) == (cr.ETA_MIN, cr.ETA_MAX)


def test_critical_damping_ends_of_the_range():
    """Stable undamped -> 0; stable at the smallest value -> that value; unstable at the largest -> None."""
    stable = cr.critical_damping(_Threshold(-1.0), StandInTruth(), "eta")
    assert stable.value == 0.0 and stable.evaluations == 1
    assert cr.critical_damping(_Threshold(cr.ETA_MIN / 2), StandInTruth(), "eta").value == cr.ETA_MIN
    never = cr.critical_damping(_Threshold(2 * cr.ETA_MAX), StandInTruth(), "eta")
    assert never.value is None and never.as_dict()["value"] is None
    # Exactly at the threshold the loop is marginal (abscissa 0 <= tolerance): stable.
    at = cr.critical_damping(_Threshold(1e-5), StandInTruth(), "eta", lower=1e-5 / 8, upper=1e-5)
    assert 1e-5 / (1 + cr.BISECTION_RTOL) <= at.value <= 1e-5


# ---------------------------------------------------------------- the control spillover


def test_control_spillover_is_the_static_modal_energy_of_the_reference_inputs():
    """Control spillover of residual mode k: sqrt(E_k / E_ref), E_k the static strain energy of the mode
    under each reference input in turn, summed over the inputs: E = (phi^T f)^2 / (2 phi^T K phi) for the
    mode's coordinate alone, with K the truth's stiffness matrix (not its frequencies)."""
    from vfm_analysis.spillover.models import REFERENCE_ENERGY, evaluate, lqr_observer, modal_pd, plant_model

    design = plant_model("modal", 2)
    truth = plant_model("fd", 16)
    for controller in (modal_pd(design), lqr_observer(design, strain=False)):
        ev = evaluate(controller, truth)
        B = controller.actuation(truth)
        u_ref = np.ones(B.shape[1]) if controller.input_scale is None else controller.input_scale
        K = np.asarray(truth.second_order.stiffness)
        M = np.asarray(truth.second_order.mass)
        residual = np.arange(2 + controller.design_modes, truth.nq)
        assert len(ev.control_spillover) == len(residual)
        for k, measured in zip(residual, ev.control_spillover):
            phi = truth.shapes[:, k]
            assert phi @ M @ phi == pytest.approx(1.0, rel=1e-9)
            energy = sum((phi @ (B[:, j] * u_ref[j])) ** 2 / (2.0 * (phi @ K @ phi)) for j in range(B.shape[1]))
            assert measured == pytest.approx(np.sqrt(energy / REFERENCE_ENERGY), rel=1e-8)
        assert np.max(ev.control_spillover) > 0


# ---------------------------------------------------------------- spillover/resolution.py


def _rs():
    from vfm_analysis.spillover import resolution as rs

    return rs


def _with_conjugates(*values):
    return np.array([z for s in values for z in (s, np.conj(s))] + [-3.0])


def test_agreement_exactly_at_the_tolerance_counts_as_agreeing():
    # rtol = 0.25 and the numbers below are exact in binary: |5 - 4| = 0.25 * 4 on the rate, and
    # ||Im b| - |Im a|| = 0.25 |a| (|a| = 5 for a = 4 + 3j, so 3 -> 4.25) on the frequency.
    rs = _rs()
    top = {1: 1e9, 2: 1e9}
    rate_edge = rs.resolve({1: _with_conjugates(4 + 3j), 2: _with_conjugates(5 + 3j)}, top, rtol=0.25)
    assert rate_edge.unstable[0].agrees  # a = 5 + 3j (finest), b = 4 + 3j: |1| <= 0.25 * 5 and inside
    exact = rs.resolve({1: _with_conjugates(3 + 3j), 2: _with_conjugates(4 + 3j)}, top, rtol=0.25)
    assert exact.unstable[0].agrees  # |4 - 3| = 1 = 0.25 * 4 exactly
    beyond = rs.resolve({1: _with_conjugates(2.9 + 3j), 2: _with_conjugates(4 + 3j)}, top, rtol=0.25)
    assert not beyond.unstable[0].agrees
    frequency_edge = rs.resolve({1: _with_conjugates(4 + 4.25j), 2: _with_conjugates(4 + 3j)}, top, rtol=0.25)
    assert frequency_edge.unstable[0].agrees  # ||4.25| - |3|| = 1.25 = 0.25 * |4 + 3j|


def test_the_grid_fraction_and_the_modal_fraction_exclude_their_edge():
    # |s| = |300 + 400j| = 500 = fraction * top exactly (0.5 * 1000): not below the fraction.
    rs = _rs()
    s = 300 + 400j
    res = rs.resolve({1: _with_conjugates(s), 2: _with_conjugates(s)}, {1: 1000.0, 2: 4000.0}, fraction=0.5)
    assert not res.unstable[0].below_fraction
    res = rs.resolve({1: _with_conjugates(s), 2: _with_conjugates(s)}, {1: 1000.0 * (1 + 1e-12), 2: 4000.0},
                     fraction=0.5)
    assert res.unstable[0].below_fraction
    # The second truth resolves |s| only strictly below its own fraction: at the edge it says nothing.
    edge = rs.resolve({1: _with_conjugates(s), 2: _with_conjugates(s)}, {1: 1e9, 2: 1e9}, fraction=0.5,
                      modal_eigenvalues=np.array([9 + 400j]), modal_top_rad_s=1000.0)
    assert edge.unstable[0].modal_agrees is None and edge.unstable[0].resolved
    inside = rs.resolve({1: _with_conjugates(s), 2: _with_conjugates(s)}, {1: 1e9, 2: 1e9}, fraction=0.5,
                        modal_eigenvalues=np.array([9 + 400j]), modal_top_rad_s=1001.0)
    assert inside.unstable[0].modal_agrees is False and not inside.unstable[0].resolved


def test_three_grids_judge_the_finest_eigenvalue_against_the_modal_truth():
    # On three grids the finest eigenvalue decides: its |s| for the fraction, its value against the modal truth.
    rs = _rs()
    spectra = {1: _with_conjugates(10 + 100j), 2: _with_conjugates(10 + 800j), 3: _with_conjugates(10.1 + 800j)}
    top = {1: 1e3, 2: 1e4, 3: 1e5}
    res = rs.resolve(spectra, top, fraction=0.5)
    e = res.unstable[0]
    assert e.rates == (10.0, 10.0, 10.1) and e.frequencies_rad_s == (100.0, 800.0, 800.0)
    assert e.agrees and e.below_fraction  # 800 < 0.5 * 1e4 (the coarser of the last two grids)
    high = rs.resolve({1: _with_conjugates(10 + 100j), 2: _with_conjugates(10 + 4000j),
                       3: _with_conjugates(10 + 6000j)}, top, fraction=0.5)
    assert not high.unstable[0].below_fraction  # |s| of the finest (6000 > 5000), not of the others (4000, 100)
    # The modal truth is compared with the finest eigenvalue (not the middle grid's 50 + 800j, which has a
    # modal neighbour of its own): it agrees with the finest's neighbour, and only with it.
    apart = {1: _with_conjugates(10 + 100j), 2: _with_conjugates(50 + 800j), 3: _with_conjugates(10.1 + 800j)}
    modal = rs.resolve(apart, top, fraction=0.5, modal_eigenvalues=np.array([10.05 + 801j, 49 + 800j, 10 + 100j]),
                       modal_top_rad_s=1e4)
    assert modal.unstable[0].modal_agrees is True and not modal.unstable[0].agrees
    modal_far = rs.resolve(apart, top, fraction=0.5, modal_eigenvalues=np.array([10 + 100j, 50.5 + 800j]),
                           modal_top_rad_s=1e4)
    assert modal_far.unstable[0].modal_agrees is False
    # The record keeps what it was given.
    assert (res.intervals, res.top_rad_s, res.fraction, res.rtol) == ((1, 2, 3), (1e3, 1e4, 1e5), 0.5,
                                                                      rs.AGREEMENT_RTOL)


@pytest.mark.parametrize("kwargs, ok", [
    (dict(fraction=1.0), True), (dict(fraction=1.5), False), (dict(fraction=0.0), False),
    (dict(rtol=0.0), False), (dict(rtol=1.0), False), (dict(rtol=1.5), False), (dict(rtol=0.999), True)])
def test_resolve_accepts_exactly_its_documented_ranges(kwargs, ok):
    rs = _rs()
    spectra = {1: _with_conjugates(1 + 10j), 2: _with_conjugates(1 + 10j)}
    if ok:
        rs.resolve(spectra, {1: 1e3, 2: 1e3}, **kwargs)
    else:
        name = next(iter(kwargs))
        with pytest.raises(ValueError, match=f"^{name} must lie in"):
            rs.resolve(spectra, {1: 1e3, 2: 1e3}, **kwargs)
    with pytest.raises(ValueError, match=r"^modal_top_rad_s \(the second truth's highest "
                                         r"frequency\) is needed with modal_eigenvalues$"):
        rs.resolve(spectra, {1: 1e3, 2: 1e3}, modal_eigenvalues=np.array([1 + 10j]))


def test_the_unstable_mode_is_rounded_to_four_digits():
    rs = _rs()
    res = rs.resolve({1: _with_conjugates(31.23456 + 501.2345j), 2: _with_conjugates(31.23456 + 501.2345j)},
                     {1: 1e9, 2: 1e9})
    mode = res.unstable_mode()
    assert (mode["rate"], mode["frequency_rad_s"]) == (31.23, 501.2)


def test_verdict_counts_count_every_entry():
    rs = _rs()
    entries = ([{"unstable_mode": None}] * 3
               + [{"unstable_mode": {"resolved": True, "within_validity": True}}] * 2
               + [{"unstable_mode": {"resolved": True, "within_validity": False}}] * 4
               + [{"unstable_mode": {"resolved": False, "within_validity": None}}] * 5)
    assert rs.verdict_counts(entries) == rs.VerdictCounts(stable=3, unstable_within=2, unstable_beyond=4,
                                                          unresolved=5)
    with pytest.raises(ValueError, match=r"^entries\[0\]\['unstable_mode'\]\['within_validity'\] is None"):
        rs.verdict_counts([{"unstable_mode": {"resolved": True, "within_validity": None}}])


def test_damping_at_mode_keeps_its_inputs_and_accepts_its_documented_edges():
    rs = _rs()
    d = rs.damping_at_mode("eta", 1e-3, 300.0, EI=0.2, EI_eff=0.12)
    assert (d.which, d.value, d.omega_rad_s) == ("eta", 1e-3, 300.0)
    assert rs.damping_at_mode("zeta", 0.0, 300.0, EI=0.2, EI_eff=0.12).zeta_case3 == 0.0   # value 0 allowed
    assert rs.damping_at_mode("eta", 1e-3, 0.0, EI=0.2, EI_eff=0.12).zeta_short_circuit == 0.0   # omega 0
    assert rs.damping_at_mode("eta", 1e-3, 0.5, EI=0.2, EI_eff=0.12).zeta_short_circuit == pytest.approx(2.5e-4)
    same = rs.damping_at_mode("eta", 1e-3, 300.0, EI=0.2, EI_eff=0.2)  # EI_eff = EI allowed
    assert same.zeta_case3 == same.zeta_short_circuit == pytest.approx(0.15)
    for omega in (float("nan"), float("inf"), -1.0):
        with pytest.raises(ValueError, match="^omega_rad_s must be finite and non-negative"):
            rs.damping_at_mode("eta", 1e-3, omega, EI=0.2, EI_eff=0.12)
    with pytest.raises(ValueError, match="^need 0 < EI_eff <= EI"):
        rs.damping_at_mode("eta", 1e-3, 300.0, EI=0.2, EI_eff=0.0)


def test_band_position_accepts_a_band_from_zero_and_a_single_value():
    rs = _rs()
    assert rs.band_position(0.0, (0.0, 0.02)) == "within"
    assert rs.band_position(0.01, (0.01, 0.01)) == "within"
    assert rs.band_position(0.02, (0.01, 0.01)) == "above"
    with pytest.raises(ValueError, match="^zeta must be finite"):
        rs.band_position(float("nan"), (0.001, 0.02))
    with pytest.raises(ValueError, match="^band must be"):
        rs.band_position(0.01, (0.02, 0.01))


@pytest.mark.parametrize("tolerance", [0.35, 0.55, 0.59])
def test_dispersion_fraction_over_its_whole_range(tolerance):
    # Independent check as in test_resolution: the stencil's frequency at the returned fraction errs by
    # exactly ``tolerance`` (also above the root pi/3 and close to the top error 1 - 4/pi^2 = 0.5947).
    rs = _rs()
    f = rs.dispersion_fraction(tolerance)
    t = np.arcsin(np.sqrt(f))
    assert 1.0 - (np.sin(t) / t) ** 2 == pytest.approx(tolerance, abs=1e-12)


def test_dispersion_fraction_refuses_the_ends_of_its_range():
    rs = _rs()
    for bad in (0.0, 1.0 - 4.0 / np.pi**2, 0.6):
        with pytest.raises(ValueError, match="^tolerance must lie in"):
            rs.dispersion_fraction(bad)


def test_with_modal_checks_only_what_the_modal_truth_resolves():
    rs = _rs()
    grids = {1: _with_conjugates(2.0 + 100j), 2: _with_conjugates(2.01 + 100.2j)}
    r = rs.resolve(grids, {1: 1e5, 2: 4e5}, fraction=0.5)
    agrees = rs.with_modal(r, np.array([2.0 + 100.1j]), 1e4).unstable[0]
    assert agrees.modal_agrees is True and agrees.resolved
    far = rs.with_modal(r, np.array([5.0 + 100j]), 1e4).unstable[0]
    assert far.modal_agrees is False and not far.resolved
    # |s| = 100.22 at or above 0.5 * 200.4: the modal truth does not resolve it and says nothing.
    edge = rs.with_modal(r, np.array([5.0 + 100j]), 2 * abs(2.01 + 100.2j)).unstable[0]
    assert edge.modal_agrees is None and edge.resolved
    assert rs.with_modal(r, np.array([]), 1e4).unstable[0].modal_agrees is None
    assert rs.with_modal(r, np.array([5.0 + 100j]), 1e4).intervals == (1, 2)


def test_resolve_against_a_reference_spectrum():
    rs = _rs()
    s = np.array([3.0 + 200j, 3.0 - 200j, 7.0 + 0j, -1.0])
    res = rs.resolve_against(s, 1e4, np.array([3.05 + 200.5j, 7.1]), fraction=0.5)
    assert [(e.rate, e.frequency_rad_s) for e in res.unstable] == [(7.0, 0.0), (3.0, 200.0)]
    assert all(e.agrees and e.below_fraction for e in res.unstable) and res.converged
    assert (res.intervals, res.top_rad_s, res.fraction) == ((), (1e4,), 0.5)
    # The fraction is strict, on |s|: 200.02... above 0.5 * 400 = 200.
    assert not rs.resolve_against(s, 400.0, np.array([3.0 + 200j, 7.0]), fraction=0.5).unstable[1].below_fraction
    assert not rs.resolve_against(s, 1e4, np.array([9.0 + 200j, 7.0])).unstable[1].agrees
    assert not any(e.agrees for e in rs.resolve_against(s, 1e4, None).unstable)
    band = type("Band", (), {"within": staticmethod(lambda w: w < 100.0)})()
    assert [e.within_validity for e in rs.resolve_against(s, 1e4, None, validity=band).unstable] == [True, False]


def test_unresolvable_lists_every_unstable_eigenvalue_unresolved():
    rs = _rs()
    s = np.array([4.0 + 9e3j, 4.0 - 9e3j, 6.0 + 50j, 6.0 - 50j, -2.0])
    band = type("Band", (), {"within": staticmethod(lambda w: w < 100.0)})()
    r = rs.unresolvable(s, validity=band, intervals=40)
    assert [(e.rate, e.frequency_rad_s, e.within_validity) for e in r.unstable] == [(6.0, 50.0, True),
                                                                                   (4.0, 9e3, False)]
    assert r.intervals == (40,) and all(e.intervals == (40,) for e in r.unstable)
    assert not any(e.agrees or e.below_fraction or e.resolved for e in r.unstable)
    assert (r.fraction, r.rtol) == (rs.RESOLUTION_FRACTION, rs.AGREEMENT_RTOL)
    assert rs.unresolvable(s).intervals == () and rs.unresolvable(s).unstable[0].within_validity is None


# ---------------------------------------------------------------- linear/verdicts.py: the sentences, in full


def _pole_group(kind, orders, changes=1e-5, share=None):
    from vfm_analysis.linear.poles import PoleGroup

    k = len(orders)
    return PoleGroup("pid", "fd", kind, np.array([10, 20, 40]), np.array([-1.0 - 0.5j * i for i in range(k)]),
                     np.full(k, 1.0 if kind == "link" else 0.0) if share is None else np.full(k, share),
                     np.full((3, k), changes), np.ones((3, k), bool), np.full((3, k), 1e-12), np.array(orders))


def test_the_fd_pole_orders_sentence_word_for_word():
    from vfm_analysis.linear import verdicts

    groups = {"link": _pole_group("link", [1.98, 1.97]), "mixed": _pole_group("mixed", [2.01], share=0.45),
              "rigid": _pole_group("rigid", [1.03], changes=2.4e-8)}
    assert verdicts.fd_pole_orders_sentence(groups, 10) == (
        "The FD model's link-dominated poles (-1, -1-0.5j) converge at second order (observed 1.98, 1.97); "
        "the poles shared by link and rigid states (-1, link share 0.45) at second order (observed 2.01); "
        "first order shows only in -1 (dominated by the rigid-body and integrator states), whose changes stay "
        "below 3e-08 from N = 10 on: so the linear PID model at the paper's N carries an O(1/N^2) error in its "
        "link-dominated poles.")
    both = {"link": _pole_group("link", [1.02], changes=7e-4), "rigid": _pole_group("rigid", [0.9, np.nan])}
    assert verdicts.fd_pole_orders_sentence(both, 20) == (
        "The FD model's link-dominated poles (-1) converge at first order (observed 1.02); first order shows "
        "only in -1, -1 (dominated by both the link and the rigid-body states), whose changes stay below 7e-04 "
        "from N = 20 on: so the linear PID model at the paper's N carries an O(1/N) error in its link-dominated "
        "poles.")
    link_only = verdicts.fd_pole_orders_sentence({"link": _pole_group("link", [1.2])}, 10)
    assert "(dominated by the link)," in link_only
    unresolved = verdicts.fd_pole_orders_sentence({"rigid": _pole_group("rigid", [np.nan])}, 10)
    assert unresolved == ("No resolved pole converges at first order: so the order of the error of its "
                          "link-dominated poles is not resolved.")
    assert verdicts.fd_pole_orders_sentence({"link": _pole_group("link", [np.nan, 2.0])}, 10).startswith(
        "The FD model's link-dominated poles (-1, -1-0.5j) converge at second order (observed not resolved, 2.00)")


def test_order_words_and_headlines_at_their_edges():
    from vfm_analysis.linear import verdicts

    assert verdicts.order_words([1.75, 2.25]) == "at second order"
    assert verdicts.order_words([0.75, 1.25]) == "at first order"
    assert verdicts.order_words([1.74]) == "at order 1.7 to 1.7"
    assert verdicts.order_words([2.26, np.nan]) == "at order 2.3 to 2.3"
    assert verdicts.order_words([0.74, 1.3]) == "at order 0.74 to 1.3"
    assert verdicts.order_words([]) == "at no resolved order"
    rtol = verdicts.SLOW_POLE_RTOL
    assert verdicts.slow_poles_headline({"pid": rtol}) == "The slowest closed-loop poles move with N."
    assert verdicts.slow_poles_headline({"pid": rtol * 0.999}) == "The slowest closed-loop poles hardly depend on N."
    assert verdicts.slow_poles_headline({"pid": float("nan")}) == "The slowest closed-loop poles move with N."
    edge = verdicts.SECOND_ORDER_FROM
    assert verdicts.pid_modal_headline([edge]) == "Under PID with the boundary law (38) as well."
    assert verdicts.pid_modal_headline([edge - 0.01, np.nan]) == "Except under PID with the boundary law (38)."
    assert verdicts.pid_modal_headline([np.nan]) == "Under PID with the boundary law (38) as well."


@pytest.mark.parametrize("value, text", [(2.4e-3, "3e-03"), (3e-8, "3e-08"), (9.6, "1e+01"), (1e-5, "1e-05"),
                                         (0.11, "2e-01"), (7.0, "7e+00")])
def test_ceil_1_rounds_up_to_one_digit(value, text):
    from vfm_analysis.linear import verdicts

    assert verdicts._ceil_1(value) == text


# ---------------------------------------------------------------- simulation/settling.py


def test_settling_time_edges_by_hand():
    from vfm_analysis.simulation.settling import settling_time

    t = [0.0, 0.5, 1.0, 1.5]
    assert settling_time(t, [0.1, 0.1, 0.1, 0.1], 0.2) == 0.0          # never above: t[0]
    assert settling_time([2.0, 3.0], [0.1, 0.1], 0.2) == 2.0            # t[0], not t[1]
    assert settling_time(t, [0.2, 0.2, 0.2, 0.2], 0.2) == 0.0           # |e| = threshold counts as settled
    assert settling_time(t, [1.0, 0.2, 0.2, 0.2], 0.2) == 0.5
    assert settling_time(t, [1.0, 0.1, 1.0, 0.1], 0.2) == 1.5           # the last excursion decides
    assert np.isnan(settling_time(t, [0.1, 0.1, 0.1, 1.0], 0.2))        # the last sample above
    assert settling_time(t, [0.1, 0.1, 1.0, 0.1], 0.2) == 1.5           # only the one before last above
    assert np.isnan(settling_time(t, [0.1, 0.1, 0.1, np.nan], 0.2))     # NaN counts as above
    assert settling_time([0.0], [0.1], 0.2) == 0.0                      # one sample is data
    assert settling_time(np.array([0, 1, 2]), np.array([3, 0, 0]), 1) == 1.0  # integer input
    assert isinstance(settling_time(np.array([0, 1, 2]), np.array([3, 0, 0]), 1), float)


@pytest.mark.parametrize("t, e", [([0.0, 1.0], [0.1]), ([[0.0, 1.0]], [[0.1, 0.1]]), ([], [])])
def test_settling_time_refuses_bad_arrays(t, e):
    from vfm_analysis.simulation.settling import settling_time

    with pytest.raises(ValueError, match="^t and e must be 1-D arrays of the same length"):
        settling_time(t, e, 0.1)


def test_settling_time_refuses_a_threshold_that_is_not_positive():
    from vfm_analysis.simulation.settling import settling_time

    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="^threshold must be positive"):
            settling_time([0.0, 1.0], [0.1, 0.1], bad)


def test_settling_times_of_a_run_that_stopped_are_three_nans():
    from types import SimpleNamespace

    from vfm_analysis.simulation.settling import settling_times

    out = settling_times(SimpleNamespace(status="diverged"))
    assert len(out) == 3 and all(np.isnan(v) for v in out)


def test_one_truth_resolutions_at_their_edges():
    # Tolerance 1e-10 max|s| = 1.0 exactly (max|s| = 1e10): a rate of exactly 1.0 is not unstable.
    rs = _rs()
    s = np.array([-1e10, 1.0 + 2j, 1.0 - 2j, 5.0 + 0j, 6.0 + 0.5j, 6.0 - 0.5j, 300 + 400j, 300 - 400j])
    r = rs.unresolvable(s)
    assert [(e.rate, e.frequency_rad_s) for e in r.unstable] == [(300.0, 400.0), (6.0, 0.5), (5.0, 0.0)]
    assert all(e.agrees is False and e.below_fraction is False for e in r.unstable)
    assert r.top_rad_s == ()
    ref = rs.resolve_against(s, 1000.0, np.array([300 + 400j, 6.0 + 0.5j, 5.0]), fraction=0.5)
    assert [(e.rate, e.frequency_rad_s) for e in ref.unstable] == [(300.0, 400.0), (6.0, 0.5), (5.0, 0.0)]
    assert ref.unstable[0].agrees and not ref.unstable[0].below_fraction  # |s| = 500 = 0.5 * 1000: not below
    assert ref.unstable[1].below_fraction
    assert ref.rtol == rs.AGREEMENT_RTOL and rs.resolve_against(s, 1e3, None, rtol=0.2).rtol == 0.2


# ---------------------------------------------------------------- simulation/observables.py


def test_curvature_of_a_parabola_and_of_one_sample():
    # w = c x^2 satisfies the clamp (w = w_x = 0 at 0): the stencil is exact for it inside, kappa_N = 0.
    from vfm_analysis import paper
    from vfm_analysis.model import fd
    from vfm_analysis.simulation import observables

    pl = paper().plant
    grid = fd.Grid.make(pl, 8)
    w = 0.3 * grid.x[1:] ** 2
    kappa = observables.curvature(grid, w)  # one sample, 1-D: made 2-D
    assert kappa.shape == (1, 9)
    np.testing.assert_allclose(kappa[0, :-1], 0.6, rtol=1e-12)
    assert kappa[0, -1] == 0.0
    both = observables.curvature(grid, np.vstack([w, 2 * w]))
    np.testing.assert_allclose(both[1, :-1], 1.2, rtol=1e-12)


def test_lyapunov_is_a_float_array():
    # V3 started from a float zero: an object array (np.zeros_like(None)) cannot be saved and loaded back
    # with allow_pickle=False (issue 22).
    from vfm_analysis import paper
    from vfm_analysis.model import fd
    from vfm_analysis.simulation import observables

    p = paper()
    grid = fd.Grid.make(p.plant, 6)
    zeros = np.zeros(2)
    V = observables.lyapunov(p, grid, np.zeros(2), p.setpoint.theta_d + zeros + 0.01, p.setpoint.r_d + zeros,
                             np.zeros((2, 6)), zeros, zeros, np.zeros((2, 6)))
    assert V.dtype == np.float64 and np.all(np.isfinite(V))


def test_voltage_of_a_controller_object_is_that_of_its_name():
    from vfm_analysis import paper
    from vfm_analysis.controllers import paper as paper_laws
    from vfm_analysis.model import fd
    from vfm_analysis.simulation import observables

    p = paper()
    grid = fd.Grid.make(p.plant, 6)
    w = np.vstack([np.zeros(7), 1e-3 * grid.x**2])
    w_t = np.vstack([np.zeros(7), -2e-3 * grid.x**2])
    theta = np.array([p.setpoint.theta_d, p.setpoint.theta_d + 0.02])
    by_name = observables.voltage("proposed", p, grid, theta, w, w_t)
    by_object = observables.voltage(paper_laws.law("proposed"), p, grid, theta, w, w_t)
    np.testing.assert_array_equal(by_object, by_name)
    assert np.any(by_name != 0)


def test_top_frequency_refuses_a_rigidity_that_is_not_positive():
    from vfm_analysis import paper

    rs = _rs()
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="^EI must be positive"):
            rs.top_frequency(paper().plant, 10, EI=bad)


# ---------------------------------------------------------------- spillover/critical.py (sampled survivors)


class _Fixed:
    """A loop with fixed eigenvalues whatever the damping."""

    def __init__(self, s):
        self.s = np.asarray(s)

    def eigenvalues(self, truth):
        return self.s


def test_a_search_stable_at_its_lower_end_from_a_guess_returns_the_lower_end():
    c = cr.critical_damping(_Threshold(cr.ETA_MIN / 2), StandInTruth(), "eta", guess=3e-12)
    assert c.value == cr.ETA_MIN


def test_marginal_means_an_undamped_abscissa_above_minus_the_rate_floor():
    at = cr.critical_damping(_Fixed([-cr.RATE_FLOOR + 1j, -cr.RATE_FLOOR - 1j, -3.0]), StandInTruth(), "eta")
    assert at.value == 0.0 and at.marginal is False  # exactly -RATE_FLOOR: not above it
    above = cr.critical_damping(_Fixed([-0.9 * cr.RATE_FLOOR + 1j, -0.9 * cr.RATE_FLOOR - 1j]), StandInTruth(), "eta")
    assert above.value == 0.0 and above.marginal is True


def test_convergence_as_dict_word_for_word():
    stable = cr.CriticalDamping("eta", 0.0, 1e-12, 1e-3, False, -1.0, False, 1)
    found = cr.CriticalDamping("eta", 1.23456e-6, 1e-12, 1e-3, False, 2.0, False, 9)
    zeta = cr.CriticalDamping("zeta", None, 1e-9, 1.0, False, 2.0, False, 3)
    c = cr.Convergence((80, 160), (2.000049, 1.23456789e-11), (found, stable), (zeta, zeta), (1e-10, 1e-10))
    assert c.as_dict() == {"intervals": [80, 160], "spectral_abscissa": [2.0, 0.0],
                           "critical_eta": [1.23e-6, 0.0], "critical_zeta": [None, None],
                           "converged": {"spectral_abscissa": False, "eta": False, "zeta": True}}


def test_the_papers_loop_is_the_free_end_weak_form_and_the_filtered_map_its_eigenvalues():
    from vfm_analysis import paper
    from vfm_analysis.spillover import models as sp

    truth = sp.plant_model("fd", 10, paper())
    a = np.sort_complex(cr.LoopSpec.paper_law().eigenvalues(truth))
    b = np.sort_complex(cr.LoopSpec.weak_form("free_end").eigenvalues(truth))
    np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-7 * np.max(np.abs(a)))
    loop = cr.LoopSpec.sampled(2e3, "modal_lowpass")
    A, period = loop.matrix(truth)
    z = np.linalg.eigvals(A)
    z = z[np.abs(z) > 1e-300]
    from_map = np.log(z.astype(complex)) / period
    direct = loop.eigenvalues(truth)
    assert period == 1 / 2e3
    assert cr.abscissa_of(from_map)[0] == pytest.approx(cr.abscissa_of(direct)[0], rel=1e-6, abs=1e-6)
    np.testing.assert_allclose(np.sort(np.abs(from_map)), np.sort(np.abs(direct[np.isfinite(direct)])), rtol=1e-6)


def test_tracking_proves_instability_without_a_given_spectrum():
    # Seeded from the first dense spectrum found unstable during the search itself (no spectrum passed).
    from vfm_analysis import paper
    from vfm_analysis.spillover import models as sp

    p = paper()
    loop = cr.LoopSpec.design(sp.lqr_observer(sp.plant_model("modal", 2, p), p, strain=False))
    truth = sp.plant_model("fd", 20, p)
    dense = cr.critical_damping(loop, truth, "eta", tracking=False)
    tracked = cr.critical_damping(loop, truth, "eta")
    assert dense.value is not None and dense.value > dense.lower
    assert (tracked.value, tracked.evaluations) == (dense.value, dense.evaluations)
    assert tracked.proved > 0


# ---------------------------------------------------------------- controllers/laws.py (run uncompiled too)


def _law(case, p, grid, *, t=0.0, theta=None, r=None, w=None, theta_t=0.0, r_t=0.0, w_t=None, z=(0.0, 0.0, 0.0)):
    from vfm_analysis.controllers import laws

    n = grid.intervals
    theta = p.setpoint.theta_d if theta is None else theta
    r = p.setpoint.r_d if r is None else r
    w = np.zeros(n) if w is None else np.asarray(w, dtype=float)
    w_t = np.zeros(n) if w_t is None else np.asarray(w_t, dtype=float)
    return laws.law_inputs(laws.CASES[case], t, theta, r, w, theta_t, r_t, w_t, np.asarray(z, dtype=float),
                           np.zeros(n), laws.pack_constants(p, grid), grid.weights, np.zeros(n + 1), np.zeros(n))


def test_pid_law_gains_each_in_its_place():
    # (62)-(64) with nine different gains: each input moves tau, u_m, u_L by minus its own gain.
    from vfm_analysis import paper
    from vfm_analysis.model import fd

    gains = {f"k{i}": 1.0 + 0.37 * i for i in range(1, 10)}
    p = paper().replace(pid=gains, plant={"g": 0.0})  # no gravity torque: tau linear in e1
    grid = fd.Grid.make(p.plant, 6)
    base = _law("pid", p, grid)
    for kwargs, out, gain in ((dict(theta=p.setpoint.theta_d + 1e-3), 0, "k1"), (dict(theta_t=1.0), 0, "k2"),
                              (dict(z=(1.0, 0, 0)), 0, "k3"), (dict(r=p.setpoint.r_d + 1.0), 1, "k4"),
                              (dict(r_t=1.0), 1, "k5"), (dict(z=(0, 1.0, 0)), 1, "k6"),
                              (dict(z=(0, 0, 1.0)), 2, "k9")):
        moved = _law("pid", p, grid, **kwargs)
        step = 1e-3 if gain == "k1" else 1.0
        assert (moved[out] - base[out]) / step == pytest.approx(-gains[gain], rel=1e-9), gain
    w_t = np.zeros(6)
    w_t[-1] = 1.0
    assert _law("pid", p, grid, w_t=w_t)[2] - base[2] == pytest.approx(-gains["k8"], abs=1e-12)


def test_proposed_law_breach_codes_and_no_inputs_at_a_bound():
    # |e_i| = lambda_i exactly (set point 0, so e_i is the state itself): breach i, and no input at all.
    from vfm_analysis import paper
    from vfm_analysis.controllers import laws
    from vfm_analysis.model import fd

    p = paper().replace(setpoint={"theta_d": 0.0, "r_d": 0.0})
    grid = fd.Grid.make(p.plant, 6)
    lam = [float(laws.performance(0.0, *b)[0]) for b in p.performance.bounds()]
    w_at = np.zeros(6)
    w_at[-1] = lam[2]
    for kwargs, code in ((dict(theta=lam[0]), 1), (dict(r=-lam[1]), 2), (dict(w=w_at), 3),
                         (dict(theta=lam[0], r=lam[1], w=w_at), 1), (dict(r=lam[1], w=w_at), 2)):
        assert _law("proposed", p, grid, theta_t=0.3, r_t=0.2, **kwargs) == (0.0, 0.0, 0.0, code), kwargs
    inside = _law("proposed", p, grid, theta=0.99 * lam[0], theta_t=0.3)
    assert inside[3] == 0 and inside[0] != 0.0


def test_the_fd_pole_orders_sentence_at_its_edges():
    from vfm_analysis.linear import verdicts
    from vfm_analysis.linear.poles import PoleGroup

    edge = verdicts.SECOND_ORDER_FROM  # an order of exactly 1.5 counts as second order
    at = verdicts.fd_pole_orders_sentence({"link": _pole_group("link", [edge])}, 10)
    assert "no resolved pole converges at first order" in at and "O(1/N^2) error" in at
    mixed = _pole_group("mixed", [2.0, 2.1], share=0.5)
    text = verdicts.fd_pole_orders_sentence({"mixed": mixed}, 10)
    assert "(-1, -1-0.5j, link share 0.50, 0.50) at second order (observed 2.00, 2.10)" in text
    # A pole 1e-12 off the real axis is printed complex; only below 1e-12 is it real.
    tiny = PoleGroup("pid", "fd", "link", np.array([10, 20, 40]), np.array([-1.0 + 1e-12j]), np.ones(1),
                     np.full((3, 1), 1e-5), np.ones((3, 1), bool), np.full((3, 1), 1e-12), np.array([2.0]))
    assert "poles (-1+1e-12j) converge" in verdicts.fd_pole_orders_sentence({"link": tiny}, 10)
    # Only resolved changes bound the first-order poles' changes (an unresolved larger one is left out).
    changes = np.array([[3e-4], [5e-2], [np.nan]])
    partly = PoleGroup("pid", "fd", "rigid", np.array([10, 20, 40]), np.array([-2.0 + 0j]), np.zeros(1), changes,
                       np.array([[True], [False], [False]]), np.full((3, 1), 1e-12), np.array([1.0]))
    assert "whose changes stay below 3e-04 from N = 10 on" in verdicts.fd_pole_orders_sentence({"rigid": partly}, 10)


def test_proposed_law_link_force_with_the_laws_own_piezo_values():
    # [controller] h_L = 2.5 (the plant's 2): the load per unit of kp4 w + kd4 w_t - g rho c is
    # (b h_L / beta_L)_plant (beta_L / (h_L b))_law = 2 / 2.5 = 0.8; each w_t moves its node's force by
    # -weight x 0.8 x kd4.
    from vfm_analysis import paper
    from vfm_analysis.model import fd

    p = paper().replace(controller={"h_L": 2.5}, proposed={"kd4": 23.0})  # kd4 unlike every other gain
    grid = fd.Grid.make(p.plant, 6)
    j = 2
    w_t = np.zeros(6)
    w_t[j] = 1.0
    base, moved = np.zeros(6), np.zeros(6)
    for f_w, wt in ((base, np.zeros(6)), (moved, w_t)):
        from vfm_analysis.controllers import laws

        laws.law_inputs(laws.CASES["proposed"], 0.0, p.setpoint.theta_d, p.setpoint.r_d, np.zeros(6), 0.0, 0.0, wt,
                        np.zeros(3), np.zeros(6), laws.pack_constants(p, grid), grid.weights, np.zeros(7), f_w)
    expected = -grid.weights[j] * (2.0 / 2.5) * p.proposed.kd4
    assert moved[j] - base[j] == pytest.approx(expected, rel=1e-12)
    assert np.all(moved[np.arange(6) != j] == base[np.arange(6) != j])


def test_proposed_law_tip_term_with_another_c2_tip_ratio():
    # c2_tip_ratio = 1.3 adds 0.3 (b h_L/beta_L)(h_L/b) w_xxx(L) = 0.3 h_L^2/beta_L w_xxx(L) at the tip; for
    # w = a x^2 the scheme's w_xxx(L) is (0 - 2a) / dx (kappa_N = 0, kappa_{N-1} = 2a).
    from vfm_analysis import paper
    from vfm_analysis.controllers import laws
    from vfm_analysis.model import fd

    a = 1e-3
    out = []
    for ratio in (1.0, 1.3):
        p = paper().replace(controller={"c2_tip_ratio": ratio})
        grid = fd.Grid.make(p.plant, 6)
        f_w = np.zeros(6)
        laws.law_inputs(laws.CASES["proposed"], 0.0, p.setpoint.theta_d, p.setpoint.r_d, a * grid.x[1:] ** 2,
                        0.0, 0.0, np.zeros(6), np.zeros(3), np.zeros(6), laws.pack_constants(p, grid),
                        grid.weights, np.zeros(7), f_w)
        out.append(f_w)
    pl = paper().plant
    expected = 0.3 * pl.h_L**2 / pl.beta_L * (-2.0 * a / grid.dx)
    assert out[1][-1] - out[0][-1] == pytest.approx(expected, rel=1e-9)
    np.testing.assert_array_equal(out[1][:-1], out[0][:-1])


# ---------------------------------------------------------------- linear/poles.py (sampled survivors)


def test_fitted_order_uses_exactly_the_levels_of_its_range():
    from vfm_analysis.linear import poles

    assert poles.fitted_order([10, 20, 40], [4e-2, 1e-2, 2.5e-3], [True] * 3) == (2.0, [0, 1, 2])


def test_a_change_of_exactly_ten_times_its_bound_is_not_resolved():
    from vfm_analysis.linear import poles

    # change |2 - 1| / |1| = 1, bound (0.05 + 0.05) / 1 = 0.1: exactly RESOLVED_FACTOR (10) times it.
    change, ok, bound = poles.resolved_changes(np.array([2.0, 1.0]), np.array([0.05, 0.05]))
    assert change[0] == 1.0 and bound[0] == pytest.approx(0.1) and not ok[0]
    change, ok, _ = poles.resolved_changes(np.array([2.0, 1.0]), np.array([0.049, 0.05]))
    assert ok[0]


def test_pole_groups_default_to_the_fd_model_and_use_the_given_parameters():
    from vfm_analysis import paper
    from vfm_analysis.linear import poles

    default = poles.pole_groups("pid", sizes=(4, 8), count=1)
    assert default and all(g.model == "fd" for g in default.values())
    for g in default.values():
        assert g.change_bounds.shape == g.changes.shape and np.all(np.isfinite(g.change_bounds[:-1]))
    stiffer = poles.pole_groups("pid", "fd", sizes=(4, 8), params=paper().replace(pid={"k1": 80.0}), count=1)
    assert any(not np.allclose(stiffer[k].poles, default[k].poles) for k in default if k in stiffer)


def test_proposed_law_tip_term_of_exactly_one():
    # c2_tip_ratio = 13.5: (13.5 - 1) h_L^2/beta_L = 12.5 x 0.08 = 1.0 N m^2 exactly, still added.
    from vfm_analysis import paper
    from vfm_analysis.controllers import laws
    from vfm_analysis.model import fd

    a = 1e-3
    p = paper().replace(controller={"c2_tip_ratio": 13.5})
    grid = fd.Grid.make(p.plant, 6)
    k = laws.pack_constants(p, grid)
    assert k[laws.K_TIP_EXTRA] == 1.0
    forces = []
    for extra in (1.0, 0.0):
        k[laws.K_TIP_EXTRA] = extra
        f_w = np.zeros(6)
        laws.law_inputs(laws.CASES["proposed"], 0.0, p.setpoint.theta_d, p.setpoint.r_d, a * grid.x[1:] ** 2, 0.0,
                        0.0, np.zeros(6), np.zeros(3), np.zeros(6), k, grid.weights, np.zeros(7), f_w)
        forces.append(f_w[-1])
    assert forces[0] - forces[1] == pytest.approx(-2.0 * a / grid.dx, rel=1e-9)


# ---------------------------------------------------------------- spillover/verdicts.py (sampled survivors)


def test_verdict_ranges_and_link_block_rates_by_hand():
    from vfm_analysis import paper
    from vfm_analysis.spillover import verdicts as sv

    assert sv._range([None, 2e-6, 3e-6], " s") == "2e-06 to 3e-06 s"
    assert sv._range([None, None]) == "unstable up to the maximum" and sv._range([]) == "-"
    p = paper()
    rates = sv.link_block_rates(p, 10)
    assert rates["kd4_over_2rho"] == pytest.approx(p.proposed.kd4 / (2.0 * p.plant.rho), rel=1e-15)


@pytest.fixture(scope="module")
def small_study():
    from vfm_analysis.spillover.study import run

    return run(intervals=20, modes=(1,), patches=(2,), paper_intervals=(10, 20), observer_scales=(1.0,),
               sample_rates=(1e4,), modal_truth_modes=8, convergence_intervals=(20, 40), simulate=False,
               progress=False)


def test_verdict_keys_groups_and_headings_word_for_word(small_study):
    from vfm_analysis.spillover import verdicts as sv

    v = sv.verdicts(small_study)
    assert v.keys[:2] == ("paper_model", "realisation")
    assert v["paper_model"].status == "holds" and v["paper_model"].heading == "Holds for the law as the paper models it"
    groups = {r.group for r in sv.entry_records(small_study)}
    assert {"truncation", "paper", "patches", "sampled, all held"} <= groups
    headings = {"holds_ideal_only": "The claim holds for the idealised law, not for every realisable version of it "
                                    "inside the model's validity",
                "holds_with_damping": "The claim holds for the idealised law; realisable versions need some damping "
                                      "inside the model's validity",
                "undecided": "The claim holds for the idealised law; the realisable versions' instabilities lie "
                             "beyond the model's validity or belong to the grid, so this model cannot decide them",
                "holds": "The claim holds for every realisable version tried", "fails": "The claim fails"}
    assert v["answer"].heading == headings[v["answer"].status]
