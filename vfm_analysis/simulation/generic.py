"""The generic path of the simulator: any controller around the compiled plant.

The plant's right-hand side is the kernel's (the plant's march of :data:`kernel.MARCHES`,
inputs given per evaluation); the controller is called from
Python once per RK4 stage, and its own states are integrated with the same
stages (they follow the plant's entries in the state vector). A controller
without direct feedthrough and one with it are treated alike: the
actuators of a stage are those of the stage's state.

Cost: one step is four controller calls and four compiled evaluations:
about 30 us at N = 10 for a one-line Python function, 60 us for a
12-state StateSpace, against 0.4-0.55 us for the fused kernel of the
paper's laws (see :mod:`vfm_analysis.controllers.callable`).
"""

from __future__ import annotations

import numbers

import numpy as np

from vfm_analysis.controllers import layout
from vfm_analysis.controllers.base import (
    ACTUATORS,
    EXTRA_ACTUATORS,
    EXTRA_MEASUREMENTS,
    MEASUREMENTS,
    check_signals,
)
from vfm_analysis.simulation.kernel import (
    COMPLETED,
    CONTROLLER_ERROR,
    INTERRUPTED,
    NON_FINITE,
    Stepper,
    monitor_funnels,
    plant_derivative,
)
from vfm_analysis.simulation.sensing import sense

__all__ = ["ControllerError", "GenericStepper", "Measurements", "UnknownMeasurement", "check_actuators",
           "measurements", "plant_derivative"]

_OFFERED = MEASUREMENTS + EXTRA_MEASUREMENTS
_ALLOWED_ACTUATORS = ACTUATORS + EXTRA_ACTUATORS
# CONTROLLER_ERROR (the kernel's status table): the code of a run stopped by an exception of its controller.


class UnknownMeasurement(KeyError):
    """A controller asked for a measurement the simulator does not offer (a KeyError naming the allowed ones)."""

    def __str__(self) -> str:
        return (f"measurement {self.args[0]!r} is not offered; allowed: {', '.join(_OFFERED)} "
                f"(see vfm_analysis.controllers.base)")


class Measurements(dict):
    """The measurements given to a controller: a dict whose missing key names the allowed ones.

    Examples
    --------
    >>> m = Measurements(theta=0.1)
    >>> m["thetaa"]
    Traceback (most recent call last):
    ...
    vfm_analysis.simulation.generic.UnknownMeasurement: measurement 'thetaa' is not offered; allowed: theta, \
theta_t, r, r_t, w_L, w_L_t, w, w_t (see vfm_analysis.controllers.base)
    """

    __slots__ = ()

    def __missing__(self, key):
        raise UnknownMeasurement(key)


class ControllerError(Exception):
    """The controller raised (or returned something unusable) at time ``t`` [s]; ``__cause__`` is why.

    Parameters
    ----------
    name : str
        The controller's name.
    t : float
        The time of the failing call [s].
    reason : str
        What went wrong, in one line.
    """

    def __init__(self, name: str, t: float, reason: str):
        super().__init__(f"controller {name!r} failed at t = {t:.6g} s: {reason}")
        self.name, self.t, self.reason = name, t, reason


def measurements(y: np.ndarray, n: int) -> dict:
    """The measurements of the plant state ``y`` (see :mod:`vfm_analysis.controllers.base`).

    ``w`` and ``w_t`` are read-only views: a controller cannot change the plant's state through them.

    Parameters
    ----------
    y : ndarray
        A state (or a measured state) of the plant's layout.
    n : int
        Intervals N.

    Returns
    -------
    Measurements
        ``theta``, ``theta_t``, ``r``, ``r_t``, ``w_L``, ``w_L_t`` (floats) and ``w``, ``w_t`` (arrays (N,)).
    """
    if y.flags.writeable:  # views of a read-only array are read-only (the simulator passes one: no cost)
        y = y.view()
        y.flags.writeable = False
    v = y[: 4 + 2 * n].tolist()  # one conversion to floats, then plain indexing
    return Measurements(theta=v[0], theta_t=v[2 + n], r=v[1], r_t=v[3 + n], w_L=v[1 + n], w_L_t=v[3 + 2 * n],
                        w=y[2 : 2 + n], w_t=y[4 + n : 4 + 2 * n])


