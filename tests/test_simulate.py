"""The nonlinear simulator: conservation, the paper's claims for Cases 1-3, faults."""

import numpy as np
import pytest

from vfm_analysis import paper, simulate, stable_dt
from vfm_analysis.model import fd


@pytest.fixture(scope="module")
def runs():
    p = paper()
    return {case: simulate(case, p) for case in ("open", "pid", "proposed")}


def kinetic(result):
    grid = fd.Grid.make(result.params.plant, result.intervals)
    return fd.kinetic_energy(grid, result.params.plant, result.theta, result.w[:, 1:],
                             result.theta_t, result.r_t, result.w_t[:, 1:])


def test_energy_is_conserved_without_inputs_from_rest_under_gravity():
    result = simulate("open", paper(), t_end=1.0)
    assert result.status == "completed"
    largest_kinetic = kinetic(result).max()
    assert largest_kinetic > 0.05  # the arm really falls
    assert np.ptp(result.energy) < 0.005 * largest_kinetic


def test_energy_is_conserved_without_gravity_from_a_deflected_spinning_start():
    p = paper().replace(plant={"g": 0.0}, initial={"w_L": 0.0015, "theta_t": 1.0, "r_t": 0.2})
    result = simulate("open", p, t_end=1.0)
    largest_kinetic = kinetic(result).max()
    assert np.ptp(result.energy) < 0.005 * largest_kinetic
    assert np.ptp(result.r) > 0.05  # the cart moves: rigid and elastic coupling is exercised


def test_case1_is_unstable(runs):
    r = runs["open"]
    assert r.status == "completed"
    assert np.max(np.abs(r.w)) > 0.1  # tenths of a metre, as Fig. 3
    assert not any(r.funnel_held)


def test_case3_keeps_every_error_inside_its_funnel_and_settles(runs):
    r = runs["proposed"]
    p = r.params
    assert r.status == "completed"
    assert np.all(np.abs(r.e) < r.lam)
    assert all(r.funnel_held)
    assert abs(r.theta[-1] - p.setpoint.theta_d) < p.performance.lambda1_inf
    assert abs(r.r[-1] - p.setpoint.r_d) < p.performance.lambda2_inf
    assert np.max(np.abs(r.w[-1])) < p.performance.lambda3_inf


def test_case3_lyapunov_function_never_rises(runs):
    V = runs["proposed"].lyapunov
    assert np.all(np.isfinite(V))
    assert np.max(V - np.minimum.accumulate(V)) <= 1e-3 * V[0]
    assert V[-1] < 0.01 * V[0]


def first_below(result, i, fraction):
    e = np.abs(result.e[i])
    below = np.nonzero(e < fraction * e[0])[0]
    return result.t[below[0]] if below.size else np.inf


def test_case2_leaves_a_funnel_and_is_slower_than_case3(runs):
    pid, proposed = runs["pid"], runs["proposed"]
    assert pid.status == "completed"
    assert not all(pid.funnel_held)
    assert np.any(np.abs(pid.e) >= pid.lam)
    assert all(proposed.funnel_held)
    assert first_below(pid, 1, 0.01) > first_below(proposed, 1, 0.01)


def test_gravity_is_compensated_at_the_set_point():
    # Starting at the set point at rest, Case 3 must stay there: gravity cancels exactly.
    p = paper().replace(initial={"theta": 0.2, "r": 1.0})
    r = simulate("proposed", p, t_end=0.5)
    assert np.max(np.abs(r.theta - 0.2)) < 1e-12
    assert np.max(np.abs(r.w)) < 1e-12


def test_sampling_rate_sets_the_output_size():
    r = simulate("proposed", paper(), t_end=0.1, sample_rate=100.0)
    assert r.t.size == 11
    assert r.t[-1] == pytest.approx(0.1)


def test_a_funnel_breach_stops_the_run_with_the_partial_result():
    # Weak gains and a narrow tip funnel: the proposed law cannot hold e3.
    p = paper().replace(performance={"lambda3_0": 2.1e-5, "lambda3_inf": 2e-5})
    r = simulate("proposed", p, t_end=1.0)
    assert r.status == "funnel_breach"
    assert "e3" in r.message and "t =" in r.message
    assert 0 < r.stop_time < 1.0
    assert r.t[-1] <= r.stop_time
    assert np.all(np.isfinite(r.w))
    assert r.first_crossing[2] == pytest.approx(r.stop_time)


def test_a_diverging_run_stops_cleanly():
    # An absurd joint stiffness makes the explicit step unstable: the state blows up.
    p = paper().replace(pid={"k1": 1e9, "k2": 0.0, "k3": 0.0})
    r = simulate("pid", p, t_end=1.0)
    assert r.status == "diverged"
    assert "non-finite" in r.message
    assert np.all(np.isfinite(r.theta))


def test_step_above_the_stability_bound_is_refused_with_the_bound():
    bound = stable_dt(paper())
    with pytest.raises(ValueError, match=f"{bound:.4g}"):
        simulate("open", paper(), dt=1.01 * bound, t_end=0.1)


def test_automatic_step_is_stable_on_a_fine_grid():
    p = paper()
    r = simulate("proposed", p, intervals=40, t_end=0.05)
    assert r.dt <= stable_dt(p, 40)
    assert r.status == "completed"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"intervals": 3}, "intervals"),
        ({"t_end": 0.0}, "t_end"),
        ({"sample_rate": 1e6}, "sample_rate"),
        ({"dt": -1.0}, "dt"),
    ],
)
def test_bad_numerics_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        simulate("open", paper(), **kwargs)


def test_unknown_case_lists_the_allowed_ones():
    with pytest.raises(ValueError, match="open, pid, proposed"):
        simulate("lqr", paper())


@pytest.mark.parametrize(
    "change, match",
    [
        ({"numerics": {"dt": 1e-300}}, "time steps, more than"),
        ({"plant": {"rho": 1e-300}}, "time steps, more than"),
        ({"plant": {"L": 1e300}}, "no finite stability bound"),
    ],
)
def test_runs_that_could_never_finish_are_refused_before_they_start(change, match):
    with pytest.raises(ValueError, match=match):
        simulate("open", paper().replace(**change))
