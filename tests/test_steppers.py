"""The simulator's steppers: one registry, one interface, one status table, one funnel monitor, a frozen plan."""

import dataclasses

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.controllers.paper import law
from vfm_analysis.simulation import kernel, steppers
from vfm_analysis.simulation import simulate as simulate_module
from vfm_analysis.simulation.generic import GenericStepper
from vfm_analysis.simulation.implicit import ImplicitStepper
from vfm_analysis.simulation.result import STATUSES


def test_the_status_table_names_a_result_status_for_every_code():
    codes = (kernel.COMPLETED, kernel.FUNNEL_BREACH, kernel.NON_FINITE, kernel.NEWTON_FAILED, kernel.INTERRUPTED,
             kernel.CONTROLLER_ERROR)
    assert len(set(codes)) == len(codes) == len(kernel.STATUS_OF)
    assert set(kernel.STATUS_OF) == set(codes) and set(kernel.STATUS_OF.values()) == set(STATUSES)


def test_the_funnel_monitor_keeps_the_first_crossing_of_each_funnel():
    crossed = np.full(3, np.nan)
    kernel.monitor_funnels(0.1, 0.5, -0.2, 0.0, 1.0, 0.1, 0.1, crossed)  # only |e2| >= lambda2
    assert np.isnan(crossed[0]) and crossed[1] == 0.1 and np.isnan(crossed[2])
    kernel.monitor_funnels(0.2, -1.0, 0.3, 0.1, 1.0, 0.1, 0.1, crossed)  # on the bound counts as crossed
    assert crossed.tolist() == [0.2, 0.1, 0.2]


def test_the_registry_holds_the_fused_steppers_and_simulate_runs_through_it(monkeypatch):
    assert set(steppers.METHODS) == {"rk4", "implicit"}
    built = []

    def spy(name):
        original = steppers.METHODS[name]

        def build(*args):
            stepper = original(*args)
            built.append((name, type(stepper)))
            return stepper
        return build

    for name in ("rk4", "implicit"):
        monkeypatch.setitem(steppers.METHODS, name, spy(name))
    a = simulate("proposed", paper(), t_end=0.01)
    b = simulate("proposed", paper(), t_end=0.01, integrator="implicit")
    assert built == [("rk4", steppers.RK4Stepper), ("implicit", ImplicitStepper)]
    assert a.integrator == "rk4" and b.integrator == "implicit"
    assert all(issubclass(c, kernel.Stepper) for c in (steppers.RK4Stepper, ImplicitStepper, GenericStepper))


def test_the_plan_is_frozen_and_is_what_the_run_took():
    p = paper()
    plan = steppers.plan(law("pid"), p, intervals=20, t_end=0.3, sample_rate=700.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.dt = 1.0
    res = simulate("pid", p, intervals=20, t_end=0.3, sample_rate=700.0)
    assert (plan.method, plan.intervals, plan.dt, plan.t_end) == (res.integrator, res.intervals, res.dt, 0.3)
    assert plan.n_steps == res.steps and plan.n_samples == res.t.size
    assert plan.params(p) == res.params  # the result's parameters are the plan's
    # 700 Hz does not divide 0.3 s: 210 samples, each a whole number of steps not above the bound's 80 %.
    assert plan.n_steps == 210 * plan.every and plan.every * plan.dt == pytest.approx(0.3 / 210, rel=1e-12)


def test_the_plan_resolves_auto_once_and_refuses_what_cannot_run():
    p = paper()
    assert steppers.plan(law("proposed"), p, intervals=200, t_end=0.01, integrator="auto").method == "implicit"
    assert steppers.plan(law("proposed"), p, intervals=10, t_end=0.01, integrator="auto").method == "rk4"
    with pytest.raises(ValueError, match="integrator must be one of rk4, implicit, auto, got 'euler'"):
        steppers.plan(law("proposed"), p, integrator="euler")
    with pytest.raises(ValueError, match="does not model actuator limits"):
        steppers.plan(law("pid"), p.replace(actuators={"u_m_max": 1.0}), integrator="implicit")


def test_the_generic_stepper_calls_a_controller_four_times_a_step_across_chunks():
    # More steps than one chunk (20000): the first stage of the step at a chunk's end is evaluated once,
    # so the controller is called 4 times per step and once more at the end, as an unchunked loop does.
    calls = []

    def hold(t, m):
        calls.append(t)
        return {"tau": -2.0 * (m["theta"] - 0.2) - m["theta_t"]}

    res = simulate(hold, paper(), t_end=4.2, dt=2e-4, sample_rate=100.0)
    assert res.status == "completed" and res.steps == 21000 > 20000
    assert len(calls) == 4 * res.steps + 1
    assert sorted(set(np.round(calls[::4], 12))) == list(np.round(np.arange(res.steps + 1) * res.dt, 12))


def test_a_generic_run_that_is_interrupted_keeps_its_samples(monkeypatch):
    def hold(t, m):
        if t >= 0.0505:
            raise KeyboardInterrupt
        return {"tau": -m["theta_t"]}

    res = simulate_module.simulate(hold, paper(), t_end=0.2)
    assert res.status == "interrupted" and res.stop_time == pytest.approx(0.0504, abs=1e-12)
    assert res.t[-1] == pytest.approx(0.05) and np.all(np.isfinite(res.theta))


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_chunks_of_any_length_give_the_same_run(monkeypatch, integrator):
    # The time loop runs in chunks bounded by a wall-time target (a stop signal is answered within it);
    # chunks of one step, which cut every sampling interval, must give the run of the usual chunks bit for bit.
    p = paper()
    kw = dict(intervals=10, t_end=0.05, integrator=integrator)
    usual = simulate("proposed", p, **kw)
    monkeypatch.setattr(simulate_module, "CHUNK_SECONDS", 1e-12)
    one_step = simulate("proposed", p, **kw)
    assert np.array_equal(usual.t, one_step.t)
    assert np.array_equal(usual.w, one_step.w) and np.array_equal(usual.theta, one_step.theta)
    assert np.array_equal(usual.tau, one_step.tau)