def _scalar(name: str, value) -> float:
    """A point actuator as a float; a ValueError naming it for a string, None, a bool or a wrong size."""
    if type(value) is float:  # the common case, first
        return value
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        if value.size == 1:
            return float(value.reshape(-1)[0])
        raise ValueError(f"actuator {name!r} must be one number, got an array of shape {value.shape}")
    raise ValueError(f"actuator {name!r} must be a real number, got {type(value).__name__} {value!r:.40}")


def check_actuators(u, n: int, allowed: tuple = _ALLOWED_ACTUATORS) -> tuple:
    """``(tau, u_m, u_L)`` and ``f_w`` (None or shape (n,)) of a controller's output ``u``, checked.

    Parameters
    ----------
    u : dict
        ``{name: value}``: ``tau`` [N m], ``u_m``, ``u_L`` [N] real numbers, ``f_w`` [N] an array of
        ``n`` real numbers.
    n : int
        Intervals on the link (the size of ``f_w``).
    allowed : tuple of str
        The actuators the controller declared.

    Returns
    -------
    tuple
        ``((tau, u_m, u_L), f_w)``: floats, the unnamed ones 0, and ``f_w`` None or an array (n,).

    Raises
    ------
    ValueError
        A non-dict, an actuator not in ``allowed`` (naming it and the allowed ones), a string, None, a
        bool or an array of the wrong size.

    Examples
    --------
    >>> check_actuators({"tau": 1.0}, 4)
    ((1.0, 0.0, 0.0), None)
    >>> check_actuators({"tau": "1.0"}, 4)
    Traceback (most recent call last):
    ...
    ValueError: actuator 'tau' must be a real number, got str '1.0'
    """
    if not isinstance(u, dict):
        raise ValueError(f"the controller's output must be a dict of actuators, got {type(u).__name__}")
    tau = u_m = u_L = 0.0
    f_w = None
    for key, value in u.items():  # one pass, floats first: this runs four times per step
        if key not in allowed:
            surplus = [k for k in u if k not in allowed]
            raise ValueError(f"actuator{'s' * (len(surplus) > 1)} {', '.join(map(repr, surplus))} not allowed; "
                             f"allowed: {', '.join(allowed)}")
        if key == "f_w":
            f_w = _field(value, n)
            continue
        if type(value) is not float:
            value = _scalar(key, value)
        if key == "tau":
            tau = value
        elif key == "u_m":
            u_m = value
        else:
            u_L = value
    return (tau, u_m, u_L), f_w


def _field(value, n: int) -> np.ndarray:
    """The nodal forces ``f_w`` as an array of shape (n,); a ValueError naming them otherwise."""
    if value is None:
        raise ValueError(f"actuator 'f_w' must be an array of {n} real numbers (nodal forces), got None")
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"actuator 'f_w' must be an array of {n} real numbers (nodal forces), got dtype "
                         f"{a.dtype} ({type(value).__name__})")
    if a.shape != (n,):
        raise ValueError(f"actuator 'f_w' must have shape ({n},) (the nodes x_1..x_N), got shape {a.shape}")
    return a


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class _Closed:
    """f(t, Y) of plant and controller together, Y = (plant state, controller states)."""

    def __init__(self, controller, n, k, grid, damping, size, line=None, sensors=None):
        self.c = controller
        self.line = line  # actuation.DelayLine of tau, u_m, u_L, or None (ideal actuators)
        self.sensors = sensors  # sensing.NoiseSource, or None (the controller measures the exact state)
        self.demand = (0.0, 0.0, 0.0)
        self.n = n
        self.k = k.copy()
        self.args = (grid.nodes, grid.weights, grid.masses)
        self.damping = damping
        self.size = size  # of the plant's part
        self.zero = np.zeros(n)
        self.forcing = np.zeros(n)
        self.dy = np.zeros(size)
        self.nx = len(controller.states)
        self.has_states = self.nx > 0
        self.name = getattr(controller, "name", type(controller).__name__)
        self.allowed = check_signals(f"controller {self.name!r}: actuator",
                                     getattr(controller, "actuators", _ALLOWED_ACTUATORS), _ALLOWED_ACTUATORS)

    def __call__(self, t, Y, ev=0, stage=0, write=False):
        """(Y_t, applied inputs) at time t; ``ev`` (4 step + stage) and ``write`` place the stage in the delay lines."""
        size = self.size
        Y.flags.writeable = False  # one flag for every view below: the controller cannot edit the state
        yp = Y[:size]
        xc = Y[size:]
        if self.sensors is None:
            m = measurements(yp, self.n)
        else:  # what the controller measures: the state with the sensor noise of this step (sensing.sense)
            src = self.sensors
            step = ev // 4
            k = step // src.settings.steps
            measured = np.empty(4 + 2 * self.n)
            sense(src.settings.config(k), src.rows(k, k), src.memory, step, stage == 0, yp, measured)
            m = measurements(measured, self.n)
        try:
            inputs, f_w = check_actuators(self.c.output(t, xc, m), self.n, self.allowed)
            rates = self._rates(t, xc, m) if self.has_states else None
        except Exception as exc:  # anything the user's code raises or returns wrong stops the run, saved
            raise ControllerError(self.name, t, _reason(exc)) from exc
        if self.line is not None:
            self.demand = inputs
            inputs = self.line.apply(ev, stage, write, inputs)
        self.k[layout.K_U_TAU : layout.K_U_L + 1] = inputs
        if f_w is None:
            forcing = self.zero
        else:
            forcing = self.forcing
            forcing[:] = f_w
        plant_derivative(yp, self.dy, self.n, self.k, *self.args, forcing, self.damping)
        if rates is None:
            return self.dy.copy(), inputs
        return np.concatenate([self.dy, rates]), inputs

    def _rates(self, t, xc, m):
        rates = np.asarray(self.c.dynamics(t, xc, m))
        if rates.dtype.kind not in "iuf" or rates.shape != (self.nx,):
            raise ValueError(f"dynamics() must return {self.nx} real numbers (one per state of "
                             f"{self.c.states}), got {rates.dtype} of shape {rates.shape}")
        return rates


