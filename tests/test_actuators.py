"""Actuator limits and transport delays in the simulator ([actuators], simulation.actuation)."""

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.controllers.base import Controller
from vfm_analysis.controllers.paper import Unfused
from vfm_analysis.model import fd
from vfm_analysis.model.params import from_toml, to_toml
from vfm_analysis.spillover.models import double_integral_matrix

FIELDS = ("theta", "theta_t", "r", "r_t", "w", "w_t", "tau", "u_m", "u_L", "v", "energy", "dissipated")
HIGH = {"tau_max": 1e6, "u_m_max": 1e6, "u_L_max": 1e6, "v_max": 1e9}


def _hold(t, m):
    """A user's controller (generic path): PD on theta and r."""
    return {"tau": -10.0 * (m["theta"] - 0.2) - 3.0 * m["theta_t"], "u_m": -5.0 * (m["r"] - 1.0) - 3.0 * m["r_t"],
            "u_L": -0.5 * m["w_L_t"]}


@pytest.mark.parametrize("case", ["pid", "proposed", "open", _hold])
def test_limit_far_above_the_demand_gives_the_unlimited_run_bit_for_bit(case):
    p = paper()
    high = HIGH if not callable(case) else {k: v for k, v in HIGH.items() if k != "v_max"}
    base = simulate(case, p, t_end=0.5)
    limited = simulate(case, p.replace(actuators={**high, "tau_delay": 0.0, "v_delay": 0.0}), t_end=0.5)
    assert base.actuation is None and limited.actuation is not None
    for name in FIELDS:
        assert np.array_equal(getattr(base, name), getattr(limited, name)), name
    peak = np.max(np.abs(limited.actuation.demanded), axis=0)
    assert np.all(peak < 1e6) and np.all(peak > 0 if case != "open" else peak == 0)
    assert limited.actuation.saturated_time == {"tau": 0.0, "u_m": 0.0, "u_L": 0.0, "v": 0.0}
    assert np.array_equal(limited.actuation.applied, limited.actuation.demanded)


@pytest.mark.parametrize("case", ["pid", "proposed"])
def test_a_limit_below_the_demand_clips_exactly(case):
    lim = np.array([2.0, 5.0, 0.1])
    res = simulate(case, paper().replace(actuators={"tau_max": 2.0, "u_m_max": 5.0, "u_L_max": 0.1, "v_max": 3.0}),
                   t_end=0.3)
    a = res.actuation
    assert np.array_equal(a.applied, np.clip(a.demanded, -lim, lim))
    assert np.array_equal(a.v_applied, np.clip(a.v_demanded, -3.0, 3.0))
    assert np.all(np.max(np.abs(a.demanded), axis=0) > lim)  # the limits bite
    assert np.max(np.abs(a.v_demanded)) > 3.0
    # What the plant received is the actuator's output (to rounding).
    np.testing.assert_allclose(np.column_stack([res.tau, res.u_m, res.u_L]), a.applied, rtol=1e-12, atol=1e-12)
    for name in ("tau", "u_m", "u_L", "v"):
        assert 0.0 < a.saturated_time[name] <= res.steps * res.dt * (1 + 1e-12)  # the time simulated
    assert res.summary()["saturated_time"] == a.saturated_time


def test_saturated_time_is_the_time_at_the_limit():
    """u_L_max tiny: u_L is at its limit from start to end, so its saturated time is the run's length."""
    res = simulate("pid", paper().replace(actuators={"u_L_max": 1e-6}), t_end=0.2)
    assert res.status == "completed"
    assert res.actuation.saturated_time["u_L"] == pytest.approx(0.2, rel=1e-12)
    assert res.actuation.saturated_time["tau"] == 0.0


@pytest.mark.parametrize("case", ["pid", "proposed", _hold])
def test_a_delayed_actuator_applies_the_demand_of_t_minus_delay(case):
    dt = 2e-4
    delays = {"tau_delay": 1e-3, "u_m_delay": 2e-3, "u_L_delay": 4e-4}
    if not callable(case):
        delays["v_delay"] = 1.2e-3
    res = simulate(case, paper().replace(actuators=delays), t_end=0.05, dt=dt, sample_rate=1.0 / dt)
    a = res.actuation
    assert res.t.size > 20
    for i, name in enumerate(("tau", "u_m", "u_L")):
        m = int(round(delays[f"{name}_delay"] / dt))
        assert a.delays[name] == pytest.approx(m * dt)
        assert np.all(a.applied[:m, i] == 0.0)  # the history before t = 0 is zero
        assert np.array_equal(a.applied[m:, i], a.demanded[:-m, i])
        assert np.any(a.demanded[:, i] != 0.0)
    if not callable(case):
        assert np.all(a.v_applied[:6] == 0.0)
        assert np.array_equal(a.v_applied[6:], a.v_demanded[:-6])


