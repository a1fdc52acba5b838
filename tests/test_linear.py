"""Linear models: the analytic FD Jacobian against central differences of the simulator's
compiled right-hand side, eigenvalues against the frequency equation, FD against modal,
stability of Case 3, static gains, signal names, bad input."""

import inspect

import numpy as np
import pytest

from vfm_analysis import paper
from vfm_analysis.controllers import laws
from vfm_analysis.linear import models
from vfm_analysis.model import fd
from vfm_analysis.model.physics import clamped_frequencies
from vfm_analysis.simulation.kernel import _derivative

PAPER = paper()


def _params_at(theta_d, r_d, **groups):
    """Paper parameters linearised about another set point (the run starts there)."""
    return PAPER.replace(setpoint={"theta_d": theta_d, "r_d": r_d},
                         initial={"theta": theta_d, "r": r_d}, **groups)


def _kernel_jacobian(case, params, n, t, constants=None, h=1e-7):
    """Central differences of the simulator's f(t, y) at the set point, y = (q, q_t, z).

    Also returns the derivative of f with respect to theta_d and r_d (the packed constants).
    """
    grid = fd.Grid.make(params.plant, n)
    k = laws.pack_constants(params, grid) if constants is None else constants
    y0 = np.zeros(2 * n + 7)
    y0[0], y0[1] = params.setpoint.theta_d, params.setpoint.r_d
    arity = len(inspect.signature(_derivative.py_func).parameters)
    assert arity == 13, "simulate._derivative changed its signature: update this test"

    def f(y, kk=k):
        dy = np.zeros_like(y)
        status = _derivative(laws.CASES[case], t, y, dy, n, np.zeros(n), kk, grid.nodes, grid.weights,
                             grid.masses, np.zeros(n + 1), np.zeros(n), np.zeros(3))
        assert status == 0
        return dy

    assert np.max(np.abs(f(y0))) < 1e-12  # the set point is an equilibrium
    J = np.zeros((y0.size, y0.size))
    for i in range(y0.size):
        e = np.zeros_like(y0)
        e[i] = h
        J[:, i] = (f(y0 + e) - f(y0 - e)) / (2 * h)
    dk = []
    for index in (laws.K_THD, laws.K_RD):
        kp, km = k.copy(), k.copy()
        kp[index] += h
        km[index] -= h
        dk.append((f(y0, kp) - f(y0, km)) / (2 * h))
    return J, np.array(dk).T


def _assert_close(analytic, numeric):
    scale = np.max(np.abs(analytic))
    assert np.max(np.abs(analytic - numeric)) < 1e-7 * scale


@pytest.mark.parametrize("n", [6, 11])
@pytest.mark.parametrize("theta_d, r_d", [(0.2, 1.0), (0.9, -0.4)])
def test_proposed_jacobian_matches_central_differences(n, theta_d, r_d):
    # At t = 1e3 every lambda_i is lambda_i_inf: the model's t -> infinity closed loop.
    params = _params_at(theta_d, r_d)
    J, dk = _kernel_jacobian("proposed", params, n, t=1e3)
    model = models.second_order("proposed", "fd", params, intervals=n)
    A, B, _, _ = model.state_matrices()
    m = A.shape[0]
    _assert_close(A, J[:m, :m])
    # Set-point inputs: f depends on theta_d, r_d through the errors only.
    _assert_close(B[:, [model.input_index("theta_d"), model.input_index("r_d")]], dk[:m])


@pytest.mark.parametrize("boundary", ["law38", "zero"])
@pytest.mark.parametrize("theta_d, r_d", [(0.2, 1.0), (-0.6, 0.3)])
def test_pid_jacobian_matches_central_differences(boundary, theta_d, r_d):
    n = 9
    params = _params_at(theta_d, r_d, choices={"pid_boundary_voltage": boundary})
    J, dk = _kernel_jacobian("pid", params, n, t=0.0)
    model = models.second_order("pid", "fd", params, intervals=n)
    A, B, _, _ = model.state_matrices()
    _assert_close(A, J)  # including the integral states z1..z3
    _assert_close(B[:, [model.input_index("theta_d"), model.input_index("r_d")]], dk)


def _zero_pid(params):
    # With every PID gain zero and v_x(L) = 0 the Case 2 kernel is the plant with the
    # gravity feed-forward only: tau, u_L and the piezo load cancel gravity.
    return params.replace(pid={f"k{i}": 0.0 for i in range(1, 13)}, choices={"pid_boundary_voltage": "zero"})


