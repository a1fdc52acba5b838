"""Controllers as objects: the paper's laws through the new interface against trajectories stored
from the kernel before it was restructured, the named constant layout, the generic path (the
unfused laws, a function, a StateSpace) against the fused kernel, damping's energy balance, and
the spillover designs on the generic path against the integrator they replaced."""

from dataclasses import fields
from pathlib import Path

import control as ct
import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.controllers import layout
from vfm_analysis.controllers.base import Controller
from vfm_analysis.controllers.paper import PAPER_LAWS, Unfused, law
from vfm_analysis.controllers.statespace import SystemController
from vfm_analysis.linear import models
from vfm_analysis.model import fd

PAPER = paper()
DATA = Path(__file__).parent / "data" / "paper_cases_1s.npz"
SIGNALS = ("theta", "theta_t", "r", "r_t", "w", "w_t", "tau", "u_m", "u_L", "energy", "v")


# ------------------------------------------------------------------ the paper's laws


@pytest.mark.parametrize("n", [10, 20])
@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
def test_paper_laws_reproduce_the_stored_trajectories(case, n):
    """Stored from the kernel before the controllers became objects (1 s, 100 Hz samples).

    The kernel's arithmetic is unchanged and uses no BLAS, so the states and inputs are identical bit
    for bit, by name and as objects, on every machine. The energy and the voltage are sums formed by
    BLAS matrix products (dense below fd.DENSE_BELOW), whose order of summation depends on the CPU's
    kernels: they agree to rounding, a few eps of the magnitudes summed (measured: 5.6e-17 J and
    1.4e-16 of max |v| between an Intel and an AMD machine).
    """
    ref = np.load(DATA)
    eps = np.finfo(float).eps
    for given in (case, law(case)):
        res = simulate(given, PAPER, intervals=n, t_end=1.0, sample_rate=100.0)
        assert res.case == case and res.status == "completed"
        for name in SIGNALS:
            stored = ref[f"{case}_N{n}_{name}"]
            if name == "energy":
                # The dot-product rounding bound, n eps |x|^T |y| for each sum: the kinetic energy, the
                # bending form w^T Khat w (ill-conditioned, ~N^4: its terms cancel), the gravity terms.
                pl = PAPER.plant
                grid = fd.Grid.make(pl, n)
                w = np.abs(res.w[:, 1:])
                kinetic = fd.kinetic_energy(grid, pl, res.theta, res.w[:, 1:], res.theta_t, res.r_t, res.w_t[:, 1:])
                bending = 0.5 * pl.EI_eff * np.sum((w @ np.abs(fd.stiffness_matrix(grid))) * w, axis=1)
                gravity = pl.g * (grid.first_moment + w @ grid.masses)
                bound = n * eps * (np.abs(kinetic) + bending + gravity)
                assert np.all(np.abs(res.energy - stored) <= 4 * bound), name
            elif name == "v":
                assert np.max(np.abs(res.v - stored)) <= 16 * eps * np.max(np.abs(stored)) * n, name
            else:
                np.testing.assert_array_equal(getattr(res, name), stored, err_msg=name)
        assert not res.dissipated.any()


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
def test_generic_path_runs_the_unfused_laws_as_the_kernel(case):
    """laws.law_inputs per RK4 stage from Python, around the kernel's plant case, equals the fused kernel.

    Same RK4, same law, the sums in another order: agreement to 1e-12 relative is rounding.
    """
    a = simulate(case, PAPER, intervals=10, t_end=0.2, sample_rate=100.0)
    b = simulate(Unfused(case), PAPER, intervals=10, t_end=0.2, sample_rate=100.0)
    assert b.case == case and b.status == "completed"
    for name in ("theta", "r", "w", "w_t", "tau", "u_m", "u_L", "v"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-12 * np.max(np.abs(x)), err_msg=name)