def test_the_demanded_voltage_is_the_law_read_from_the_free_end():
    """The kernel's voltage field against (26) assembled independently: c1 (kp4 II w + kd4 II w_t) - g rho c1 c
    (L - x)^2 / 2 + c2 w_xx, the double integrals from the free end (spillover.models)."""
    p = paper()
    res = simulate("proposed", p.replace(actuators={"v_max": 1e9}), t_end=0.2, intervals=12)
    grid = fd.Grid.make(p.plant, 12)
    II = double_integral_matrix(grid, "free_end")
    curv = fd.curvature_matrix(12, grid.dx)
    pl, g = p.plant, p.proposed
    w, w_t = res.w[:, 1:], res.w_t[:, 1:]
    v = (pl.c1 * (g.kp4 * w @ II.T + g.kd4 * w_t @ II.T) + pl.c2 * w @ curv.T
         - pl.g * pl.rho * pl.c1 * np.cos(res.theta)[:, None] * (pl.L - grid.x[None, :]) ** 2 / 2)
    np.testing.assert_allclose(res.actuation.v_demanded, v, rtol=0, atol=1e-9 * np.max(np.abs(v)))


class _ClippedReference(Controller):
    """The proposed law with its voltage clipped, on the generic path, from dense matrices.

    tau, u_m, u_L are the law's (Unfused); the link forces are -(b h_L/beta_L) D^T diag(nuc) clip(v) with v the
    free-end voltage (26): an implementation of the weak form separate from the kernel's.
    """

    name = "clipped_reference"
    actuators = ("tau", "u_m", "u_L", "f_w")  # the link forces are its own (f_w), declared as such

    def __init__(self, v_max):
        self.v_max = v_max
        self.law = Unfused("proposed")

    def prepare(self, params, grid):
        self.run = self.law.prepare(params, grid)
        self.p, self.grid = params, grid
        n = grid.intervals
        nuc = np.full(n + 1, grid.dx)
        nuc[0] = nuc[-1] = grid.dx / 2
        curv = fd.curvature_matrix(n, grid.dx)
        self.act = params.plant.piezo_gain * curv.T * nuc[None, :]
        self.II, self.curv = double_integral_matrix(grid, "free_end"), curv
        return self

    def output(self, t, x, m):
        u = self.run.output(t, x, m)
        pl, g = self.p.plant, self.p.proposed
        v = (pl.c1 * (g.kp4 * self.II @ m["w"] + g.kd4 * self.II @ m["w_t"]) + pl.c2 * self.curv @ m["w"]
             - pl.g * pl.rho * pl.c1 * np.cos(m["theta"]) * (pl.L - self.grid.x) ** 2 / 2)
        u["f_w"] = -self.act @ np.clip(v, -self.v_max, self.v_max)
        return u

    def voltage(self, params, grid, theta, w, w_t):
        return np.zeros_like(np.asarray(w, dtype=float))


