"""The implicit midpoint integrator: order, agreement with RK4, energy, statuses.

References are independent of the code under test: RK4 runs at small steps
(fourth order, so their own time error is negligible next to the implicit
error measured), conservation of the undamped model's energy, and the
statuses defined by the physics (a funnel that cannot hold, a state that
overflows).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.model import fd
from vfm_analysis.simulation.stability import resolve_integrator


def _error(a, b) -> float:
    """Largest deviation of theta, r, w_L, each relative to the reference's own range."""
    out = 0.0
    for name in ("theta", "r", "w_L"):
        x, ref = getattr(a, name), getattr(b, name)
        assert x.shape == ref.shape
        out = max(out, float(np.max(np.abs(x - ref)) / max(np.ptp(ref), 1e-300)))
    return out


def _errors(a, b) -> dict:
    return {name: float(np.max(np.abs(getattr(a, name) - getattr(b, name))) / np.ptp(getattr(b, name)))
            for name in ("theta", "r", "w_L")}


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
@pytest.mark.parametrize("n", [10, 40])
def test_second_order_in_time(case, n):
    # Three steps halving, against RK4 at 2.5e-5 s (its error ~ (omega dt)^4, far below the implicit one;
    # halving it changes the errors below by < 1e-5 relative).
    p = paper()
    ref = simulate(case, p, intervals=n, dt=2.5e-5, t_end=1.0, sample_rate=250.0)
    runs = [simulate(case, p, intervals=n, dt=dt, t_end=1.0, sample_rate=250.0, integrator="implicit")
            for dt in (4e-4, 2e-4, 1e-4)]
    errors = [_errors(a, ref) for a in runs]
    for name in ("theta", "r", "w_L"):
        e = np.array([x[name] for x in errors])
        orders = np.log2(e[:-1] / e[1:])
        if name == "w_L" and case != "proposed":
            # The undamped tip of the open link and that of Case 2 (whose boundary voltage (38) is a
            # tip force ~ w_xxx, stiff like 1/dx^3) carry link modes up to 1700 (N = 10) and 28000
            # rad/s (N = 40), where h omega is 0.2-6: outside the asymptotic range. Measured orders
            # 1.5-2.3; the error still falls at least as dt^1.4 (and at most as dt^2.5).
            assert np.all((orders > 1.4) & (orders < 2.5)), (name, e, orders)
        else:
            # Second order: each halving divides the error by 4 (slope 2); 1.8-2.2 leaves room for
            # the O(dt^4) terms at the largest step; a first- or third-order slip fails.
            assert np.all((orders > 1.8) & (orders < 2.2)), (name, e, orders)


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
@pytest.mark.parametrize("n", [10, 40])
def test_agrees_with_small_step_rk4_over_the_paper_run(case, n):
    # The 4 s paper run at the paper's step. The tolerance is the second-order error predicted by
    # Richardson from the implicit runs at dt and dt/2 themselves: e(dt) ~ 4/3 |y(dt) - y(dt/2)|,
    # with 50 % margin for the higher-order terms.
    p = paper()
    ref = simulate(case, p, intervals=n, dt=2.5e-5)
    a = simulate(case, p, intervals=n, integrator="implicit")
    half = simulate(case, p, intervals=n, dt=1e-4, integrator="implicit")
    assert a.status == half.status == ref.status == "completed"
    assert a.dt == 2e-4 and a.integrator == "implicit" and ref.integrator == "rk4"
    predicted = 4.0 / 3.0 * _error(a, half)
    assert _error(a, ref) <= 1.5 * predicted
    assert np.array_equal(a.t, ref.t)  # the same sample times as RK4


@pytest.mark.parametrize("n", [10, 40])
def test_a_settled_case_3_run_is_not_called_diverged_and_agrees_with_rk4(n):
    # 20 s of Case 3: after about 10 s the state has settled (|e| ~ 1e-14), where a Newton test relative
    # to the decaying rates met its own rounding and called the finite run "diverged". The tolerance
    # against small-step RK4 is the same Richardson prediction as above.
    p = paper()
    a = simulate("proposed", p, intervals=n, t_end=20.0, integrator="implicit")
    assert a.status == "completed", a.message
    assert a.funnel_held == (True, True, True)
    half = simulate("proposed", p, intervals=n, t_end=20.0, dt=1e-4, integrator="implicit")
    ref = simulate("proposed", p, intervals=n, t_end=20.0, dt=2.5e-5)
    assert half.status == ref.status == "completed" and ref.funnel_held == (True, True, True)
    assert _error(a, ref) <= 1.5 * 4.0 / 3.0 * _error(a, half)
    assert abs(a.theta[-1] - ref.theta[-1]) <= 1e-9 and abs(a.r[-1] - ref.r[-1]) <= 1e-9  # both settled


