"""The linear report's conclusions: participation factors, orders by kind of pole, and sentences that flip."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vfm_analysis.linear import poles, verdicts
from vfm_analysis.linear.poles import PoleGroup


def _two_oscillators(coupling=0.0):
    """A rigid oscillator (theta) and a link oscillator (w[1]), coupled by ``coupling``."""
    return np.array([[0.0, 1.0, 0.0, 0.0], [-4.0, -0.1, coupling, 0.0],
                     [0.0, 0.0, 0.0, 1.0], [coupling, 0.0, -100.0, -1.0]])


LABELS = ["theta", "theta_t", "w[1]", "w_t[1]"]


def test_uncoupled_poles_belong_wholly_to_their_states():
    values, shares = poles.link_shares(_two_oscillators(), LABELS)
    for v, s in zip(values, shares):
        expected = 1.0 if abs(v) > 5 else 0.0  # |lambda| = 10 is the link's, 2 the rigid one's
        assert s == pytest.approx(expected, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(1e-3, 1e3), min_size=4, max_size=4))
def test_participation_does_not_depend_on_the_states_units(scales):
    A = _two_oscillators(coupling=30.0)
    T = np.diag(scales)
    values, shares = poles.link_shares(A, LABELS)
    scaled_values, scaled_shares = poles.link_shares(T @ A @ np.linalg.inv(T), LABELS)
    order, scaled_order = np.argsort(values), np.argsort(scaled_values)
    np.testing.assert_allclose(scaled_values[scaled_order], values[order], rtol=1e-9)
    np.testing.assert_allclose(scaled_shares[scaled_order], shares[order], atol=1e-9)
    np.testing.assert_allclose(shares + poles.link_shares(A, ["w[1]", "w_t[1]", "theta", "theta_t"])[1], 1.0,
                               atol=1e-12)  # the shares of complementary groups sum to 1


def test_fitted_order_of_a_power_law_and_its_asymptotic_range():
    sizes = np.array([10, 20, 40, 80])
    assert poles.fitted_order(sizes, 3.0 * sizes**-2.0, [True] * 4)[0] == pytest.approx(2.0)
    assert poles.fitted_order(sizes, 3.0 * sizes**-1.0, [True] * 4)[0] == pytest.approx(1.0)
    # a coarse level outside the asymptotic range is left out, not averaged in
    changes = np.array([0.5, 3.0 / 20, 3.0 / 40, 3.0 / 80])
    order, levels = poles.fitted_order(sizes, changes, [True] * 4)
    assert (order, levels) == (pytest.approx(1.0), [1, 2, 3])
    assert np.isnan(poles.fitted_order(sizes, 3.0 * sizes**-2.0, [True, True, False, False])[0])  # two levels


def test_unresolved_changes_decide_nothing():
    values = np.array([1.0 + 1e-6, 1.0 + 1e-9, 1.0])
    change, ok, bound = poles.resolved_changes(values, np.array([1e-8, 1e-8, 1e-8]))
    assert ok.tolist() == [True, False, False]  # 1e-9 lies within the bounds
    assert bound[0] == pytest.approx(2e-8)


def test_pid_fd_link_poles_converge_at_second_order():
    # second order: the FD stencil's truncation error (clamped frequencies: tests/test_fd.py against the
    # frequency equation); the link-dominated PID poles follow it on these grids
    groups = poles.pole_groups("pid", "fd", sizes=(10, 20, 40, 80))
    link = groups["link"]
    assert link.shares.min() >= poles.LINK_DOMINATED
    assert link.orders == pytest.approx([2.0] * link.orders.size, abs=0.1)
    assert groups["rigid"].shares.max() <= poles.RIGID_DOMINATED


def _group(kind, orders, changes=1e-5, share=None):
    k = len(orders)
    sizes = np.array([10, 20, 40])
    return PoleGroup("pid", "fd", kind, sizes, np.array([-1.0 - 0.5j * i for i in range(k)]),
                     np.full(k, 1.0 if kind == "link" else 0.0) if share is None else np.full(k, share),
                     np.full((3, k), changes), np.ones((3, k), bool), np.full((3, k), 1e-12), np.array(orders))


def test_fd_sentence_flips_with_the_link_poles_order():
    second = verdicts.fd_pole_orders_sentence({"link": _group("link", [1.98, 1.97]),
                                               "rigid": _group("rigid", [1.03], changes=3e-8)}, 10)
    assert "O(1/N^2) error in its link-dominated poles" in second
    assert "first order shows only in -1 (dominated by the rigid-body and integrator states)" in second
    assert "below 3e-08 from N = 10" in second
    first = verdicts.fd_pole_orders_sentence({"link": _group("link", [1.02, 0.98]),
                                              "rigid": _group("rigid", [2.0])}, 10)
    assert "O(1/N) error in its link-dominated poles" in first and "dominated by the link" in first
    none = verdicts.fd_pole_orders_sentence({"link": _group("link", [2.0])}, 10)
    assert "no resolved pole converges at first order" in none
    unresolved = verdicts.fd_pole_orders_sentence({"link": _group("link", [np.nan])}, 10)
    assert "not resolved" in unresolved


def test_headlines_flip():
    assert verdicts.slow_poles_headline({"pid": 1e-9, "proposed": 1e-5}) == \
        "The slowest closed-loop poles hardly depend on N."
    assert verdicts.slow_poles_headline({"pid": 1e-9, "proposed": 1e-3}) == "The slowest closed-loop poles move with N."
    assert verdicts.pid_modal_headline([0.99, 1.02]).startswith("Except under PID")
    assert verdicts.pid_modal_headline([1.99, 3.2]).startswith("Under PID")
    assert verdicts.order_words([np.nan]) == "at no resolved order"
