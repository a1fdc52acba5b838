"""Controllers of the user's: the grid of plant_system, TransferFunction controllers, wrong keys,
controllers that raise or return unusable actuators, read-only measurements, and results of user
controllers saved and loaded back."""

import control as ct
import numpy as np
import pytest

from vfm_analysis import paper, plant_system, simulate
from vfm_analysis.controllers.base import Controller
from vfm_analysis.results import files
from vfm_analysis.simulation.plant import plant_initial_state

PAPER = paper()


def _pd(t, m):
    return {"tau": -20.0 * m["theta"] - 5.0 * m["theta_t"]}


# ---------------------------------------------------------------- plant_system


def test_plant_system_takes_the_grid_of_the_parameters():
    """N from params.numerics.intervals, as simulate and state_space take it (it was always 10)."""
    p = PAPER.replace(numerics={"intervals": 6})
    sys = plant_system(p)
    assert sys.nstates == 2 * 6 + 4
    assert plant_initial_state(p).size == 2 * 6 + 4
    assert simulate("open", p, t_end=0.001).intervals == 6
    assert plant_system(p, 8).nstates == 2 * 8 + 4  # an explicit N still wins
    with pytest.raises(ValueError, match="intervals must be an integer of at least 4, got 2"):
        plant_system(p, 2)


# ---------------------------------------------------------------- TransferFunction


def test_transfer_function_controller_runs_as_its_state_space_realisation():
    """C(s) = -(5 s + 20)/(0.01 s + 1) = -500 + 48000/(s + 100), realised by hand: the same trajectory.

    RK4 commutes with a linear change of the controller's coordinates, so any realisation of the same
    transfer function gives the trajectory to rounding.
    """
    tf = ct.tf([-5.0, -20.0], [0.01, 1.0], inputs="theta", outputs="tau", name="lead")
    by_hand = ct.ss([[-100.0]], [[1.0]], [[48000.0]], [[-500.0]], inputs=["theta"], outputs=["tau"], name="lead")
    a = simulate(tf, PAPER, t_end=0.2)
    b = simulate(by_hand, PAPER, t_end=0.2)
    assert a.status == b.status == "completed"
    assert a.case == "lead"
    open_loop = simulate("open", PAPER, t_end=0.2)
    assert np.max(np.abs(b.theta - open_loop.theta)) > 1e-4  # the controller acts
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-9 * np.max(np.abs(b.tau)))
    np.testing.assert_allclose(a.w, b.w, rtol=1e-9, atol=1e-12)


def test_an_improper_or_discrete_transfer_function_is_refused():
    with pytest.raises(ValueError, match="cannot run as a controller: transfer function is non-proper"):
        simulate(ct.tf([1.0, 2.0, 3.0], [1.0, 1.0], inputs="theta", outputs="tau"), t_end=0.01)
    with pytest.raises(ValueError, match="continuous-time"):
        simulate(ct.tf([1.0], [1.0, 0.5], 0.01, inputs="theta", outputs="tau"), t_end=0.01)


# ---------------------------------------------------------------- wrong keys and outputs


def test_a_wrong_measurement_key_names_it_and_the_allowed_ones():
    with pytest.raises(ValueError) as info:
        simulate(lambda t, m: {"tau": -m["thetaa"]}, PAPER, t_end=0.01)
    text = str(info.value)
    assert "'thetaa' is not offered" in text
    assert "allowed: theta, theta_t, r, r_t, w_L, w_L_t, w, w_t" in text
    assert "\n" not in text


def test_the_measurements_still_raise_a_key_error_for_code_that_catches_it():
    seen = []

    def careful(t, m):
        try:
            m["missing"]
        except KeyError:
            seen.append(True)
        return {"tau": -m.get("nothing", 0.0)}

    assert simulate(careful, PAPER, t_end=0.002).status == "completed"
    assert seen


@pytest.mark.parametrize("out, match", [
    ({"tau": "1.0"}, "actuator 'tau' must be a real number, got str"),
    ({"tau": None}, "actuator 'tau' must be a real number, got NoneType"),
    ({"u_m": True}, "actuator 'u_m' must be a real number, got bool"),
    ({"tau": np.zeros(2)}, r"actuator 'tau' must be one number, got an array of shape \(2,\)"),
    ({"f_w": np.zeros(3)}, r"actuator 'f_w' must have shape \(10,\) \(the nodes x_1..x_N\), got shape \(3,\)"),
    ({"f_w": ["a"] * 10}, "actuator 'f_w' must be an array of 10 real numbers"),
    ({"f_w": None}, "actuator 'f_w' must be an array of 10 real numbers .* got None"),
    ([("tau", 1.0)], "output must be a dict of actuators, got list"),
])
def test_unusable_actuators_are_refused_naming_them(out, match):
    with pytest.raises(ValueError, match=match):
        simulate(lambda t, m: out, PAPER, t_end=0.01)


