"""A python-control system as a controller: inputs named by measurements, outputs by actuators.

A ``control.StateSpace`` runs through its matrices, x_t = A x + B y,
u = C x + D y; a ``control.TransferFunction`` is converted to one first
(``control.ss``, which keeps its signal names; its states are then
``x[0]``, ``x[1]``, ...); a ``control.NonlinearIOSystem`` runs through its own
``dynamics`` and ``output``. Its states are integrated by the simulator with
the plant's RK4 stages (they are part of the state vector).

The set point reaches the system through inputs named ``theta_d`` [rad] and
``r_d`` [m] (:data:`~vfm_analysis.controllers.base.SETPOINTS`): the simulator
holds them at the run's ``params.setpoint``, as the closed-loop models of
:func:`vfm_analysis.linear.models.state_space` take them, and in a
``control.interconnect`` with :func:`vfm_analysis.simulation.plant.plant_system`
they are the loop's external inputs.

Examples
--------
>>> import control as ct
>>> pd = ct.ss([], [], [], [[-20.0, -5.0]], inputs=["theta", "theta_t"], outputs=["tau"], name="pd")
>>> c = SystemController(pd)
>>> c.name, c.measurements, c.actuators
('pd', ('theta', 'theta_t'), ('tau',))
>>> c.output(0.0, np.zeros(0), {"theta": 0.1, "theta_t": 0.0})
{'tau': -2.0}

With its set point as an input, tau = 20 (theta_d - theta) - 5 theta_t:

>>> from vfm_analysis import paper
>>> pd = ct.ss([], [], [], [[20.0, -20.0, -5.0]], inputs=["theta_d", "theta", "theta_t"], outputs=["tau"])
>>> run = SystemController(pd).prepare(paper().replace(setpoint={"theta_d": 0.3}), None)
>>> run.output(0.0, np.zeros(0), {"theta": 0.1, "theta_t": 0.0})
{'tau': 4.0}
"""

from __future__ import annotations

import copy

import control as ct
import numpy as np

from vfm_analysis.controllers.base import (
    ACTUATORS,
    MEASUREMENTS,
    SETPOINTS,
    Controller,
    check_signals,
)

__all__ = ["SystemController"]


