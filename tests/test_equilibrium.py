"""The loop's equilibrium with the law's own values ([controller]) and the linear models about it, checked
against the simulator: its settled state after a long run, and central differences of its compiled
right-hand side about the equilibrium."""

import inspect

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.controllers import laws
from vfm_analysis.controllers import paper as paper_laws
from vfm_analysis.linear import equilibrium as eqm
from vfm_analysis.linear.models import fd_operators, modal_operators, second_order
from vfm_analysis.model import fd
from vfm_analysis.simulation.kernel import _derivative

MISMATCHES = [
    ("proposed", {"rho": 0.0801, "M": 0.03003}),
    ("proposed", {"h_L": 2.001, "beta_L": 50.03, "g": 9.801, "c2_tip_ratio": 1.3}),
    ("pid", {"rho": 0.09, "M": 0.025, "g": 9.7, "h_L": 2.2, "beta_L": 45.0, "c2_tip_ratio": 0.7}),
]


def _state(eq, n):
    """The simulator's packed state (q, q_t, z) at rest at the equilibrium."""
    y = np.zeros(2 * n + 7)
    y[: n + 2] = eq.q
    if eq.case == "pid":
        y[2 * n + 4 :] = eq.z
    return y


def _kernel(case, params, n, t=1e3):
    """f(y) of the simulator's compiled closed loop at time t (lambda_i = lambda_i_inf at t = 1e3)."""
    grid = fd.Grid.make(params.plant, n)
    k = laws.pack_constants(params, grid)
    assert len(inspect.signature(_derivative.py_func).parameters) == 13, "_derivative changed: update this test"

    def f(y):
        dy = np.zeros_like(y)
        status = _derivative(laws.CASES[case], t, y, dy, n, np.zeros(n), k, grid.nodes, grid.weights,
                             grid.masses, np.zeros(n + 1), np.zeros(n), np.zeros(3))
        assert status == 0
        return dy
    return f


@pytest.mark.parametrize("case, values", MISMATCHES)
def test_the_equilibrium_is_a_rest_state_of_the_simulators_right_hand_side(case, values):
    n = 8
    p = paper().replace(controller=values)
    eq = eqm.equilibrium(case, fd_operators(p.plant, n), p)
    f = _kernel(case, p, n)
    dy = f(_state(eq, n))
    nq = n + 2
    assert np.max(np.abs(dy[: 2 * nq])) < 1e-12  # rates and accelerations of (theta, r, w)
    if case == "pid":
        assert np.max(np.abs(dy[2 * nq :])) < 1e-14  # the integrators' rates e1, e2, w_L
    # and it is not the set point: the law's values move it
    assert np.max(np.abs(eq.q[2:])) > 1e-7
    f0 = f(_state(eqm.Equilibrium(case, np.r_[0.2, 1.0, np.zeros(n)], np.zeros(3 if case == "pid" else 0),
                                  (0, 0, 0), 0.0, 0), n))
    assert np.max(np.abs(f0[: 2 * nq])) > 1e3 * np.max(np.abs(dy[: 2 * nq]))


@pytest.mark.parametrize("case, values", MISMATCHES)
def test_the_linear_loop_is_the_central_difference_jacobian_about_the_equilibrium(case, values):
    n, h = 8, 1e-7
    p = paper().replace(controller=values)
    eq = eqm.equilibrium(case, fd_operators(p.plant, n), p)
    f = _kernel(case, p, n)
    y0 = _state(eq, n)
    J = np.zeros((y0.size, y0.size))
    for i in range(y0.size):
        e = np.zeros_like(y0)
        e[i] = h
        J[:, i] = (f(y0 + e) - f(y0 - e)) / (2 * h)
    A = second_order(case, "fd", p, intervals=n).state_matrices()[0]
    m = A.shape[0]
    scale = np.max(np.abs(A))
    assert np.max(np.abs(A - J[:m, :m])) < 1e-8 * scale
    # The set point's linearisation (the nominal law's) is not it: the equilibrium's terms are seen.
    A0 = second_order(case, "fd", paper(), intervals=n).state_matrices()[0]
    assert np.max(np.abs(A0 - J[:m, :m])) > 1e3 * np.max(np.abs(A - J[:m, :m]))