@pytest.mark.parametrize("theta_d", [0.2, 1.1])
def test_plant_jacobian_matches_the_kernel_with_feed_forward_only(theta_d):
    n = 8
    params = _params_at(theta_d, 1.0)
    J, _ = _kernel_jacobian("pid", _zero_pid(params), n, t=0.0)
    A = models.second_order("plant", "fd", params, intervals=n).state_matrices()[0]
    m = A.shape[0]
    _assert_close(A, J[:m, :m])


@pytest.mark.parametrize("gain, signal, column", [
    ("k1", "tau", "theta"), ("k4", "u_m", "r"), ("k7", "u_L", "w[8]"),
    ("k10", "v_xx[3]", "w[3]"), ("k10", "v_xx[8]", "w[8]"),
])
def test_plant_input_columns_match_the_kernel(gain, signal, column):
    # One proportional gain g makes the input -g * (its error) (tau, u_m, u_L) or, for the
    # piezo, v_xx[j] = +g w_j at every node: the change of the kernel's Jacobian in the
    # column of that state is the model's input column times -g (or +g).
    n = 8
    params = _params_at(0.4, 1.0)
    # Without Pi terms the kernel is smooth on the scale of h = 1e-5, which keeps the
    # rounding of the difference of two Jacobians small against the gain's effect.
    J0, _ = _kernel_jacobian("pid", _zero_pid(params), n, t=0.0, h=1e-5)
    gained = _zero_pid(params).replace(pid={gain: 30.0})
    J1, _ = _kernel_jacobian("pid", gained, n, t=0.0, h=1e-5)
    model = models.second_order("plant", "fd", params, intervals=n)
    A, B, _, _ = model.state_matrices()
    m = A.shape[0]
    col = model.states.index(column)
    sign = 1.0 if signal.startswith("v_xx") else -1.0
    numeric = (J1 - J0)[:m, col] / (30.0 * sign)
    expected = B[:, model.input_index(signal)]
    _assert_close(expected, numeric)


def test_clamped_fd_frequencies_converge_at_order_two():
    exact = clamped_frequencies(PAPER.plant, 3)
    sizes = np.array([10, 20, 40, 80])
    errors = []
    for n in sizes:
        A = models.state_space("clamped", "fd", PAPER, intervals=int(n)).A
        ev = np.linalg.eigvals(A)
        assert np.max(np.abs(ev.real)) < 1e-8 * np.max(np.abs(ev))  # undamped: +/- i omega
        w = np.sort(ev.imag[ev.imag > 0])[:3]
        errors.append(np.abs(w / exact - 1))
    errors = np.array(errors)
    for j in range(3):
        slope = -np.polyfit(np.log(sizes), np.log(errors[:, j]), 1)[0]
        assert 1.9 < slope < 2.1


def test_clamped_modal_frequencies_are_exact():
    sys = models.state_space("clamped", "modal", PAPER, modes=20)
    ev = np.linalg.eigvals(sys.A)
    w = np.sort(ev.imag[ev.imag > 0])
    assert w == pytest.approx(clamped_frequencies(PAPER.plant, 20), rel=1e-11)


def _slowest(case, model, count, **size):
    ev = np.linalg.eigvals(models.state_space(case, model, PAPER, **size).A)
    ev = ev[np.abs(ev) > 1e-5]  # the plant's rigid-body zeros
    return ev[np.lexsort((ev.imag, np.abs(ev)))][:count]


@pytest.mark.parametrize("case", models.CASES)
def test_fd_and_modal_eigenvalues_agree(case):
    # Two discretisations of the same PDE: the 8 slowest eigenvalues within 0.5 %.
    fd_vals = _slowest(case, "fd", 8, intervals=160)
    modal_vals = _slowest(case, "modal", 20, modes=32)
    for z in fd_vals:
        assert np.min(np.abs(modal_vals - z)) / abs(z) < 5e-3


def test_plant_has_two_rigid_body_modes_and_undamped_flexible_ones():
    for model, size in (("fd", {"intervals": 12}), ("modal", {"modes": 6})):
        ev = np.linalg.eigvals(models.state_space("plant", model, PAPER, **size).A)
        scale = np.max(np.abs(ev))
        assert np.sum(np.abs(ev) < 1e-6 * scale) == 4  # theta and r: a double zero each
        assert np.max(np.abs(ev.real)) < 1e-8 * scale