def test_a_failed_newton_iteration_is_not_called_non_finite(monkeypatch):
    from vfm_analysis.simulation import implicit
    from vfm_analysis.simulation import simulate as simulate_module

    original = implicit.ImplicitStepper.march

    def march(self, y, step0, n_steps, *args):
        status, taken, sample, breach = original(self, y, step0, min(n_steps, 100), *args)
        return implicit.NEWTON_FAILED, taken, sample, 0

    monkeypatch.setattr(implicit.ImplicitStepper, "march", march)
    r = simulate_module.simulate("proposed", paper(), intervals=10, t_end=1.0, integrator="implicit")
    assert r.status == "diverged" and "non-finite" not in r.message and "Newton" in r.message, r.message
    assert r.stop_time == pytest.approx(100 * r.dt) and np.all(np.isfinite(r.w))


@pytest.mark.parametrize("g", [0.0, 9.81])
def test_undamped_energy_is_conserved_at_n200(g):
    # No inputs, no damping: E_k + E_p is an invariant of the semi-discrete model. Measured drift over
    # 4 s at dt = 2e-4 s: 1.5e-11 (g = 0) and 4e-8 (g = 9.81, the rounding floor of E_p's 5-point
    # form at N = 200, equal at dt/2 and growing ~N^3: 5e-9 at N = 100, for RK4 too) of the largest
    # kinetic energy. Stated tolerance: 1e-6 of it.
    p = paper().replace(plant={"g": g}, initial={"theta_t": 0.5, "w_L": 1e-3})
    r = simulate("open", p, intervals=200, dt=2e-4, integrator="implicit")
    assert r.status == "completed" and r.t[-1] == pytest.approx(4.0)
    grid = fd.Grid.make(p.plant, 200)
    kinetic = fd.kinetic_energy(grid, p.plant, r.theta, r.w[:, 1:], r.theta_t, r.r_t, r.w_t[:, 1:])
    assert np.ptp(r.energy) <= 1e-6 * np.max(kinetic)


def test_a_funnel_breach_stops_the_implicit_run():
    p = paper().replace(performance={"lambda3_0": 2.1e-5, "lambda3_inf": 2e-5})
    r = simulate("proposed", p, t_end=1.0, integrator="implicit")
    rk4 = simulate("proposed", p, t_end=1.0)
    assert r.status == rk4.status == "funnel_breach"
    assert "e3" in r.message
    assert 0 < r.stop_time < 1.0 and r.t[-1] <= r.stop_time
    # The same physical event: the breach within a few steps of RK4's.
    assert abs(r.stop_time - rk4.stop_time) <= 5 * r.dt
    assert np.all(np.isfinite(r.w))


def test_an_overflowing_run_is_diverged():
    p = paper().replace(initial={"theta_t": 1e150})
    r = simulate("open", p, t_end=0.1, integrator="implicit")
    assert r.status == "diverged" and "non-finite" in r.message


def test_interrupt_keeps_the_partial_result(monkeypatch):
    from vfm_analysis.simulation import implicit

    original = implicit.ImplicitStepper.march

    def march(self, y, step0, *args):
        if step0 > 0:  # Ctrl-C during the second chunk
            raise KeyboardInterrupt
        return original(self, y, step0, *args)

    monkeypatch.setattr(implicit.ImplicitStepper, "march", march)
    r = simulate("proposed", paper(), intervals=10, t_end=8.0, integrator="implicit")  # two chunks
    assert r.status == "interrupted" and r.stop_time == pytest.approx(4.0) and r.t[-1] <= 4.0


def test_implicit_step_is_not_bounded_by_the_explicit_bound():
    # dt = 2e-4 is 20 times RK4's bound at N = 160; RK4 refuses it, the implicit integrator runs it.
    with pytest.raises(ValueError, match="stability bound"):
        simulate("proposed", paper(), intervals=160, dt=2e-4, t_end=0.01)
    r = simulate("proposed", paper(), intervals=160, t_end=0.2, integrator="implicit")
    assert r.status == "completed" and r.dt == 2e-4