def test_layout_offsets_are_the_field_positions():
    names = [f.name for f in fields(layout.KernelConstants)]
    assert layout.N_CONST == len(names)
    for name, i in layout.OFFSETS.items():
        assert getattr(layout, f"K_{name.upper()}", i) == i, name
    short = {"I_h": "K_IH", "m_tot": "K_MTOT", "EI_eff": "K_EIEFF", "piezo_gain": "K_PG", "softening": "K_SOFT",
             "pid_gravity_sign": "K_PID_SIGN", "pid_boundary": "K_PID_BOUNDARY"}
    for name, const in short.items():
        assert getattr(layout, const) == layout.OFFSETS[name]
    grid = fd.Grid.make(PAPER.plant, 10)
    k = layout.KernelConstants.from_params(PAPER, grid).pack()
    assert k[layout.K_KP4] == PAPER.proposed.kp4 and k[layout.K_K12] == PAPER.pid.k12
    assert k[layout.K_LAMBDA3_INF] == PAPER.performance.lambda3_inf and k[layout.K_DX] == grid.dx


@pytest.mark.parametrize("case", ["pid", "proposed"])
def test_linearisation_is_the_derivative_of_the_unfused_law(case):
    """law.linearisation (which linear.assemble uses) against central differences of laws.law_inputs.

    With g = 0 there is no gravity to cancel, so at the set point the generalised forces (tau, u_m,
    f_w incl. u_L at the tip) of the law written separately in laws.law_inputs have the Jacobian
    -(EI_eff Khat + K) in q, -D in q_t and -Kz in z. Central differences with h = 1e-6 are exact
    to about h^2 |f^(3)| + eps |f| / h, some 1e-9 of the largest entry here.
    """
    from vfm_analysis.controllers import laws

    n = 8
    p = PAPER.replace(plant={"g": 0.0})
    grid = fd.Grid.make(p.plant, n)
    ops = models.fd_operators(p.plant, n)
    lin = law(case).linearisation(p, ops)
    k = laws.pack_constants(p, grid)
    t = 1e3  # lambda_i = lambda_i_inf, the linearisation's default

    def forces(q, q_t, z):
        f_w = np.zeros(n)
        tau, u_m, _, breach = laws.law_inputs(laws.CASES[case], t, q[0], q[1], q[2:].copy(), q_t[0], q_t[1],
                                              q_t[2:].copy(), z.copy(), np.zeros(n), k, grid.weights,
                                              np.zeros(n + 1), f_w)
        assert breach == 0
        return np.concatenate([[tau, u_m], f_w])

    q0 = np.zeros(n + 2)
    q0[0], q0[1] = p.setpoint.theta_d, p.setpoint.r_d
    base = [q0, np.zeros(n + 2), np.zeros(3)]
    h = 1e-6

    def jac(which):
        size = base[which].size
        J = np.zeros((n + 2, size))
        for i in range(size):
            e = np.zeros(size)
            e[i] = h
            plus, minus = list(base), list(base)
            plus[which], minus[which] = base[which] + e, base[which] - e
            J[:, i] = (forces(*plus) - forces(*minus)) / (2 * h)
        return J

    elastic = np.zeros((n + 2, n + 2))
    elastic[2:, 2:] = p.plant.EI_eff * fd.stiffness_matrix(grid)
    K_num, D_num = -jac(0), -jac(1)
    np.testing.assert_allclose(elastic + lin.stiffness, K_num, rtol=0, atol=1e-8 * np.max(np.abs(K_num)))
    np.testing.assert_allclose(lin.damping, D_num, rtol=0, atol=1e-8 * max(np.max(np.abs(D_num)), 1.0))
    if case == "pid":
        Kz = lin.integral_force
        np.testing.assert_allclose(Kz, -jac(2), rtol=0, atol=1e-8 * np.max(np.abs(Kz)))


def test_voltage_is_the_laws():
    from vfm_analysis.simulation import observables

    res = simulate("proposed", PAPER, intervals=10, t_end=0.05)
    grid = fd.Grid.make(PAPER.plant, 10)
    v = observables.voltage("proposed", PAPER, grid, res.theta, res.w, res.w_t)
    np.testing.assert_array_equal(v, res.v)
    assert not observables.voltage("open", PAPER, grid, res.theta, res.w, res.w_t).any()


# ------------------------------------------------------------------ user controllers


