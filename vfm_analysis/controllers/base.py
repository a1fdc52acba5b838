"""The interface every controller implements, the paper's laws and any user's.

A controller reads named *measurements* of the plant and returns named
*actuators*; it may carry its own states (integrators, observer states),
integrated by the simulator with the same RK4 stages as the plant. The set
point is the controller's business: the simulator forms no error signals.

Measurements (:data:`MEASUREMENTS`, floats): ``theta`` [rad], ``theta_t``
[rad/s], ``r`` [m], ``r_t`` [m/s], ``w_L`` [m], ``w_L_t`` [m/s]; also offered
(:data:`EXTRA_MEASUREMENTS`): ``w``, ``w_t``, the nodal deflections and rates
at x_1..x_N (arrays [m], [m/s]).

Actuators (:data:`ACTUATORS`): ``tau`` [N m] at the joint, ``u_m`` [N] on the
cart, ``u_L`` [N] at the tip; also (:data:`EXTRA_ACTUATORS`) ``f_w``, the
generalised forces [N] on the link nodes x_1..x_N (a distributed load,
e.g. the piezo voltage's, in the weak form of the grid). An actuator a
controller does not name is zero.

Examples
--------
>>> import numpy as np
>>> class Hold(Controller):
...     name = "hold"
...     measurements = ("theta", "theta_t")
...     actuators = ("tau",)
...     def output(self, t, x, measured):
...         return {"tau": -10.0 * measured["theta"] - 2.0 * measured["theta_t"]}
>>> Hold().output(0.0, np.zeros(0), {"theta": 0.1, "theta_t": 0.0})
{'tau': -1.0}
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ACTUATORS",
    "EXTRA_ACTUATORS",
    "EXTRA_MEASUREMENTS",
    "MEASUREMENTS",
    "SETPOINTS",
    "Controller",
    "Linearisation",
    "check_signals",
]

#: Scalar measurements offered to every controller.
MEASUREMENTS = ("theta", "theta_t", "r", "r_t", "w_L", "w_L_t")
#: Nodal measurements (arrays over x_1..x_N) also offered.
EXTRA_MEASUREMENTS = ("w", "w_t")
#: Set points a python-control controller may take as inputs (``setpoint.theta_d`` [rad], ``setpoint.r_d`` [m]
#: of the run's parameters; see :class:`~vfm_analysis.controllers.statespace.SystemController`).
SETPOINTS = ("theta_d", "r_d")
#: Point actuators.
ACTUATORS = ("tau", "u_m", "u_L")
#: Nodal generalised forces (array over x_1..x_N).
EXTRA_ACTUATORS = ("f_w",)


def check_signals(what: str, names, allowed) -> tuple:
    """The names as a tuple; a one-line ValueError for a name not in ``allowed`` or named twice.

    Parameters
    ----------
    what : str
        What the names are, for the message (``"controller output"``, ...).
    names : iterable of str
        The signal names given.
    allowed : sequence of str
        The names that may be given.

    Returns
    -------
    tuple of str
        ``names``, in their order.

    Raises
    ------
    ValueError
        Naming the signals not in ``allowed`` (or not strings), or those
        named more than once.

    Examples
    --------
    >>> check_signals("controller output", ["tau", "u_m"], ACTUATORS)
    ('tau', 'u_m')
    >>> check_signals("controller output", ["tau", "tau"], ACTUATORS)
    Traceback (most recent call last):
    ...
    ValueError: controller output 'tau' named more than once; each of tau, u_m, u_L at most once
    """
    names = tuple(names)
    bad = [n for n in names if not isinstance(n, str) or n not in allowed]
    if bad:
        raise ValueError(f"{what} {', '.join(map(repr, bad))} not allowed; allowed: {', '.join(allowed)}")
    twice = sorted({n for n in names if names.count(n) > 1}, key=names.index)
    if twice:
        raise ValueError(f"{what} {', '.join(map(repr, twice))} named more than once; each of "
                         f"{', '.join(allowed)} at most once")
    return names


@dataclass(frozen=True)
class Linearisation:
    """A controller linearised about its set point, as matrices a linear model can consume.

    The feedback is the generalised force F = -(K q + D q_t + Kz z) on the
    coordinates q = (theta, r, link coordinates), with integral states z_t
    = Ez q (+ set-point terms); ``stiffness`` and ``damping`` are the
    controller's additions to the plant's (the law's own change of the
    link's stiffness, e.g. EI restored from EI_eff, included).

    Parameters
    ----------
    stiffness, damping : ndarray (nq, nq)
        Feedback stiffness [N/m, N m/rad, ...] and damping [N s/m, ...].
    integral_force : ndarray (nq, nz)
        Kz, force per unit integral state.
    integral_rate : ndarray (nz, nq)
        Ez, the rates of the integral states per unit coordinate.
    setpoint_force : ndarray (nq, 2)
        Force per unit theta_d and r_d.
    """

    stiffness: np.ndarray
    damping: np.ndarray
    integral_force: np.ndarray
    integral_rate: np.ndarray
    setpoint_force: np.ndarray


class Controller(abc.ABC):
    """A feedback law: measurements in, actuators out, optionally with states of its own.

    Subclasses set :attr:`name`, :attr:`measurements`, :attr:`actuators`
    (and :attr:`states`) and implement :meth:`output` (and :meth:`dynamics`
    when they have states). :meth:`prepare` is called once per run with the
    parameters and grid and returns the object the simulator calls (``self``
    by default).
    """

    #: Label of the controller (the result's ``case``).
    name: str = "custom"
    #: Measurements read by :meth:`output` and :meth:`dynamics`.
    measurements: tuple = MEASUREMENTS
    #: Actuators returned by :meth:`output`.
    actuators: tuple = ACTUATORS
    #: Names of the controller's own states.
    states: tuple = ()

    def prepare(self, params, grid) -> Controller:
        """The controller for one run on ``grid`` with ``params`` (default: itself).

        Parameters
        ----------
        params : Params
            The run's parameters.
        grid : Grid or None
            The run's FD grid (None where no grid is used).

        Returns
        -------
        Controller
            The object the simulator calls for this run: ``self``, or a copy
            holding what the run fixes (gains, set points).
        """
        return self

    def initial_state(self, params) -> np.ndarray:
        """The controller's states at t = 0 (default zeros).

        Parameters
        ----------
        params : Params
            The run's parameters.

        Returns
        -------
        ndarray, shape (len(states),)
            The initial states, in the units of :attr:`states`.
        """
        return np.zeros(len(self.states))

    @abc.abstractmethod
    def output(self, t: float, x: np.ndarray, measured: dict) -> dict:
        """The actuators {name: value} at time t [s], own state x, measurements ``measured``.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray, shape (len(states),)
            The controller's own states.
        measured : dict
            ``{name: value}`` of :attr:`measurements` (units in the module's
            docstring).

        Returns
        -------
        dict
            ``{name: value}`` of :attr:`actuators`: ``tau`` [N m], ``u_m``,
            ``u_L`` [N], ``f_w`` (array, [N]).
        """

    def dynamics(self, t: float, x: np.ndarray, measured: dict) -> np.ndarray:
        """x_t of the controller's own states (default: none).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray, shape (len(states),)
            The controller's own states.
        measured : dict
            ``{name: value}`` of :attr:`measurements`.

        Returns
        -------
        ndarray, shape (len(states),)
            The states' rates, per second.
        """
        return np.zeros(len(self.states))

    def voltage(self, params, grid, theta, w, w_t) -> np.ndarray:
        """Piezo voltage v(x, t) [V] applied, at all grid points (default: none).

        Parameters
        ----------
        params : Params
            The run's parameters.
        grid : Grid
            The run's FD grid.
        theta : ndarray, shape (S,)
            Joint angle [rad] of each sample.
        w, w_t : ndarray, shape (S, N+1)
            Deflections [m] and their rates [m/s] at every grid point,
            the clamp included.

        Returns
        -------
        ndarray, shape (S, N+1)
            The voltage [V] at every grid point of each sample (zeros by
            default).
        """
        return np.zeros_like(np.asarray(w, dtype=float))

    def linearisation(self, params, ops) -> Linearisation | None:
        """The law about its set point on the link operators ``ops`` (None: not offered).

        Parameters
        ----------
        params : Params
            The parameters (gains, plant, set point).
        ops : LinkOperators
            The link's discretisation (FD or modal), from
            :mod:`vfm_analysis.linear.models`.

        Returns
        -------
        Linearisation or None
            The feedback matrices, or None when the controller does not
            offer them (the default).
        """
        return None