def test_auto_rule_and_summary():
    p = paper()
    assert resolve_integrator(p, 10, None, "auto") == "rk4"
    assert resolve_integrator(p, 200, None, "auto") == "implicit"
    assert resolve_integrator(p, 200, 1e-6, "auto") == "rk4"
    r = simulate("proposed", p, intervals=80, t_end=0.05, integrator="auto")
    assert r.integrator == "implicit" and r.summary()["integrator"] == "implicit" and r.summary()["dt"] == 2e-4
    with pytest.raises(ValueError, match="integrator"):
        simulate("proposed", p, t_end=0.05, integrator="euler")


def test_cli_integrator_option_is_recorded(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "vfm_analysis", "simulate", "--case", "proposed", "--intervals", "160",
                           "--t-end", "0.1", "--integrator", "implicit", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["integrator"] == "implicit" and summary["dt"] == 2e-4 and summary["status"] == "completed"
    assert "--integrator" in summary["argv"]
    bad = subprocess.run([sys.executable, "-m", "vfm_analysis", "simulate", "--case", "proposed", "--integrator",
                          "euler", "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2


def test_a_result_reruns_from_its_params_toml_with_its_integrator(tmp_path):
    # params.toml records the integrator that ran (auto resolved): rerunning it with no option repeats
    # the run. At N = 160 the implicit default step 2e-4 s is 20 times RK4's bound, so a params.toml
    # without the integrator would be refused by RK4.
    import tomllib

    from vfm_analysis.cli import main

    first, again = tmp_path / "first", tmp_path / "again"
    assert main(["simulate", "--case", "proposed", "--intervals", "160", "--t-end", "0.05", "--integrator", "auto",
                 "--out", str(first)]) == 0
    stored = tomllib.loads((first / "params.toml").read_text())["numerics"]
    assert stored["integrator"] == "implicit" and stored["dt"] == 2e-4
    assert main(["simulate", "--case", "proposed", "--config", str(first / "params.toml"), "--out", str(again)]) == 0
    a, b = (np.load(d / "result.npz") for d in (first, again))
    assert np.array_equal(a["w"], b["w"]) and np.array_equal(a["theta"], b["theta"])
    assert json.loads((again / "summary.json").read_text())["integrator"] == "implicit"
    # A bad value in the file is one clear error naming the key.
    bad = tmp_path / "bad.toml"
    bad.write_text('[numerics]\nintegrator = "euler"\n')
    with pytest.raises(ValueError, match=r"numerics.integrator = 'euler' is not allowed; allowed: rk4, implicit"):
        from vfm_analysis import load

        load(bad)


def test_fine_grid_observables_equal_the_dense_forms(monkeypatch):
    # From fd.DENSE_BELOW intervals on, curvatures, bending energy and the voltage's double integral
    # use O(N) stencils; they must give the dense matrices' numbers to rounding (1e-14 relative).
    from vfm_analysis.simulation import observables

    p = paper()
    grid = fd.Grid.make(p.plant, 40)
    w = np.random.default_rng(3).standard_normal((5, 40)) * 1e-3
    full = np.hstack([np.zeros((5, 1)), w])
    monkeypatch.setattr(fd, "DENSE_BELOW", 10**9)
    dense = (fd.curvatures(w, grid.dx), fd.bending_form(grid, w), observables.double_integral(full, grid.x))
    monkeypatch.setattr(fd, "DENSE_BELOW", 0)
    fine = (fd.curvatures(w, grid.dx), fd.bending_form(grid, w), observables.double_integral(full, grid.x))
    for a, b in zip(dense, fine):
        assert np.allclose(a, b, rtol=1e-13, atol=1e-14 * np.max(np.abs(a)))


@pytest.mark.parametrize("case", ["open", "pid", "proposed"])
@pytest.mark.parametrize("n", [10, 40])
def test_kelvin_voigt_damped_runs_agree_with_small_step_rk4(case, n):
    # The same Richardson-derived tolerance as the undamped comparison, on a link with eta = 1e-4 s
    # (every clamped mode's damping ratio eta omega / 2: 0.1 % to 20 % at N = 40); the dissipated work
    # agrees with RK4's to the same relative order.
    p = paper().replace(plant={"eta": 1e-4})
    ref = simulate(case, p, intervals=n, dt=2.5e-5)
    a = simulate(case, p, intervals=n, integrator="implicit")
    half = simulate(case, p, intervals=n, dt=1e-4, integrator="implicit")
    assert a.status == half.status == ref.status == "completed"
    predicted = 4.0 / 3.0 * _error(a, half)
    assert 0 < _error(a, ref) <= 1.5 * predicted
    assert a.dissipated[-1] > 0 and abs(a.dissipated[-1] - ref.dissipated[-1]) <= 1e-4 * ref.dissipated[-1]


@pytest.mark.parametrize("g", [0.0, 9.81])
def test_energy_plus_dissipated_work_is_conserved_with_kelvin_voigt_damping_at_n200(g):
    # No inputs, eta = 1e-4 s: E_k + E_p + W_dissipated is the invariant. The implicit midpoint rule
    # integrates W by the same midpoint rates as the link, so the balance keeps the undamped floor
    # (measured 1.5e-11 and 4e-8 of the largest kinetic energy, as without damping) while the work
    # dissipated is 6e-7 (g = 0) and 3e-3 (g = 9.81) of it. Stated tolerance: 1e-6, as undamped.
    p = paper().replace(plant={"g": g, "eta": 1e-4}, initial={"theta_t": 0.5, "w_L": 1e-3})
    r = simulate("open", p, intervals=200, dt=2e-4, integrator="implicit")
    assert r.status == "completed"
    grid = fd.Grid.make(p.plant, 200)
    kinetic = np.max(fd.kinetic_energy(grid, p.plant, r.theta, r.w[:, 1:], r.theta_t, r.r_t, r.w_t[:, 1:]))
    assert r.dissipated[-1] >= 5e-7 * kinetic  # damping acted: the balance below is not trivially met
    assert np.ptp(r.energy + r.dissipated) <= 1e-6 * kinetic
    assert np.all(np.diff(r.dissipated) >= 0)


def test_the_implicit_integrator_refuses_modal_damping_instead_of_ignoring_it():
    with pytest.raises(ValueError, match="modal damping"):
        simulate("proposed", paper().replace(plant={"zeta": 0.01}), t_end=0.01, integrator="implicit")
    # auto takes RK4, which models it, even where it would otherwise pick the implicit integrator.
    p = paper().replace(plant={"zeta": 0.01})
    assert resolve_integrator(p, 200, None, "auto") == "rk4"
    assert simulate("proposed", p, intervals=20, t_end=0.01, integrator="auto").integrator == "rk4"


def test_the_implicit_integrator_refuses_a_user_controller():
    with pytest.raises(ValueError, match="paper's laws only"):
        simulate(lambda t, m: {"tau": 0.0}, t_end=0.01, integrator="implicit")
    # auto runs it with RK4, on a grid where it picks the implicit integrator for the paper's laws.
    r = simulate(lambda t, m: {"tau": 0.0}, intervals=80, t_end=0.002, integrator="auto")
    assert r.integrator == "rk4" and r.params.numerics.integrator == "rk4"


def test_a_step_double_precision_cannot_solve_is_refused_before_the_run():
    # N = 1e6 at the paper's step: eps (dt/2 omega_max)^2 ~ 700, and the first step's Newton iteration did
    # not converge (the run was called "diverged" at t < dt). Refused now before anything is allocated,
    # naming the step and the grid that fit; the grids measured to converge stay allowed.
    from vfm_analysis.simulation.stability import IMPLICIT_ROUNDING_MAX, check_feasible, check_implicit_conditioning

    p = paper()
    with pytest.raises(ValueError, match=r"intervals = 1000000 with dt = 0.0002 s: .* use dt <= ([0-9.e-]+) s or at "
                                         r"most about (\d+) intervals") as info:
        simulate("proposed", p, intervals=10**6, t_end=1e-3, integrator="implicit")
    dt_max, n_max = re.search(r"use dt <= ([0-9.e-]+) s or at most about (\d+) intervals", str(info.value)).groups()
    check_implicit_conditioning(p, 10**6, 0.99 * float(dt_max))  # what the message allows is allowed
    check_implicit_conditioning(p, int(n_max), 2e-4)
    with pytest.raises(ValueError):
        check_implicit_conditioning(p, int(1.05 * int(n_max)), 2e-4)
    check_feasible(p.replace(numerics={"intervals": 10**5, "t_end": 1e-3}), integrator="implicit")
    assert IMPLICIT_ROUNDING_MAX < 679.0  # below the measure at which N = 1e6 failed
