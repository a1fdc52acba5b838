"""A plain Python function as a controller: ``f(t, measurements) -> actuators``.

It runs on the simulator's generic path: the compiled plant right-hand side
with the inputs given per RK4 stage, and the function called once per stage
from Python. Measured (CPU time, a one-line function, default dt): about
30 us per step at N = 10, 50-75 times the fused kernel of the paper's laws
(0.4-0.55 us), and about 50 us at N = 100, 15-25 times the kernel (2-3 us).
A 4 s run at N = 10 takes about 0.6 s instead of 10 ms.

Examples
--------
>>> c = FunctionController(lambda t, m: {"tau": -5.0 * m["theta_t"]}, name="damper")
>>> c.output(0.0, None, {"theta_t": 2.0})
{'tau': -10.0}
"""

from __future__ import annotations

from vfm_analysis.controllers.base import (
    ACTUATORS,
    EXTRA_ACTUATORS,
    EXTRA_MEASUREMENTS,
    MEASUREMENTS,
    Controller,
)

__all__ = ["FunctionController"]


class FunctionController(Controller):
    """Wrap ``f(t, measurements: dict) -> dict`` of actuators (names not returned are zero).

    Parameters
    ----------
    function : callable
        Called with the time [s] and a dict of every measurement (see
        :mod:`vfm_analysis.controllers.base`); returns a dict of actuators.
    name : str, optional
        Label of the result (default the function's ``__name__``, or ``custom``).
    """

    measurements = MEASUREMENTS + EXTRA_MEASUREMENTS
    actuators = ACTUATORS + EXTRA_ACTUATORS

    def __init__(self, function, name: str | None = None):
        if not callable(function):
            raise ValueError(f"function must be callable, got {type(function).__name__}")
        self.function = function
        given = getattr(function, "__name__", "") if name is None else name
        self.name = "custom" if not given or given == "<lambda>" else str(given)

    def output(self, t, x, measured):
        """The function's actuators at time ``t`` [s], as it returned them.

        The simulator checks them (a dict of known actuators, real numbers, ``f_w`` of N values) and stops
        the run with a message naming what is wrong.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            The controller's states (none: this controller has no states).
        measured : dict
            The measurements (see :mod:`vfm_analysis.controllers.base`).

        Returns
        -------
        dict
            The function's actuators.
        """
        return self.function(t, measured)