@pytest.mark.parametrize("case, values, t_end", [
    ("proposed", {"rho": 0.0801, "M": 0.03003}, 15.0),
    ("pid", {"rho": 0.09, "M": 0.025, "g": 9.7, "h_L": 2.2, "beta_L": 45.0}, 150.0),
])
def test_a_long_run_settles_at_the_equilibrium(case, values, t_end):
    """Started at the set point, the nonlinear run settles (slowest decay rates 2.1 and 0.11 1/s) where
    the equilibrium says; its static deflection is 1e-5 to 4e-4 m, resolved to 1e-9 of it."""
    n = 8
    p = paper().replace(controller=values, initial={"theta": 0.2, "r": 1.0})
    res = simulate(case, p, intervals=n, t_end=t_end)
    assert res.status == "completed"
    eq = eqm.equilibrium(case, fd_operators(p.plant, n), p)
    w = eq.q[2:]
    assert abs(res.theta[-1] - eq.q[0]) < 1e-12 and abs(res.r[-1] - eq.q[1]) < 1e-12
    assert np.max(np.abs(res.w[-1][1:] - w)) < 1e-9 * np.max(np.abs(w))
    # what it settles at is the shifted rest, not the set point
    assert np.max(np.abs(w)) > 1e-6


def test_the_modal_and_fd_equilibria_converge_to_each_other():
    p = paper().replace(controller={"rho": 0.0801})
    fine = eqm.equilibrium("proposed", fd_operators(p.plant, 160), p).errors
    coarse = eqm.equilibrium("proposed", fd_operators(p.plant, 20), p).errors
    modal = eqm.equilibrium("proposed", modal_operators(p.plant, 10), p).errors
    assert abs(modal[2] - fine[2]) < 0.1 * abs(coarse[2] - fine[2])  # FD second order towards the modal value
    assert modal[0] == pytest.approx(fine[0], rel=1e-8)


def test_a_law_equal_to_the_plant_keeps_the_set_point_linearisation_bit_for_bit():
    values = {"rho": 0.08, "M": 0.03, "g": 9.8, "h_L": 2.0, "beta_L": 50.0}
    for case in ("pid", "proposed"):
        a = second_order(case, "fd", paper(), intervals=10).state_matrices()[0]
        b = second_order(case, "fd", paper().replace(controller=values), intervals=10).state_matrices()[0]
        assert np.array_equal(a, b)
    assert not paper_laws.set_point_breakers(paper().replace(controller={"c2_tip_ratio": 3.0}))


def test_beyond_the_funnel_the_proposed_loop_has_no_equilibrium():
    """The static tip error grows with the payload's mismatch; past lambda3_inf the law's Pi term is undefined."""
    p = paper()
    inside = p.replace(controller={"M": 0.03005})
    eq = eqm.equilibrium("proposed", fd_operators(p.plant, 10), inside)
    assert 0 < abs(eq.errors[2]) < p.performance.lambda3_inf
    # twice the mismatch at which the static tip error, about linear in it, would reach lambda3_inf
    outside = p.replace(controller={"M": 0.03 + 2 * 0.00005 * p.performance.lambda3_inf / abs(eq.errors[2])})
    with pytest.raises(eqm.NoEquilibrium, match="no equilibrium of the proposed loop with the law's values M = "):
        eqm.equilibrium("proposed", fd_operators(p.plant, 10), outside)
    with pytest.raises(ValueError, match="no equilibrium of the proposed loop"):
        second_order("proposed", "fd", outside, intervals=10)
    # PID's integrators hold any such error at zero: its equilibrium exists, with w_L = 0
    eq = eqm.equilibrium("pid", fd_operators(p.plant, 10), outside)
    assert eq.errors == (0.0, 0.0, pytest.approx(0.0, abs=1e-20)) and eq.z[2] != 0


def test_the_laws_linearisation_without_an_equilibrium_refuses_a_shifted_rest():
    p = paper().replace(controller={"g": 9.0})
    with pytest.raises(ValueError, match="controller.g = 9.0 .*no equilibrium: linearise about"):
        paper_laws.law("proposed").linearisation(p, fd_operators(p.plant, 6))
    with pytest.raises(ValueError, match="case must be 'pid' or 'proposed'"):
        eqm.equilibrium("open", fd_operators(p.plant, 6), p)
