"""Sensor noise in the simulator ([sensors], simulation.sensing): what the laws see, seeded, never the plant's state."""

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.controllers.paper import Unfused
from vfm_analysis.model.params import from_toml, to_toml
from vfm_analysis.simulation import sensing
from vfm_analysis.simulation import simulate as simulate_module

FIELDS = ("theta", "theta_t", "r", "r_t", "w", "w_t", "tau", "u_m", "u_L", "v", "energy", "dissipated")
NOISY = {"theta_std": 2e-4, "r_std": 1e-4, "w_L_std": 1e-5, "w_std": 1e-6, "theta_t_std": 1e-3, "r_t_std": 1e-3,
         "w_L_t_std": 1e-4, "w_t_std": 1e-5, "seed": 11}
#: PID gains all zero: each test switches on the one it reads through.
ZERO_PID = {f"k{i}": 0.0 for i in range(1, 13)}


def _hold(t, m):
    """A user's controller (generic path): PD on theta and r."""
    return {"tau": -10.0 * (m["theta"] - 0.2) - 3.0 * m["theta_t"], "u_m": -5.0 * (m["r"] - 1.0) - 3.0 * m["r_t"],
            "u_L": -0.5 * m["w_L_t"]}


def _same(a, b):
    return all(np.array_equal(getattr(a, name), getattr(b, name)) for name in FIELDS)


def _stream(seed, rows, n, std):
    """The noise rows the contract states: default_rng(seed) standard normals, row after row, times std."""
    return np.random.default_rng(seed).standard_normal((rows, 4 + 2 * n)) * std


@pytest.mark.parametrize("case,integrator", [("pid", "rk4"), ("proposed", "rk4"), ("pid", "implicit"),
                                             ("proposed", "implicit"), (_hold, "rk4")])
def test_zero_noise_is_todays_run_bit_for_bit(case, integrator):
    p = paper()
    quiet = p.replace(sensors={"seed": 123, "sample_period": 1e-3})  # every std 0: the laws see the exact state
    assert not quiet.sensors.active and sensing.settings(quiet, 10, 2e-4) is None  # the unchanged path
    a = simulate(case, p, t_end=0.1, integrator=integrator)
    b = simulate(case, quiet, t_end=0.1, integrator=integrator)
    assert _same(a, b)


@pytest.mark.parametrize("case,integrator", [("pid", "rk4"), ("proposed", "rk4"), ("pid", "implicit"),
                                             (_hold, "rk4")])
def test_same_seed_same_run_and_another_seed_another(case, integrator):
    p = paper().replace(sensors=NOISY)
    a = simulate(case, p, t_end=0.1, integrator=integrator)
    b = simulate(case, p, t_end=0.1, integrator=integrator)
    c = simulate(case, p.replace(sensors={"seed": 12}), t_end=0.1, integrator=integrator)
    exact = simulate(case, paper(), t_end=0.1, integrator=integrator)
    assert a.status == b.status == c.status == "completed"
    assert _same(a, b)
    assert not np.array_equal(a.tau, c.tau) and not np.array_equal(a.theta, c.theta)
    assert not np.array_equal(a.theta, exact.theta)


def test_the_open_loop_measures_nothing_so_noise_cannot_reach_the_plant():
    """Noise on every measurement, added to the law's view only: the open loop's plant runs as without it."""
    a = simulate("open", paper(), t_end=0.1)
    b = simulate("open", paper().replace(sensors=NOISY), t_end=0.1)
    assert _same(a, b)


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
@pytest.mark.parametrize("gain,std,signal", [("k4", "r_std", "r"), ("k5", "r_t_std", "r_t"),
                                             ("k7", "w_L_std", "w_L"), ("k8", "w_L_t_std", "w_L_t")])
def test_the_law_sees_the_stated_noise(integrator, gain, std, signal):
    """One PID gain on one measurement (the others zero): the input it gives is -gain (signal + noise).

    The noise is the contract's stream (default_rng(seed), a row of 4 + 2N per step, in the state's layout),
    computed here independently; its sample std is the stated one.
    """
    sigma, seed, n, t_end = 1e-3, 5, 10, 0.2
    p = paper().replace(pid={**ZERO_PID, gain: 2.0}, sensors={std: sigma, "seed": seed})
    res = simulate("pid", p, t_end=t_end, intervals=n, integrator=integrator)
    assert res.status == "completed"
    every = int(round(res.t[1] / res.dt))
    index = {"r": 1, "r_t": 3 + n, "w_L": 1 + n, "w_L_t": 3 + 2 * n}[signal]
    stream = _stream(seed, res.steps + 1, n, sensing.settings(p, n, res.dt).std)
    xi = stream[::every, index][: res.t.size]
    true = {"r": res.r - p.setpoint.r_d, "r_t": res.r_t, "w_L": res.w[:, -1], "w_L_t": res.w_t[:, -1]}[signal]
    u = res.u_m if signal in ("r", "r_t") else res.u_L - p.plant.M * p.plant.g * np.cos(res.theta)
    seen = -u / 2.0 - true
    np.testing.assert_allclose(seen, xi, rtol=0, atol=1e-12)
    assert np.std(xi) == pytest.approx(sigma, rel=0.15)  # 201 samples: the sample std within 15 % (5 sigma)