def test_a_function_without_outputs_is_the_open_loop():
    a = simulate("open", PAPER, intervals=10, t_end=0.1)
    b = simulate(lambda t, m: {}, PAPER, intervals=10, t_end=0.1)
    assert b.case == "custom"
    for name in ("theta", "r", "w"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0,
                                   atol=1e-12 * np.max(np.abs(getattr(a, name))))
    assert np.isnan(b.lyapunov).any() or np.isfinite(b.lyapunov).all()  # computed for information


def test_statespace_pd_equals_the_same_function():
    """A static StateSpace and the function computing the same law give the same run."""
    gains = np.array([[-60.0, -12.0, 0.0, 0.0], [0.0, 0.0, -80.0, -40.0]])
    pd = ct.ss([], [], [], gains, inputs=["theta", "theta_t", "r", "r_t"], outputs=["tau", "u_m"], name="pd")

    def f(t, m):
        return {"tau": -60.0 * m["theta"] - 12.0 * m["theta_t"], "u_m": -80.0 * m["r"] - 40.0 * m["r_t"]}

    p = PAPER.replace(initial={"theta": 0.1, "r": 0.05})
    a = simulate(pd, p, intervals=10, t_end=0.2)
    b = simulate(f, p, intervals=10, t_end=0.2)
    assert a.case == "pd" and b.case == "f"
    np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-11)
    assert abs(a.tau[0] - (-60.0 * 0.1)) < 1e-12  # the inputs of a sample are the law at that sample
    assert not a.u_L.any()  # an actuator the controller does not name is zero


def test_controller_states_are_integrated():
    """An integrator state x_t = theta, output tau = -k x: the StateSpace's state follows theta."""
    sys = ct.ss([[0.0]], [[1.0]], [[-50.0]], [[0.0]], inputs=["theta"], outputs=["tau"], states=["x"], name="i")

    class Same(Controller):
        name = "same"
        measurements = ("theta",)
        actuators = ("tau",)
        states = ("x",)

        def output(self, t, x, m):
            return {"tau": -50.0 * x[0]}

        def dynamics(self, t, x, m):
            return np.array([m["theta"]])

    p = PAPER.replace(initial={"theta": 0.1})
    a = simulate(sys, p, intervals=10, t_end=0.2)
    b = simulate(Same(), p, intervals=10, t_end=0.2)
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-13, atol=1e-15)
    assert abs(a.tau[-1]) > 0


@pytest.mark.parametrize("bad, match", [
    ("pd", "unknown case"),
    (3.0, "controller must be"),
    (ct.ss([], [], [], [[1.0]], inputs=["theta_tt"], outputs=["tau"]), "controller input 'theta_tt' not allowed"),
    (ct.ss([], [], [], [[1.0]], inputs=["theta"], outputs=["torque"]), "controller output 'torque' not allowed"),
    (lambda t, m: {"force": 1.0}, "actuator 'force' not allowed"),
])
def test_bad_controllers_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        simulate(bad, PAPER, intervals=10, t_end=0.01)


def test_a_controller_too_fast_for_the_step_is_refused():
    fast = ct.ss([[-1e5]], [[1.0]], [[1.0]], [[0.0]], inputs=["theta"], outputs=["tau"])
    with pytest.raises(ValueError, match="too long for the controller"):
        simulate(fast, PAPER, intervals=10, t_end=0.01)


def test_system_controller_signals():
    c = SystemController(ct.ss([[-1.0]], [[1.0, 0.0]], [[2.0]], [[0.0, 3.0]], inputs=["w_L", "w_L_t"],
                               outputs=["u_L"], name="tip"))
    assert (c.measurements, c.actuators, c.states) == (("w_L", "w_L_t"), ("u_L",), ("x[0]",))
    assert c.output(0.0, np.array([1.0]), {"w_L": 0.0, "w_L_t": 1.0}) == {"u_L": 5.0}
    assert set(PAPER_LAWS) == {"open", "pid", "proposed"}


# ------------------------------------------------------------------ damping


