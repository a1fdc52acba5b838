"""The plant as a python-control system: its right-hand side against the kernel and an unfused
reference, and an LQR designed on the 4-mode modal model run both in the package's simulator and
through control.input_output_response on the interconnection; the two trajectories agree."""

import control as ct
import numpy as np
import pytest

from vfm_analysis import paper, plant_system, simulate
from vfm_analysis.controllers import laws
from vfm_analysis.controllers.base import MEASUREMENTS
from vfm_analysis.linear import models
from vfm_analysis.model import fd
from vfm_analysis.simulation.kernel import _derivative
from vfm_analysis.simulation.plant import plant_initial_state, plant_states

PAPER = paper()


def _state(n, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros(2 * n + 4)
    x[0], x[1] = 0.3, 0.1
    x[2 : 2 + n] = 1e-3 * rng.standard_normal(n)
    x[2 + n], x[3 + n] = 0.4, -0.2
    x[4 + n :] = 1e-2 * rng.standard_normal(n)
    return x


@pytest.mark.parametrize("n", [6, 10])
def test_rhs_equals_the_kernel_open_loop(n):
    """With zero inputs the plant is Case 1: the same f as the kernel's _derivative, to rounding."""
    sys = plant_system(PAPER, n)
    x = _state(n)
    grid = fd.Grid.make(PAPER.plant, n)
    y = np.zeros(2 * n + 7)
    y[: 2 * n + 4] = x
    dy = np.zeros_like(y)
    assert _derivative(laws.CASES["open"], 0.0, y, dy, n, np.zeros(n), laws.pack_constants(PAPER, grid),
                       grid.nodes, grid.weights, grid.masses, np.zeros(n + 1), np.zeros(n), np.zeros(3)) == 0
    got = sys.dynamics(0.0, x, [0.0, 0.0, 0.0])
    # Same arithmetic up to the order of a few sums: agreement to 1e-12 relative is rounding.
    np.testing.assert_allclose(got, dy[: 2 * n + 4], rtol=1e-12, atol=1e-12 * np.max(np.abs(dy)))


@pytest.mark.parametrize("n", [6, 10])
def test_rhs_with_inputs_against_unfused_accelerations(n):
    """Inputs tau, u_m, u_L against fd.accelerations with f_w = -EI_eff Khat w + u_L at the tip."""
    sys = plant_system(PAPER, n)
    x = _state(n, seed=1)
    u = np.array([3.0, -7.0, 0.5])
    grid = fd.Grid.make(PAPER.plant, n)
    pl = PAPER.plant
    w, w_t = x[2 : 2 + n], x[4 + n :]
    f_w = -pl.EI_eff * (fd.stiffness_matrix(grid) @ w)
    f_w[-1] += u[2]
    out_w = np.zeros(n)
    th_tt, r_tt = fd.accelerations(np.sin(x[0]), np.cos(x[0]), x[2 + n], w, w_t, u[0], u[1], f_w, grid.masses,
                                   grid.nodes, pl.I_h, pl.m + pl.M + pl.rho * pl.L, grid.first_moment, pl.g, out_w)
    want = np.concatenate([x[2 + n : 3 + n], x[3 + n : 4 + n], w_t, [th_tt, r_tt], out_w])
    got = sys.dynamics(0.0, x, u)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.max(np.abs(want)))


def test_signal_names():
    sys = plant_system(PAPER, 5)
    assert sys.input_labels == ["tau", "u_m", "u_L"]
    assert tuple(sys.output_labels) == MEASUREMENTS
    assert sys.state_labels == plant_states(5)
    np.testing.assert_array_equal(sys.output(0.0, np.arange(14.0), [0, 0, 0]), [0, 7, 1, 8, 6, 13])


def _lqr_case():
    """g = 0 and set point 0, so the plant's linearisation about the origin is the design model;
    the run starts at theta = 0.1 rad, r = 0.05 m and the LQR brings it back."""
    p = PAPER.replace(plant={"g": 0.0}, setpoint={"theta_d": 0.0, "r_d": 0.0}, initial={"theta": 0.1, "r": 0.05})
    lin = models.state_space("plant", "modal", p, modes=4)
    so = models.second_order("plant", "modal", p, modes=4)
    A, B = np.asarray(lin.A), np.asarray(lin.B)[:, :3]  # tau, u_m, u_L (not the modal voltages)
    nq = so.mass.shape[0]
    C = np.zeros((6, 2 * nq))  # the measurements, in MEASUREMENTS order: positions and rates of theta, r, w_L
    for i, (row, rate) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)]):
        C[i, rate * nq : (rate + 1) * nq] = so.output_matrix[row]
    Q = np.zeros((2 * nq, 2 * nq))
    Q[:nq, :nq] = so.stiffness / 1e-4
    Q[nq:, nq:] = so.mass / 1e-4
    Q[0, 0] += 1e4
    Q[1, 1] += 1e4
    K, _, _ = ct.lqr(A, B, 0.5 * (Q + Q.T), np.diag([1e-2, 1 / 1600, 1.0]))
    noise = np.array([1e-2, 1e-1, 1e-2, 1e-1, 1e-3, 1e-2])
    L, _, _ = ct.lqe(A, B, C / noise[:, None], np.eye(3), np.eye(6))
    L = np.asarray(L) / noise[None, :]
    ctrl = ct.ss(A - B @ K - L @ C, L, -K, np.zeros((3, 6)), inputs=list(MEASUREMENTS),
                 outputs=["tau", "u_m", "u_L"], name="lqr")
    return p, ctrl


def test_lqr_in_the_simulator_and_in_python_control_agree():
    p, ctrl = _lqr_case()
    n = 10
    res = simulate(ctrl, p, intervals=n, t_end=1.0)
    assert res.status == "completed" and res.case == "lqr"
    assert abs(res.theta[-1]) < 0.5 * 0.1  # it does regulate (from 0.1 rad)
    half = simulate(ctrl, p, intervals=n, t_end=1.0, dt=res.dt / 2)
    cl = ct.interconnect([plant_system(p, n), ctrl], inputs=[], outputs=["theta", "r", "w_L"])
    x0 = np.concatenate([plant_initial_state(p, n), np.zeros(ctrl.nstates)])
    resp = ct.input_output_response(cl, res.t, 0, x0, solve_ivp_method="DOP853",
                                    solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-13})
    for i, name in enumerate(("theta", "r", "w_L")):
        a, b = getattr(res, name), getattr(half, name)
        # RK4's global error at dt is (16/15) |y(dt) - y(dt/2)| (Richardson, fourth order); DOP853 at
        # rtol 1e-11 adds ~1e-11 of the signal's scale. Twice the estimate plus that is the tolerance.
        tol = 2.0 * 16 / 15 * np.max(np.abs(a - b)) + 1e-10 * np.max(np.abs(a))
        err = np.max(np.abs(np.asarray(resp.outputs[i]) - a))
        assert err <= tol, (name, err, tol)
        assert tol < 1e-6 * np.max(np.abs(a))  # and the agreement is tight, not a loose tolerance