class GenericStepper(Stepper):
    """Classical RK4 of plant and controller with a fixed step: the generic path behind :class:`Stepper`.

    The same interface as the fused laws' steppers (:data:`vfm_analysis.simulation.steppers.METHODS`):
    :meth:`evaluate` calls the controller at t = 0, :meth:`march` advances in chunks and stores a sample
    (the state and the applied inputs of the step's first stage) whenever the global step count is a
    multiple of ``every``. Each step's first stage is evaluated once, also across chunks (a controller
    is called four times per step and once more at the end, as an unchunked loop would call it).
    ``march`` returns the codes of :data:`~vfm_analysis.simulation.kernel.STATUS_OF`: NON_FINITE
    (counting the step that overflowed), INTERRUPTED (Ctrl-C between two controller calls) and
    CONTROLLER_ERROR, the controller raised, or returned something unusable, after its first call;
    :attr:`error` is then the :class:`ControllerError`.

    Parameters
    ----------
    controller : Controller
        The prepared controller.
    y0 : ndarray
        The plant's initial state (with the dissipated work entry).
    x0 : array_like
        The controller's initial states.
    n : int
        Intervals.
    k : ndarray
        Packed constants (the plant's inputs are written into a copy).
    grid : fd.Grid
        The grid.
    damping : None or ndarray
        The kernel's damping argument.
    plan_ : RunPlan
        The run's plan (its step and number of steps).
    thd, rd : float
        The set point (theta_d [rad], r_d [m]) of the funnel monitor.
    bounds : callable
        ``bounds(t)`` gives (lambda_1, lambda_2, lambda_3).
    line : actuation.DelayLine, optional
        Delays and limits tau, u_m, u_L as the kernel does.
    record : ndarray (S, 6), optional
        Receives each sample's demanded and applied inputs (with ``line``).
    sensors : sensing.NoiseSource, optional
        The run's sensor noise: the controller's measurements dict then holds the measured values
        (:func:`~vfm_analysis.simulation.sensing.sense`), the plant integrates the true state.

    Raises
    ------
    ValueError
        The controller's initial state ``x0`` does not have one entry per state.
    """

    cost_per_step = (3e-5, 0.0)  # a one-line Python function at N = 10 (see the module's description)

    def __init__(self, controller, y0, x0, n, k, grid, damping, plan_, thd, rd, bounds, line=None, record=None,
                 sensors=None):
        size = y0.size
        self.f = _Closed(controller, n, k, grid, damping, size, line, sensors)
        x0 = np.asarray(x0)
        if x0.dtype.kind not in "iuf" or x0.shape != (self.f.nx,):
            raise ValueError(f"controller {self.f.name!r}: initial_state() must return {self.f.nx} real numbers (one "
                             f"per state of {tuple(controller.states)}), got {x0.dtype} of shape {x0.shape}")
        self.Y = np.concatenate([y0, x0.astype(float)])
        self.size, self.n, self.dt, self.total = size, n, plan_.dt, plan_.n_steps
        self.thd, self.rd, self.bounds, self.record = thd, rd, bounds, record
        self.first = None  # (k1, applied inputs, demand) of the step the state is at, once evaluated
        self.stored = -1  # the step whose sample was stored last
        self.error = None

    def _first_stage(self, step):
        """k1 and the inputs at ``step``, evaluated once (the run's last pass only reads the delay lines)."""
        if self.first is None:
            k1, u = self.f(step * self.dt, self.Y, 4 * step, 0, step < self.total)
            self.first = (k1, u, self.f.demand)
        return self.first

    def _sample(self, step, every, states, inputs, index):
        """Store the sample of ``step`` (if it is one, and not stored yet) at row ``index``: the next free row."""
        if step % every != 0 or step == self.stored or index >= states.shape[0]:
            return index
        _, u, demand = self._first_stage(step)
        states[index] = self.Y[: self.size]
        inputs[index] = u
        if self.record is not None:
            self.record[index] = (*demand, *u)
        self.stored = step
        return index + 1

    def evaluate(self, y):
        """The controller's inputs at t = 0 (a ValueError if it cannot run at all: nothing to keep) and 0.

        Parameters
        ----------
        y : ndarray
            The plant's initial state (the stepper holds its own copy).

        Returns
        -------
        (ndarray (3,), int)
            The applied tau [N m], u_m [N], u_L [N], and 0 (the generic path has no funnel breach).
        """
        try:
            _, u, demand = self._first_stage(0)
        except ControllerError as exc:
            raise ValueError(f"controller {exc.name!r} cannot run: its first call (t = 0, before any step) "
                             f"failed: {exc.reason}") from exc.__cause__
        if self.record is not None:
            self.record[0] = (*demand, *u)
        self.stored = 0
        return np.array(u, dtype=float), 0

    def march(self, y, step0, n_steps, every, states, inputs, sample_index, crossed):
        """Up to ``n_steps`` steps (see :meth:`Stepper.march`); ``y`` receives the plant's part of the state.

        Parameters
        ----------
        y : ndarray
            Receives the plant's part of the state at the end.
        step0 : int
            The global index of the first step.
        n_steps : int
            Steps to take at most.
        every : int
            Steps per sample.
        states, inputs : ndarray
            The sample arrays, written at row ``sample_index`` on.
        sample_index : int
            The next sample's row.
        crossed : ndarray (3,)
            First time [s] of each funnel crossing (NaN: none yet), updated.

        Returns
        -------
        tuple
            (status code, steps taken, next sample row, 0).
        """
        f, dt, size, n = self.f, self.dt, self.size, self.n
        half = 0.5 * dt
        thd, rd, bounds = self.thd, self.rd, self.bounds
        # The monitor's own code, run by Python: a call of the compiled one from Python costs more (a few
        # us per step, some 10 % of a one-line controller's step).
        monitor = monitor_funnels.py_func
        status, taken = COMPLETED, 0
        try:
            for step in range(step0, step0 + n_steps):
                if step % every == 0:
                    sample_index = self._sample(step, every, states, inputs, sample_index)
                first = self.first
                k1 = (first if first is not None else self._first_stage(step))[0]
                t = step * dt
                ev = 4 * step
                Y = self.Y
                k2, _ = f(t + half, Y + half * k1, ev + 1, 1, True)
                k3, _ = f(t + half, Y + half * k2, ev + 2, 2, True)
                k4, _ = f(t + dt, Y + dt * k3, ev + 3, 3, True)
                Y = Y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                self.Y = Y
                self.first = None
                taken += 1
                if not np.all(np.isfinite(Y)):
                    status = NON_FINITE
                    break
                t1 = (step + 1) * dt
                lam = bounds(t1)
                monitor(t1, Y[0] - thd, Y[1] - rd, Y[1 + n], lam[0], lam[1], lam[2], crossed)
            else:  # the next step's first stage: the sample there (the run's last, at its end)
                sample_index = self._sample(step0 + n_steps, every, states, inputs, sample_index)
        except KeyboardInterrupt:
            status = INTERRUPTED
        except ControllerError as exc:
            status, self.error = CONTROLLER_ERROR, exc
        y[:] = self.Y[:size]
        return status, taken, sample_index, 0