def _energy_drift(params, dt, t_end=0.5):
    res = simulate("open", params, intervals=10, t_end=t_end, dt=dt, sample_rate=200.0)
    assert res.status == "completed"
    return res, res.energy + res.dissipated - res.energy[0]


@pytest.mark.parametrize("g", [0.0, 9.81])
@pytest.mark.parametrize("damping", [{"eta": 1e-3}, {"zeta": 0.05}, {"eta": 5e-4, "zeta": 0.02}])
def test_energy_plus_dissipated_work_is_conserved(g, damping):
    """Open loop, damped: E(t) + W(t) = E(0). The dissipated work W is integrated by the same RK4
    stages, so the balance holds to RK4's global error, O(dt^4): the drift at dt must be within
    twice its Richardson estimate (16/15) |drift(dt) - drift(dt/2)|, plus the rounding of the
    energy's scale accumulated over the steps (steps * eps * scale)."""
    p = PAPER.replace(plant={"g": g, **damping}, performance={"lambda3_0": 0.05},
                      initial={"w_L": 0.02, "theta_t": 0.5})
    res, drift = _energy_drift(p, 2e-4)
    _, drift_half = _energy_drift(p, 1e-4)
    assert res.dissipated[-1] > 1e-4 * res.energy[0]  # a real dissipation (7e-6 J of 0.03 J at the least)
    assert np.all(np.diff(res.dissipated) >= 0)
    scale = np.max(np.abs(res.energy)) + np.max(res.dissipated)
    estimate = 16 / 15 * np.max(np.abs(drift - drift_half))
    rounding = 2 * res.steps * np.finfo(float).eps * scale
    assert np.max(np.abs(drift)) <= 2 * estimate + rounding
    assert np.max(np.abs(drift)) < 1e-6 * res.dissipated[-1]  # the balance closes, it is not a loose bound


def test_modal_damping_matrix_gives_each_clamped_mode_the_ratio():
    import scipy.linalg

    from vfm_analysis.simulation.simulate import damping_matrix

    grid = fd.Grid.make(PAPER.plant, 12)
    K = PAPER.plant.EI_eff * fd.stiffness_matrix(grid)
    M = np.diag(grid.masses)
    C = damping_matrix(grid, PAPER.plant.EI_eff, 0.03)
    omega2, phi = scipy.linalg.eigh(K, M)
    np.testing.assert_allclose(phi.T @ C @ phi, np.diag(2 * 0.03 * np.sqrt(omega2)), atol=1e-9 * np.sqrt(omega2[-1]))


def test_damped_results_save_in_the_fixed_file_format(tmp_path):
    from vfm_analysis.results.files import load_result, save_result

    res = simulate("open", PAPER, intervals=10, t_end=0.01)
    assert not res.dissipated.any()
    damped = simulate("open", PAPER.replace(plant={"eta": 1e-5}), intervals=10, t_end=0.01)
    assert damped.dissipated[-1] > 0
    save_result(damped, tmp_path / "run")
    assert load_result(tmp_path / "run") is not None


# ------------------------------------------------------------------ spillover designs