class SystemController(Controller):
    """Wrap a ``control.StateSpace`` or ``control.NonlinearIOSystem`` with named signals.

    Parameters
    ----------
    system : control.StateSpace, control.TransferFunction or control.NonlinearIOSystem
        Continuous-time; a TransferFunction must be proper (it is
        realised with ``control.ss``, keeping its name and signal names).
        Inputs named from :data:`~vfm_analysis.controllers.base.MEASUREMENTS`
        (scalars) and the set points ``theta_d`` [rad], ``r_d`` [m] (held at
        the run's ``params.setpoint``), outputs from ``tau``, ``u_m``, ``u_L``.
    x0 : array_like, optional
        Initial state (default zeros).
    """

    def __init__(self, system, x0=None):
        if not isinstance(system, ct.InputOutputSystem):
            raise ValueError(f"system must be a control.StateSpace, TransferFunction or NonlinearIOSystem, got "
                             f"{type(system).__name__}")
        if isinstance(system, ct.TransferFunction):
            if system.isdtime(strict=True):
                raise ValueError("system must be continuous-time (dt = 0)")
            try:
                system = ct.ss(system, name=system.name)
            except ValueError as exc:  # an improper transfer function has no state-space realisation
                raise ValueError(f"transfer function {system.name!r} cannot run as a controller: {exc}") from None
        elif not isinstance(system, (ct.StateSpace, ct.NonlinearIOSystem)):
            raise ValueError(f"system must be a control.StateSpace, TransferFunction or NonlinearIOSystem, got "
                             f"{type(system).__name__}")
        self.system = system
        self.name = system.name
        for what, labels, count in (("input", system.input_labels, system.ninputs),
                                    ("output", system.output_labels, system.noutputs)):
            if len(labels) != count:  # python-control keeps one label of a name given twice
                raise ValueError(f"system {system.name!r} has {count} {what}s but {len(labels)} distinct {what} "
                                 f"names ({', '.join(labels)}): name each {what} once")
        self.measurements = check_signals("controller input", system.input_labels, MEASUREMENTS + SETPOINTS)
        self.actuators = check_signals("controller output", system.output_labels, ACTUATORS)
        self.states = tuple(system.state_labels)
        n = len(self.states)
        self._x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
        if self._x0.size != n:
            raise ValueError(f"x0 must have {n} entries (the system's states), got {self._x0.size}")
        self._setpoint = {}
        self._linear = isinstance(system, ct.StateSpace)
        if self._linear:
            self._A, self._B, self._C, self._D = (np.atleast_2d(np.asarray(m, dtype=float))
                                                  for m in (system.A, system.B, system.C, system.D))
            if system.isdtime(strict=True):
                raise ValueError("system must be continuous-time (dt = 0)")

    def prepare(self, params, grid):
        """This controller for one run: its inputs ``theta_d``, ``r_d`` held at ``params.setpoint``.

        Parameters
        ----------
        params : Params
            The run's parameters (``params.setpoint`` read).
        grid : Grid or None
            The run's grid (not used).

        Returns
        -------
        SystemController
            ``self`` when the system takes no set point, else a copy holding
            ``theta_d`` [rad] and ``r_d`` [m].
        """
        wanted = [name for name in self.measurements if name in SETPOINTS]
        if not wanted:
            return self
        run = copy.copy(self)
        run._setpoint = {name: float(getattr(params.setpoint, name)) for name in wanted}
        return run

    def initial_state(self, params):
        """A copy of the system's initial state ``x0`` (zeros by default).

        Parameters
        ----------
        params : Params
            The run's parameters (not used).

        Returns
        -------
        ndarray, shape (len(states),)
            ``x0``, in the system's state units.
        """
        return self._x0.copy()

    def fastest_rate(self) -> float:
        """max |eigenvalue of A| [1/s] of a StateSpace (0 without states): bounds the time step.

        Returns
        -------
        float
            The largest modulus of A's eigenvalues [1/s]; 0 for a
            NonlinearIOSystem or a system without states.
        """
        if not self._linear or self._A.size == 0:
            return 0.0
        return float(np.max(np.abs(np.linalg.eigvals(self._A))))

    def _input(self, measured):
        setpoint = self._setpoint
        return np.array([setpoint[name] if name in setpoint else measured[name] for name in self.measurements],
                        dtype=float)

    def output(self, t, x, measured):
        """The system's outputs u = C x + D y as actuators (``tau`` [N m], ``u_m``, ``u_L`` [N]) at time ``t`` [s].

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            The system's states.
        measured : dict
            ``{name: value}`` of the measurements the system takes as inputs
            (its set-point inputs come from :meth:`prepare`).

        Returns
        -------
        dict
            ``{name: value}`` of the system's outputs.

        Raises
        ------
        ValueError
            When a NonlinearIOSystem's ``output`` returns anything but as many
            real numbers as it has outputs.
        """
        y = self._input(measured)
        if self._linear:
            u = self._D @ y
            if self._A.size:
                u = u + self._C @ x
        else:
            u = _real(self.system.output(t, x, y), f"system {self.name!r}: output()")
            if u.size != len(self.actuators):
                raise ValueError(f"system {self.name!r}: output() returned {u.size} values for the "
                                 f"{len(self.actuators)} outputs {', '.join(self.actuators)}")
        return dict(zip(self.actuators, u.tolist()))

    def dynamics(self, t, x, measured):
        """The rates x_t = A x + B y of the system's own states (the system's ``dynamics`` if nonlinear).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            The system's states.
        measured : dict
            ``{name: value}`` of the measurements the system takes as inputs.

        Returns
        -------
        ndarray
            The states' rates, per second (empty without states).

        Raises
        ------
        ValueError
            When a NonlinearIOSystem's ``dynamics`` returns anything but real
            numbers.
        """
        if not self.states:
            return np.zeros(0)
        y = self._input(measured)
        if self._linear:
            return self._A @ x + self._B @ y
        return _real(self.system.dynamics(t, x, y), f"system {self.name!r}: dynamics()")


def _real(value, what: str) -> np.ndarray:
    """``value`` as a flat float array; a ValueError naming ``what`` for None, strings or objects."""
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{what} must return real numbers, got {type(value).__name__} {value!r:.40}")
    return a.astype(float).reshape(-1)