def test_the_noise_is_held_over_the_sensor_sample_period():
    n, seed = 10, 9
    p = paper().replace(pid={**ZERO_PID, "k4": 1.0}, sensors={"r_std": 1e-3, "seed": seed, "sample_period": 6e-4})
    res = simulate("pid", p, t_end=0.1, intervals=n, sample_rate=5000.0)  # a sample each step (dt = 2e-4 s)
    s = sensing.settings(p, n, res.dt)
    assert s.steps == 3 and s.period == pytest.approx(6e-4)
    rows = _stream(seed, res.steps // 3 + 1, n, s.std)[:, 1]
    steps = np.arange(res.t.size)
    np.testing.assert_allclose(-res.u_m - (res.r - p.setpoint.r_d), rows[steps // 3], rtol=0, atol=1e-12)


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_rates_by_differences_are_the_difference_quotients_of_the_noisy_positions(integrator):
    n, seed, sigma = 10, 4, 1e-5
    p = paper().replace(pid={**ZERO_PID, "k5": 3.0}, sensors={"r_std": sigma, "seed": seed, "rates": "differences"})
    res = simulate("pid", p, t_end=0.05, intervals=n, sample_rate=5000.0, integrator=integrator)  # every step
    assert res.status == "completed"
    xi = _stream(seed, res.t.size, n, sensing.settings(p, n, res.dt).std)[:, 1]
    noisy = res.r + xi
    before = np.concatenate([[res.r[0]], noisy[:-1]])  # the sample before t = 0: the initial position, no noise
    np.testing.assert_allclose(-res.u_m / 3.0, (noisy - before) / res.dt, rtol=1e-9, atol=1e-9)


def test_rates_by_differences_on_the_generic_path():
    n, seed = 10, 2

    def law(t, m):
        return {"tau": -1.0 * m["theta_t"]}

    p = paper().replace(sensors={"theta_std": 1e-5, "seed": seed, "rates": "differences", "sample_period": 4e-4})
    res = simulate(law, p, t_end=0.02, intervals=n, sample_rate=5000.0)
    xi = _stream(seed, res.t.size, n, sensing.settings(p, n, res.dt).std)[:, 0]
    noisy = res.theta[::2] + xi[: res.theta[::2].size]  # the sensor samples, every two steps
    quotient = (noisy - np.concatenate([[res.theta[0]], noisy[:-1]])) / 4e-4
    np.testing.assert_allclose(-res.tau[::2], quotient, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(-res.tau[1::2], quotient[: res.tau[1::2].size], rtol=1e-12, atol=1e-12)  # held


@pytest.mark.parametrize("case", ["pid", "proposed"])
def test_the_fused_kernel_and_the_unfused_law_see_the_same_noise(case):
    """The kernel's noisy law (its forces of the measurement errors, its measured gravity compensation)
    against laws.law_inputs on the measurements dict (the generic path): two codes, the same run to rounding."""
    p = paper().replace(sensors=NOISY)
    a = simulate(case, p, intervals=10, t_end=0.2, sample_rate=100.0)
    b = simulate(Unfused(case), p, intervals=10, t_end=0.2, sample_rate=100.0)
    assert a.status == b.status == "completed"
    for name in ("theta", "r", "w", "w_t", "tau", "u_m", "u_L"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-10 * np.max(np.abs(x)), err_msg=name)


@pytest.mark.parametrize("integrator", ["rk4", "implicit"])
def test_noisy_runs_do_not_depend_on_how_they_are_cut(monkeypatch, integrator):
    p = paper().replace(sensors={**NOISY, "rates": "measured"})
    usual = simulate("pid", p, t_end=0.03, integrator=integrator)
    monkeypatch.setattr(simulate_module, "CHUNK_SECONDS", 1e-12)  # one-step chunks
    monkeypatch.setattr(sensing, "MAX_TABLE_BYTES", 1)  # and one-step noise tables
    cut = simulate("pid", p, t_end=0.03, integrator=integrator)
    assert _same(usual, cut)


def test_noise_with_actuator_limits_runs_and_clips():
    p = paper().replace(sensors=NOISY, actuators={"u_m_max": 5.0})
    res = simulate("proposed", p, t_end=0.1)
    assert res.status == "completed"
    assert np.array_equal(res.actuation.applied[:, 1], np.clip(res.actuation.demanded[:, 1], -5.0, 5.0))


@pytest.mark.parametrize("values,message", [
    ({"theta_std": -1.0}, "sensors.theta_std must be non-negative (0: no noise), got -1.0"),
    ({"w_t_std": float("inf")}, "sensors.w_t_std must be finite, got inf"),
    ({"r_std": "0.1"}, "sensors.r_std must be a number, got '0.1'"),
    ({"seed": -3}, "sensors.seed must be a non-negative integer, got -3"),
    ({"seed": 1.5}, "sensors.seed must be a non-negative integer, got 1.5"),
    ({"rates": "estimated"}, "sensors.rates = 'estimated' is not allowed; allowed: measured, differences"),
    ({"sample_period": 0.0}, "sensors.sample_period must be positive (absent: the time step), got 0.0"),
    ({"rates": "differences", "r_t_std": 0.1}, "sensors.r_t_std = 0.1 needs sensors.rates = 'measured'"),
])
def test_bad_sensor_settings_are_refused_naming_the_key(values, message):
    with pytest.raises(ValueError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        paper().replace(sensors=values)


def test_a_sensor_period_under_half_a_step_is_refused():
    with pytest.raises(ValueError, match=r"sensors.sample_period = 5e-05 s is under half the time step"):
        simulate("pid", paper().replace(sensors={"r_std": 1e-3, "sample_period": 5e-5}), t_end=0.01)


def test_the_sensors_table_round_trips_and_is_absent_by_default():
    assert "[sensors]" not in to_toml(paper())
    p = paper().replace(sensors={**NOISY, "sample_period": 1e-3})
    text = to_toml(p)
    assert "[sensors]" in text and from_toml(text) == p
    assert from_toml("[sensors]\nr_std = 0\nsample_period = 1\n").sensors.sample_period == 1.0