def _old_simulate_controller(controller, params, intervals, t_end, sample_rate, truth):
    """The second integrator that spillover/simulation.py had before the generic path (verbatim logic)."""
    pl = params.plant
    grid = fd.Grid.make(pl, intervals)
    n = grid.intervals
    nq = n + 2
    C = controller.measurement(truth)
    act = controller.actuation(truth)
    sysc = controller.system
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sysc.A, sysc.B, sysc.C, sysc.D))
    nk = sysc.nstates
    from vfm_analysis.simulation.stability import default_dt

    dt = default_dt(params, intervals)
    if nk:
        dt = min(dt, 2.0 / np.max(np.abs(np.linalg.eigvals(Ak))))
    steps = int(np.ceil(t_end / dt))
    dt = t_end / steps
    every = max(1, int(round(1.0 / (sample_rate * dt))))
    khat = fd.stiffness_matrix(grid)
    m_tot = pl.m + pl.M + pl.rho * pl.L
    S1 = grid.first_moment
    thd, rd = params.setpoint.theta_d, params.setpoint.r_d
    out_w = np.zeros(n)

    def deriv(y):
        q, q_t, xc = y[:nq], y[nq : 2 * nq], y[2 * nq :]
        meas = C @ np.concatenate([[q[0] - thd, q[1] - rd], q[2:], q_t])
        u = (Ck @ xc if nk else 0.0) + Dk @ meas
        F = act @ u
        s, c = np.sin(q[0]), np.cos(q[0])
        tau = F[0] + pl.g * (S1 * c - s * (grid.masses @ q[2:]))
        f_w = -pl.EI_eff * (khat @ q[2:]) + F[2:] + grid.masses * pl.g * c
        th_tt, r_tt = fd.accelerations(s, c, q_t[0], q[2:], q_t[2:], tau, F[1], f_w, grid.masses, grid.nodes,
                                       pl.I_h, m_tot, S1, pl.g, out_w)
        dy = np.empty_like(y)
        dy[:nq] = q_t
        dy[nq], dy[nq + 1] = th_tt, r_tt
        dy[nq + 2 : 2 * nq] = out_w
        if nk:
            dy[2 * nq :] = Ak @ xc + Bk @ meas
        return dy

    y = np.zeros(2 * nq + nk)
    y[0], y[1] = params.initial.theta, params.initial.r
    if controller.kind == "lqr_observer":
        y[2 * nq], y[2 * nq + 1] = y[0] - thd, y[1] - rd
    samples = [y.copy()]
    stop = None
    for step in range(steps):
        k1 = deriv(y)
        k2 = deriv(y + 0.5 * dt * k1)
        k3 = deriv(y + 0.5 * dt * k2)
        k4 = deriv(y + dt * k3)
        y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(y)) or np.max(np.abs(y[2:nq])) > 10 * pl.L:
            stop = (step + 1) * dt
            break
        if (step + 1) % every == 0:
            samples.append(y.copy())
    Y = np.array(samples)
    return (Y[:, 0], Y[:, 1], Y[:, 2:nq], Y[:, nq + 2 : 2 * nq]), stop, dt


@pytest.mark.parametrize("kind", ["lqr_observer", "modal_pd"])
def test_spillover_designs_on_the_generic_path_match_the_old_integrator(kind):
    from vfm_analysis.spillover import models as sm
    from vfm_analysis.spillover.simulation import simulate_controller

    n = 10
    design = sm.plant_model("modal", 2, PAPER)
    c = sm.lqr_observer(design, PAPER) if kind == "lqr_observer" else sm.modal_pd(design, PAPER)
    truth = sm.plant_model("fd", n, PAPER)
    _, theta, r, w, w_t, status, stop = simulate_controller(c, PAPER, intervals=n, t_end=0.1, truth=truth)
    ref, old_stop, dt = _old_simulate_controller(c, PAPER, n, 0.1, 200.0, truth)
    # The 2-mode observer design is unstable on this truth (spillover) and stops as diverged, the
    # modal PD is passive and completes; the new path stops at most one step after the old (a stage
    # beyond 10 L makes the controller return NaN, and the state is non-finite at the end of that step).
    assert status == ("diverged" if kind == "lqr_observer" else "completed")
    assert (stop is None) == (old_stop is None)
    if stop is not None:
        assert 0 <= stop - old_stop <= 1.001 * dt
    # The same RK4 and the same forces, the sums in another order: rounding (1e-10 of each signal's scale).
    for got, want in zip((theta, r, w, w_t), ref):
        m = min(len(got), len(want))
        np.testing.assert_allclose(got[:m], want[:m], rtol=0, atol=1e-10 * np.max(np.abs(want[:m])))


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
def test_kelvin_voigt_force_is_eta_times_the_short_circuit_stiffness_on_w_t(case):
    """The kernel's f with eta minus f without is the response to -eta EI_eff Khat w_t alone (the
    short-circuit link's damping, under every law), solved by fd.accelerations with the dense Khat.

    At w = 0 the accelerations are linear in that force, so the difference is exact up to rounding.
    """
    from vfm_analysis.controllers import laws
    from vfm_analysis.simulation.kernel import _derivative

    eta, n = 1e-3, 8
    p = PAPER.replace(plant={"eta": eta})
    grid = fd.Grid.make(p.plant, n)
    k = laws.pack_constants(p, grid)
    k0 = k.copy()
    k0[layout.K_ETA] = 0.0
    y = np.zeros(2 * n + 7)
    y[0], y[1] = p.setpoint.theta_d, p.setpoint.r_d
    w_t = 1e-3 * np.random.default_rng(0).standard_normal(n)
    y[4 + n : 4 + 2 * n] = w_t
    dy = {}
    for key, kk in (("damped", k), ("undamped", k0)):
        dy[key] = np.zeros_like(y)
        _derivative(laws.CASES[case], 0.5, y, dy[key], n, np.zeros(n), kk, grid.nodes, grid.weights, grid.masses,
                    np.zeros(n + 1), np.zeros(n), np.zeros(3))
    EI = p.plant.EI_eff  # the short-circuit link's damping, the same under every law (model.md 8b)
    f = -eta * EI * fd.stiffness_matrix(grid) @ w_t
    pl = p.plant
    out = np.zeros(n)
    th_tt, _ = fd.accelerations(np.sin(y[0]), np.cos(y[0]), 0.0, np.zeros(n), w_t, 0.0, 0.0, f, grid.masses,
                                grid.nodes, pl.I_h, pl.m + pl.M + pl.rho * pl.L, grid.first_moment, 0.0, out)
    diff = dy["damped"] - dy["undamped"]
    np.testing.assert_allclose(diff[4 + n : 4 + 2 * n], out, rtol=0, atol=1e-12 * np.max(np.abs(out)))
    assert abs(diff[2 + n] - th_tt) <= 1e-10 * abs(th_tt)


