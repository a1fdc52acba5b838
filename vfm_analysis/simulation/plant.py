"""The nonlinear FD model as a python-control system.

:func:`plant_system` wraps the compiled right-hand side of the simulator's
kernel (its plant case: the inputs given, no law, no voltage) as a
``control.NonlinearIOSystem``, so that ``control.interconnect`` and
``control.input_output_response`` close any python-control controller
around the same nonlinear model the simulator integrates.

Examples
--------
>>> import numpy as np, control as ct
>>> sys = plant_system(intervals=4)
>>> sys.input_labels, sys.output_labels[:2], sys.nstates
(['tau', 'u_m', 'u_L'], ['theta', 'theta_t'], 12)
>>> bool(np.isfinite(sys.dynamics(0.0, np.zeros(12), [0.0, 0.0, 0.0])).all())
True
"""

from __future__ import annotations

import control as ct
import numpy as np

from vfm_analysis.controllers import layout
from vfm_analysis.controllers.base import ACTUATORS, MEASUREMENTS
from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, paper
from vfm_analysis.simulation import generic

__all__ = ["plant_initial_state", "plant_states", "plant_system"]


def plant_states(intervals: int) -> list[str]:
    """State names: theta, r, w[1]..w[N], theta_t, r_t, w_t[1]..w_t[N] (SI units, rad).

    Parameters
    ----------
    intervals : int
        N.

    Returns
    -------
    list of str
        The 2N + 4 names.
    """
    n = intervals
    return (["theta", "r"] + [f"w[{j}]" for j in range(1, n + 1)] + ["theta_t", "r_t"]
            + [f"w_t[{j}]" for j in range(1, n + 1)])


def _resolve(params: Params | None, intervals: int | None) -> tuple[Params, int]:
    """The parameters (the paper's by default) and N (``params.numerics.intervals`` by default), checked."""
    params = paper() if params is None else params
    if not isinstance(params, Params):
        raise ValueError(f"params must be a Params, got {type(params).__name__}")
    intervals = params.numerics.intervals if intervals is None else intervals
    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 4:
        raise ValueError(f"intervals must be an integer of at least 4, got {intervals!r}")
    return params, int(intervals)


def plant_initial_state(params: Params | None = None, intervals: int | None = None) -> np.ndarray:
    """The initial state of ``params.initial`` in the order of :func:`plant_states` (as the simulator's).

    Parameters
    ----------
    params : Params, optional
        The parameters (the paper's by default).
    intervals : int, optional
        N; ``params.numerics.intervals`` by default, as in :func:`plant_system`.

    Returns
    -------
    ndarray (2N + 4,)
        theta [rad], r [m], w [m], theta_t [rad/s], r_t [m/s], w_t [m/s] at t = 0.
    """
    params, intervals = _resolve(params, intervals)
    grid = fd.Grid.make(params.plant, intervals)
    n = grid.intervals
    x = np.zeros(2 * n + 4)
    init = params.initial
    x[0], x[1] = init.theta, init.r
    x[2 : 2 + n] = init.w_L * fd.static_tip_shape(grid.nodes, grid.length)
    x[2 + n], x[3 + n] = init.theta_t, init.r_t
    return x


def plant_system(params: Params | None = None, intervals: int | None = None, *,
                 name: str = "plant") -> ct.NonlinearIOSystem:
    """The nonlinear FD model (plant only) as a ``control.NonlinearIOSystem``.

    Parameters
    ----------
    params : Params, optional
        Parameters (the paper's by default); the link has EI_eff (open
        circuit, no voltage) and the damping ``plant.eta``, ``plant.zeta``.
    intervals : int, optional
        N, intervals on the link (default ``params.numerics.intervals``, as
        :func:`~vfm_analysis.simulate` and ``state_space``).
    name : str
        The system's name.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``tau`` [N m], ``u_m`` [N], ``u_L`` [N]; outputs ``theta``,
        ``theta_t``, ``r``, ``r_t``, ``w_L``, ``w_L_t``; states
        :func:`plant_states`. No gravity compensation: gravity acts on the
        plant, the controller must answer it.
    """
    from vfm_analysis.simulation.simulate import _damping

    params, intervals = _resolve(params, intervals)
    from vfm_analysis.simulation.stability import check_grid_size

    check_grid_size(params, intervals, integrator="implicit", what="intervals")  # before any array is allocated
    grid = fd.Grid.make(params.plant, intervals)
    n = grid.intervals
    k = layout.KernelConstants.from_params(params, grid).pack()
    damping = _damping(params, grid, params.plant.EI_eff)
    size = 2 * n + 7 + (damping is not None)
    y = np.zeros(size)
    dy = np.zeros(size)
    forcing = np.zeros(n)
    nx = 2 * n + 4

    def update(t, x, u, p):
        """The state's rates x_t for the actuators ``u`` = (tau [N m], u_m [N], u_L [N]) at time ``t`` [s]."""
        y[:nx] = x
        k[layout.K_U_TAU], k[layout.K_U_M], k[layout.K_U_L] = u[0], u[1], u[2]
        generic.plant_derivative(y, dy, n, k, grid.nodes, grid.weights, grid.masses, forcing, damping)
        return dy[:nx].copy()

    def output(t, x, u, p):
        """The measurements (theta [rad], theta_t [rad/s], r [m], r_t [m/s], w_L [m], w_L_t [m/s]) of the state."""
        return np.array([x[0], x[2 + n], x[1], x[3 + n], x[1 + n], x[3 + 2 * n]])

    return ct.nlsys(update, output, inputs=list(ACTUATORS), outputs=list(MEASUREMENTS),
                    states=plant_states(n), name=name)