@pytest.mark.parametrize("n", [4, 5, 10, 20, 40, 80, 160])
def test_proposed_is_stable_on_every_fd_grid(n):
    A = models.state_space("proposed", "fd", PAPER, intervals=n).A
    assert np.max(np.linalg.eigvals(A).real) < 0


@pytest.mark.parametrize("n", [1, 2, 5, 10, 20, 40])
def test_proposed_is_stable_for_every_modal_truncation(n):
    A = models.state_space("proposed", "modal", PAPER, modes=n).A
    assert np.max(np.linalg.eigvals(A).real) < 0


@pytest.mark.parametrize("case", ["pid", "proposed"])
@pytest.mark.parametrize("model, size", [("fd", {"intervals": 15}), ("modal", {"modes": 6})])
def test_closed_loops_track_set_points_exactly_at_dc(case, model, size):
    # Gravity is cancelled and the loops have proportional (and integral) action:
    # a set-point step moves theta and r by exactly the step, and leaves no tip deflection.
    sys = models.state_space(case, model, PAPER, **size)
    dc = -sys.C @ np.linalg.solve(sys.A, sys.B)
    i_thd, i_rd = sys.find_input("theta_d"), sys.find_input("r_d")
    o = {name: sys.find_output(name) for name in ("theta", "r", "w_L")}
    assert dc[o["theta"], i_thd] == pytest.approx(1.0, rel=1e-9)
    assert dc[o["r"], i_rd] == pytest.approx(1.0, rel=1e-9)
    assert abs(dc[o["w_L"], i_thd]) < 1e-9 and abs(dc[o["theta"], i_rd]) < 1e-9


def test_pid_rejects_a_constant_torque_disturbance():
    # Integral action: a constant extra torque leaves no steady error in theta.
    sys = models.state_space("pid", "fd", PAPER, intervals=10)
    dc = -sys.C @ np.linalg.solve(sys.A, sys.B)
    assert abs(dc[sys.find_output("theta"), sys.find_input("tau")]) < 1e-9


def test_proposed_static_compliance_is_one_over_the_total_stiffness():
    # Case 3: a constant torque d gives theta = d / (kp1 + 2 lambda1_inf).
    sys = models.state_space("proposed", "fd", PAPER, intervals=10)
    dc = -sys.C @ np.linalg.solve(sys.A, sys.B)
    k = PAPER.proposed.kp1 + 2 * PAPER.performance.lambda1_inf
    assert dc[sys.find_output("theta"), sys.find_input("tau")] == pytest.approx(1.0 / k, rel=1e-9)


def test_modal_mass_matrix_carries_the_continuous_inertias():
    m = models.second_order("plant", "modal", PAPER, modes=5)
    pl = PAPER.plant
    s0 = np.sin(PAPER.setpoint.theta_d)
    assert m.mass[0, 0] == pytest.approx(pl.I_h + pl.rho * pl.L**3 / 3 + pl.M * pl.L**2, rel=1e-14)
    assert m.mass[0, 1] == pytest.approx(-(pl.rho * pl.L**2 / 2 + pl.M * pl.L) * s0, rel=1e-14)
    assert m.mass[1, 1] == pytest.approx(pl.m + pl.M + pl.rho * pl.L, rel=1e-14)
    assert np.allclose(m.mass, m.mass.T) and np.all(np.linalg.eigvalsh(m.mass) > 0)
    assert np.allclose(m.stiffness, m.stiffness.T, atol=1e-9 * np.max(np.abs(m.stiffness)))


def test_signals_are_named():
    n = 5
    sys = models.state_space("pid", "fd", PAPER, intervals=n)
    assert sys.state_labels == (["theta", "r"] + [f"w[{j}]" for j in range(1, n + 1)] + ["theta_t", "r_t"]
                                + [f"w_t[{j}]" for j in range(1, n + 1)] + ["z1", "z2", "z3"])
    assert sys.input_labels == ["tau", "u_m", "u_L", "theta_d", "r_d"]
    assert sys.output_labels == ["theta", "r", "w_L"]
    plant = models.state_space("plant", "modal", PAPER, modes=3)
    assert plant.state_labels == ["theta", "r", "q[1]", "q[2]", "q[3]", "theta_t", "r_t", "q_t[1]", "q_t[2]", "q_t[3]"]
    assert plant.input_labels == ["tau", "u_m", "u_L", "v_xx", "v_mode[1]", "v_mode[2]", "v_mode[3]"]
    clamped = models.state_space("clamped", "fd", PAPER, intervals=4)
    assert clamped.input_labels == ["u_L"] and clamped.output_labels == ["w_L"]