@pytest.mark.parametrize("damping", [{"zeta": 20.0}, {"eta": 3e-2}])
def test_a_step_too_long_for_the_damping_is_refused(damping, monkeypatch):
    """Heavy damping overdamps the grid's fastest mode; its fast real root must stay within RK4's
    interval 2.78 / dt. The bound is sharp: with the check off, 5 % above it the run blows up,
    5 % below it completes. A ratio up to 1 sets no limit."""
    import re

    from vfm_analysis.simulation import simulate as module

    p = PAPER.replace(plant=damping)
    with pytest.raises(ValueError, match="too long for the damping") as info:
        simulate("open", p, intervals=10, t_end=0.01)
    limit = float(re.search(r"dt <= ([0-9.e+-]+) s", str(info.value)).group(1))
    monkeypatch.setattr(module, "_check_damping_step", lambda *a: None)
    # One sample per step and t_end a whole number of steps, so that exact sampling keeps dt as given.
    for factor, status in ((1.05, "diverged"), (0.95, "completed")):
        step = factor * limit
        assert simulate("open", p, intervals=10, t_end=400 * step, dt=step, sample_rate=1.0 / step).status == status
    monkeypatch.undo()
    assert simulate("open", PAPER.replace(plant={"zeta": 0.9}), intervals=10, t_end=0.05).status == "completed"


def test_nonlinear_io_system_controller_equals_its_statespace():
    """The same integrator law as a NonlinearIOSystem (dynamics/output called) and as a StateSpace."""
    lin = ct.ss([[-2.0]], [[1.0, 0.0]], [[-30.0]], [[0.0, -8.0]], inputs=["theta", "theta_t"], outputs=["tau"],
                states=["x"], name="lin")
    nl = ct.nlsys(lambda t, x, u, p: -2.0 * x + u[0], lambda t, x, u, p: -30.0 * x - 8.0 * u[1],
                  inputs=["theta", "theta_t"], outputs=["tau"], states=["x"], name="nl")
    p = PAPER.replace(initial={"theta": 0.1})
    a = simulate(lin, p, intervals=10, t_end=0.1)
    b = simulate(nl, p, intervals=10, t_end=0.1)
    assert b.case == "nl"
    np.testing.assert_allclose(b.tau, a.tau, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(b.theta, a.theta, rtol=1e-12, atol=1e-15)