@pytest.mark.parametrize("v_max", [1e9, 50.0])
def test_a_clipped_voltage_acts_through_the_weak_form(v_max):
    """The kernel's clipped voltage against the dense weak form on the generic path (same RK4 steps)."""
    p = paper()
    kernel = simulate("proposed", p.replace(actuators={"v_max": v_max}), t_end=0.3)
    reference = simulate(_ClippedReference(v_max), p, t_end=0.3)
    assert kernel.status == reference.status == "completed"
    if v_max < 1e3:
        assert kernel.actuation.saturated_time["v"] > 0.02
    scale = np.max(np.abs(kernel.w))
    np.testing.assert_allclose(kernel.w, reference.w, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(kernel.theta, reference.theta, rtol=0, atol=1e-11)
    np.testing.assert_allclose(kernel.r, reference.r, rtol=0, atol=1e-11)


def test_the_implicit_integrator_refuses_actuators_and_auto_takes_rk4():
    p = paper().replace(actuators={"tau_delay": 1e-3})
    with pytest.raises(ValueError, match="implicit.*actuator"):
        simulate("pid", p, t_end=0.01, integrator="implicit")
    assert simulate("pid", p, t_end=0.01, integrator="auto").integrator == "rk4"


def test_bad_actuator_settings_are_refused():
    p = paper()
    for table, match in (({"tau_max": 0.0}, "actuators.tau_max must be positive"),
                         ({"v_delay": -1e-3}, "actuators.v_delay must be non-negative"),
                         ({"u_m_delay": float("inf")}, "actuators.u_m_delay must be finite"),
                         ({"u_L_max": "big"}, "actuators.u_L_max must be a number")):
        with pytest.raises(ValueError, match=match):
            p.replace(actuators=table)
    with pytest.raises(ValueError, match="u_m_delay = 1e-05 s is under half the time step"):
        simulate("pid", p.replace(actuators={"u_m_delay": 1e-5}), t_end=0.01)
    with pytest.raises(ValueError, match="v_max and v_delay act on the voltage field"):
        simulate(_hold, p.replace(actuators={"v_max": 10.0}), t_end=0.01)


def test_actuators_in_toml():
    p = paper()
    assert "[actuators]" not in to_toml(p) and "[controller]" not in to_toml(p)  # the paper's files unchanged
    q = p.replace(actuators={"tau_max": 5, "v_delay": 1e-3})
    text = to_toml(q)
    assert "[actuators]" in text and "tau_max = 5.0" in text and "u_m_max" not in text  # absent: no limit
    assert from_toml(text) == q
    assert from_toml("[actuators]\nu_m_max = inf\n").actuators == p.actuators  # inf: no limit (None)
    assert from_toml("[actuators]\nu_m_max = 30\n").actuators.u_m_max == 30.0
    assert simulate("open", p, t_end=0.01).summary()["saturated_time"] == {"tau": 0.0, "u_m": 0.0, "u_L": 0.0,
                                                                          "v": 0.0}


def test_the_kernel_and_the_generic_path_delay_and_clip_alike():
    """Two implementations of the delay line and the limits (compiled kernel, Python on the generic path):
    the PID law fused and unfused, with every point actuator delayed and limited, give the same run."""
    p = paper().replace(actuators={"tau_max": 3.0, "u_m_max": 15.0, "u_L_delay": 6e-4, "tau_delay": 4e-4,
                                   "u_m_delay": 1e-3})
    fused = simulate("pid", p, t_end=0.3)
    generic = simulate(Unfused("pid"), p, t_end=0.3)
    assert fused.status == generic.status == "completed"
    assert fused.actuation.saturated_time["tau"] > 0 and fused.actuation.saturated_time["u_m"] > 0
    for name in ("tau", "u_m"):
        assert fused.actuation.saturated_time[name] == pytest.approx(generic.actuation.saturated_time[name],
                                                                     abs=1e-9)
    np.testing.assert_allclose(fused.w, generic.w, rtol=0, atol=1e-10 * np.max(np.abs(fused.w)))
    np.testing.assert_allclose(fused.theta, generic.theta, rtol=0, atol=1e-11)
    np.testing.assert_allclose(fused.actuation.applied, generic.actuation.applied, rtol=0, atol=1e-9)


@pytest.mark.parametrize("actuators", [{"u_m_max": 5.0, "tau_delay": 4e-4},  # point inputs only
                                       {"u_L_max": 0.1, "v_max": 3.0}],  # and the voltage
                         ids=["point", "voltage"])
def test_the_actuation_record_round_trips_through_result_npz(tmp_path, actuators):
    from vfm_analysis.results.files import RESULT_ARRAYS, load_result, save_result

    res = simulate("proposed", paper().replace(actuators=actuators), t_end=0.05)
    rec = res.actuation
    assert np.any(rec.applied != rec.demanded)  # the record is not trivial: something was clipped or delayed
    stored = load_result(save_result(res, tmp_path / "run"))
    names = tuple(stored.arrays())
    assert names[: len(RESULT_ARRAYS)] == RESULT_ARRAYS
    assert ("v_demanded" in names) == ("v_max" in actuators)
    back = stored.actuation
    assert back is not None
    for name in ("demanded", "applied", "v_demanded", "v_applied"):
        a, b = getattr(rec, name), getattr(back, name)
        assert (a is None and b is None) or a.tobytes() == b.tobytes(), name
    assert back.saturated_time == rec.saturated_time
    assert back.limits == rec.limits and back.delays == rec.delays
    # An ideal run stores no record and reads back none.
    ideal = load_result(save_result(simulate("proposed", paper(), t_end=0.01), tmp_path / "ideal"))
    assert tuple(ideal.arrays()) == RESULT_ARRAYS and ideal.actuation is None


def test_a_stored_record_without_actuators_in_its_parameters_is_refused(tmp_path):
    from vfm_analysis.results.files import load_result, save_result
    from vfm_analysis.simulation.result import SimulationResult

    res = simulate("pid", paper().replace(actuators={"u_m_max": 5.0}), t_end=0.01)
    stored = load_result(save_result(res, tmp_path / "run"))
    with pytest.raises(ValueError, match="actuation record but the parameters have no"):
        SimulationResult.from_arrays(stored.arrays(), stored.summary(), paper())