@pytest.mark.parametrize("case, model, size", [
    ("plant", "fd", {"intervals": 8}), ("pid", "fd", {"intervals": 8}), ("proposed", "modal", {"modes": 4}),
    ("clamped", "modal", {"modes": 3}), ("pid", "modal", {"modes": 5}),
])
def test_second_order_frequency_response_matches_python_control(case, model, size):
    m = models.second_order(case, model, PAPER, **size)
    sys = m.state_space()
    omega = np.logspace(-1, 3, 37) * 1.0173  # off the undamped resonances
    # Reference: C (jw I - A)^-1 B + D by a dense LU solve on the StateSpace's own matrices. Not
    # ct.frequency_response: with slycot installed it evaluates through tb05ad, whose Hessenberg
    # reduction is accurate only to about 1e-7 relative on these lightly damped models.
    A, B, C, D = (np.asarray(a) for a in (sys.A, sys.B, sys.C, sys.D))
    eye = np.eye(A.shape[0])
    for inp in m.inputs[:3]:
        j = sys.find_input(inp)
        for out in m.outputs:
            i = sys.find_output(out)
            ref = np.array([C[i] @ np.linalg.solve(1j * w * eye - A, B[:, j]) + D[i, j] for w in omega])
            ours = m.frequency_response(omega, inp, out)
            assert np.max(np.abs(ours - ref) / np.abs(ref)) < 1e-8


def test_banded_and_dense_frequency_responses_agree_on_a_fine_grid():
    # N = 60: the banded Schur path; the dense first-order solve is the reference.
    m = models.second_order("proposed", "fd", PAPER, intervals=60)
    A, B, C, _ = m.state_matrices()
    omega = np.array([0.3, 7.0, 55.0, 900.0])
    j, i = m.input_index("tau"), m.output_index("w_L")
    ref = np.array([C[i] @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B[:, j]) for w in omega])
    assert np.max(np.abs(m.frequency_response(omega, "tau", "w_L") - ref) / np.abs(ref)) < 1e-8


@pytest.mark.parametrize("call, match", [
    (lambda: models.state_space("open", "fd"), "unknown case 'open'"),
    (lambda: models.state_space("plant", "spectral"), "unknown model 'spectral'"),
    (lambda: models.state_space("plant", "fd", intervals=3), "intervals"),
    (lambda: models.state_space("plant", "fd", intervals=10.0), "intervals"),
    (lambda: models.state_space("plant", "modal", modes=0), "modes"),
    (lambda: models.state_space("plant", "fd", modes=4), "modes = 4 applies to the modal model only"),
    (lambda: models.state_space("plant", "modal", intervals=10), "applies to the fd model only"),
    (lambda: models.state_space("pid", "fd", lambdas=(1, 1, 1)), "lambdas apply to the proposed case only"),
    (lambda: models.state_space("proposed", "fd", lambdas=(1, -1, 1)), "lambdas"),
    (lambda: models.state_space("pid", "fd", PAPER.replace(choices={"pid_gravity_sign": "as_printed"})),
     "compensating"),
    (lambda: models.state_space("plant", "fd", params={"plant": {}}), "params must be a Params"),
    (lambda: models.second_order("plant", "fd", intervals=6).frequency_response([1.0], "torque", "theta"),
     "unknown input 'torque'; allowed: tau, u_m, u_L, v_xx, v_xx\\[1\\]..v_xx\\[6\\]"),
    (lambda: models.second_order("plant", "fd", intervals=6).frequency_response([0.0], "tau", "theta"), "omega"),
])
def test_bad_input_is_refused_with_a_message(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize("case", ["proposed", "pid"])
def test_kelvin_voigt_damping_is_the_same_in_the_kernel_and_the_linear_model(case):
    # The nonlinear simulator and linear.models were written separately; with eta > 0 the kernel's
    # Jacobian (central differences, as above) must still equal the linear model's A.
    params = _params_at(0.2, 1.0, plant={"eta": 2e-3})
    n = 7
    J, _ = _kernel_jacobian(case, params, n, t=1e3 if case == "proposed" else 0.0)
    A, _, _, _ = models.second_order(case, "fd", params, intervals=n).state_matrices()
    _assert_close(A, J[: A.shape[0], : A.shape[0]])
    undamped, _, _, _ = models.second_order(case, "fd", _params_at(0.2, 1.0), intervals=n).state_matrices()
    assert np.max(np.abs(A - undamped)) > 1e-3 * np.max(np.abs(A))  # the damping is seen at all