class _Declared(Controller):
    """Returns an actuator it did not declare."""

    name = "declared"
    actuators = ("tau",)

    def output(self, t, x, measured):
        return {"tau": 0.0, "u_m": 1.0}


class _WrongState(Controller):
    name = "wrongstate"
    states = ("z",)

    def initial_state(self, params):
        return np.zeros(3)

    def output(self, t, x, measured):
        return {}


class _WrongRates(Controller):
    name = "wrongrates"
    states = ("z",)

    def output(self, t, x, measured):
        return {}

    def dynamics(self, t, x, measured):
        return np.zeros(2)


class _Twice(Controller):
    name = "twice"
    actuators = ("tau", "tau")

    def output(self, t, x, measured):
        return {"tau": 0.0}


@pytest.mark.parametrize("controller, match", [
    (_Declared(), "actuator 'u_m' not allowed; allowed: tau$"),
    (_WrongState(), r"initial_state\(\) must return 1 real numbers .* got float64 of shape \(3,\)"),
    (_WrongRates(), r"dynamics\(\) must return 1 real numbers .* of shape \(2,\)"),
    (_Twice(), "'tau' named more than once"),
])
def test_controller_objects_with_surplus_duplicate_or_wrong_sized_signals_are_refused(controller, match):
    with pytest.raises(ValueError, match=match):
        simulate(controller, PAPER, t_end=0.01)


def test_a_nonlinear_system_returning_too_many_outputs_is_refused():
    sys = ct.nlsys(None, lambda t, x, u, p: np.array([0.0, 1.0]), inputs=["theta"], outputs=["tau"], name="nl")
    with pytest.raises(ValueError, match="output\\(\\) returned 2 values for the 1 outputs tau"):
        simulate(sys, PAPER, t_end=0.01)


def test_measured_deflections_are_read_only():
    """An in-place edit of m["w"] or m["w_t"] cannot change the plant: it is refused."""
    for key in ("w", "w_t"):
        def edit(t, m, key=key):
            m[key][:] = 0.0
            return {}

        with pytest.raises(ValueError, match="assignment destination is read-only"):
            simulate(edit, PAPER, t_end=0.01)


def test_measured_deflections_are_the_state():
    """Reading m["w"] still gives the nodal deflections (its last entry is the tip's w_L)."""
    seen = []

    def watch(t, m):
        seen.append((m["w"][-1], m["w_L"], m["w"].size))
        return {}

    simulate(watch, PAPER, t_end=0.001)
    assert all(a == b and n == 10 for a, b, n in seen)


# ---------------------------------------------------------------- a controller that raises


def _fails_later(t, m):
    if t >= 0.0301:
        raise RuntimeError("sensor lost")
    return _pd(t, m)


def test_a_controller_that_raises_keeps_the_partial_result(tmp_path):
    res = simulate(_fails_later, PAPER, t_end=0.1)
    assert res.status == "controller_error"
    assert "RuntimeError: sensor lost" in res.message
    assert "_fails_later" in res.message
    # The samples before the failure are the run of the same controller that does not fail.
    full = simulate(_pd, PAPER, t_end=0.1)
    k = res.t.size
    assert 25 < k < 35 and res.stop_time == pytest.approx(res.steps * res.dt)
    np.testing.assert_array_equal(res.t, full.t[:k])
    np.testing.assert_array_equal(res.w, full.w[:k])
    assert True not in res.funnel_held  # a run that stopped held no funnel to the end
    # Saved and loaded back (its case is the function's name, not a paper case).
    files.save_result(res, tmp_path / "r")
    back = files.load_result(tmp_path / "r")
    assert back.case == "_fails_later" and back.status == "controller_error"
    np.testing.assert_array_equal(back.w, res.w)


@pytest.mark.parametrize("where", ["output", "dynamics"])
def test_a_nonlinear_system_returning_none_is_refused_not_read_as_nan(where):
    """np.asarray(None, dtype=float) is NaN: a system returning None must be named, not simulated."""
    def out(t, x, u, p):
        return None if where == "output" else np.array([0.0])

    def upd(t, x, u, p):
        return None if where == "dynamics" else np.zeros(1)

    sys = ct.nlsys(upd, out, inputs=["theta"], outputs=["tau"], states=["z"], name="nl")
    with pytest.raises(ValueError, match=rf"system 'nl': {where}\(\) must return real numbers, got"):
        simulate(sys, PAPER, t_end=0.01)


def test_a_system_with_a_signal_named_twice_is_refused():
    """python-control keeps one label of a name given twice; the two inputs must not be merged silently."""
    twice = ct.ss([], [], [], [[-20.0, -5.0]], inputs=["theta", "theta"], outputs=["tau"], name="pd")
    with pytest.raises(ValueError, match="system 'pd' has 2 inputs but 1 distinct input names"):
        simulate(twice, PAPER, t_end=0.01)
