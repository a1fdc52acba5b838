"""The simulator's time steppers: a frozen plan, one interface, a registry of methods.

A run's settings are resolved once, by :func:`plan`, into a frozen
:class:`RunPlan` (the integrator that runs, the grid, the step, the span and
the sampling); :func:`vfm_analysis.simulate` then builds the stepper of the
plan's method from :data:`METHODS`, as ``scipy.integrate.solve_ivp`` picks
its solver class from ``scipy.integrate._ivp.ivp.METHODS``, and drives it
through one interface (:class:`~vfm_analysis.simulation.kernel.Stepper`): ``evaluate`` the law at the initial
state, then ``march`` in chunks. Every stepper reports how a chunk ended with
the codes of one status table (:data:`~vfm_analysis.simulation.kernel.STATUS_OF`)
and watches the funnels with one monitor
(:func:`~vfm_analysis.simulation.kernel.monitor_funnels`).

The methods: ``rk4`` (:class:`RK4Stepper`, the compiled fused kernel
the law's fused march of :data:`~vfm_analysis.simulation.kernel.MARCHES`) and ``implicit``
(:class:`~vfm_analysis.simulation.implicit.ImplicitStepper`, the implicit
midpoint rule). Controllers of the user's run on the generic path
(:mod:`vfm_analysis.simulation.generic`), which shares the plan, the status
table and the monitor.

Examples
--------
>>> from vfm_analysis import paper
>>> from vfm_analysis.controllers.paper import law
>>> p = plan(law("proposed"), paper(), t_end=0.05)
>>> p.method, p.intervals, p.dt, p.every, p.n_steps, p.n_samples
('rk4', 10, 0.0002, 5, 250, 51)
>>> sorted(METHODS)
['implicit', 'rk4']
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfm_analysis.controllers import paper as paper_laws
from vfm_analysis.model.params import PAPER_DT, Numerics, Params
from vfm_analysis.simulation.kernel import MARCHES, Stepper
from vfm_analysis.simulation.stability import (
    RK4_COST_PER_STEP,
    check_feasible,
    default_dt,
    resolve_integrator,
    stable_dt,
)

__all__ = ["METHODS", "RK4Stepper", "RunPlan", "plan"]


@dataclass(frozen=True)
class RunPlan:
    """The settings of one run, resolved once.

    Parameters
    ----------
    method : str
        ``rk4`` or ``implicit``: the integrator that runs (``auto`` resolved).
    intervals : int
        N.
    dt : float
        The step taken [s] (it divides the sampling interval).
    t_end : float
        Simulated time [s].
    every : int
        Steps per sample.
    n_steps : int
        Steps of the whole run.
    sample_rate : float
        The requested output rate [Hz] (the result's parameters record it).
    """

    method: str
    intervals: int
    dt: float
    t_end: float
    every: int
    n_steps: int
    sample_rate: float

    @property
    def n_samples(self) -> int:
        """Samples of the whole run, t = 0 included."""
        return self.n_steps // self.every + 1

    def params(self, params: Params) -> Params:
        """``params`` with the numerics that run: the grid, step, span, integrator and the requested rate.

        Parameters
        ----------
        params : Params
            The run's parameters as given.

        Returns
        -------
        Params
            The same with ``[numerics]`` replaced by the plan's.
        """
        return params.replace(numerics={"intervals": self.intervals, "dt": self.dt, "t_end": self.t_end,
                                        "sample_rate": self.sample_rate, "integrator": self.method})


def _method(law, params: Params, intervals, dt, t_end, integrator) -> str:
    """The integrator that runs ``law``: ``integrator`` (or ``params.numerics.integrator``) with ``auto`` resolved."""
    integrator = params.numerics.integrator if integrator is None else integrator
    if integrator == "auto" and (not isinstance(law, paper_laws.PaperLaw) or params.actuators.active):
        method = "rk4"  # the implicit integrator runs the fused laws with ideal actuators only (see below)
    elif integrator == "auto":
        method = resolve_integrator(params, intervals if intervals is not None else params.numerics.intervals,
                                    dt if dt is not None else params.numerics.dt, integrator, t_end=t_end)
    else:
        method = integrator
    if method not in METHODS:
        raise ValueError(f"integrator must be one of rk4, implicit, auto, got {integrator!r}")
    if method == "implicit" and not isinstance(law, paper_laws.PaperLaw):
        raise ValueError(f"integrator = 'implicit' runs the paper's laws only; {getattr(law, 'name', 'this')} "
                         f"controller runs with integrator = 'rk4' (or 'auto', which picks it)")
    if method == "implicit" and params.actuators.active:
        raise ValueError("integrator = 'implicit' does not model actuator limits or delays ([actuators]); use "
                         "integrator = 'rk4' (or 'auto', which picks it)")
    if method == "implicit" and params.plant.zeta:
        raise ValueError("integrator = 'implicit' does not model modal damping (plant.zeta, a dense N x N damping "
                         "matrix, which would make its O(N) step O(N^2)); use integrator = 'rk4' (or 'auto'), or "
                         "Kelvin-Voigt damping (plant.eta), which both integrators model")
    return method


def plan(law, params: Params, *, intervals=None, dt=None, t_end=None, sample_rate=None, integrator=None) -> RunPlan:
    """The frozen plan of a run of ``law``: what :func:`vfm_analysis.simulate` resolves from its arguments.

    Parameters
    ----------
    law : Controller
        The controller (a paper law runs fused; any other on the generic path, with RK4).
    params : Params
        Parameters; ``params.numerics`` gives what an argument left None.
    intervals, dt, t_end, sample_rate, integrator
        As :func:`vfm_analysis.simulate`.

    Returns
    -------
    RunPlan
        The method, grid, step (shortened to divide the sampling interval), span and sampling.

    Raises
    ------
    ValueError
        One line naming a bad or infeasible setting and what is allowed.
    """
    method = _method(law, params, intervals, dt, t_end, integrator)
    num = params.numerics
    intervals = num.intervals if intervals is None else intervals
    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 4:
        raise ValueError(f"intervals must be an integer of at least 4, got {intervals!r}")
    intervals = int(intervals)
    if isinstance(t_end, (bool, np.bool_)) or (t_end is not None and not isinstance(t_end, (int, float, np.number))):
        raise ValueError(f"t_end must be a number of seconds, got {t_end!r}")
    t_end = num.t_end if t_end is None else float(t_end)
    if not np.isfinite(t_end) or t_end <= 0:
        raise ValueError(f"t_end must be positive, got {t_end!r}")
    dt = num.dt if dt is None else float(dt)
    if dt is not None and (not np.isfinite(dt) or dt <= 0):
        raise ValueError(f"dt must be positive, got {dt!r}")
    requested_rate = num.sample_rate if sample_rate is None else float(sample_rate)
    sample_rate = requested_rate
    if not np.isfinite(sample_rate) or sample_rate <= 0:
        raise ValueError(f"sample_rate must be positive, got {sample_rate!r}")
    # Each value is fine on its own; refuse a run that could never finish or fit in memory.
    # (A run shorter than one sampling interval is allowed here: it returns the t = 0 sample, e.g. a warm-up.)
    check_feasible(params, numerics=Numerics(intervals, dt, t_end, sample_rate), require_samples=False,
                   integrator=method)
    bound = stable_dt(params, intervals)
    implicit = method == "implicit"
    if dt is None:
        dt = PAPER_DT if implicit else default_dt(params, intervals)  # the implicit step has no bound
    elif dt > bound and not implicit:
        raise ValueError(f"dt = {dt:g} s is above the stability bound {bound:.4g} s for intervals = {intervals}")
    if sample_rate > 1.0 / dt * (1 + 1e-9):
        raise ValueError(f"sample_rate = {sample_rate:g} Hz is above 1/dt = {1.0 / dt:g} Hz")
    if t_end < dt * (1 - 1e-9):
        raise ValueError(f"t_end = {t_end:g} s is shorter than one time step (dt = {dt:g} s); "
                         f"ask for at least dt")
    # Exact sampling: the run is cut into a whole number of sampling intervals (the requested rate
    # when it divides t_end, else the nearest rate that does, n_samples / t_end), each a whole number
    # `every` of steps, so that the last sample is at t_end and every sample is at k * t_end / n_samples.
    n_samples = int(round(t_end * sample_rate))
    if n_samples < 1:
        # A run shorter than one sampling interval (a warm-up): only the t = 0 sample.
        n_steps = max(1, int(np.ceil(t_end / dt * (1 - 1e-12))))
        return RunPlan(method, intervals, t_end / n_steps, t_end, n_steps + 1, n_steps, requested_rate)
    interval = t_end / n_samples
    # The largest step not above the given (or automatic) one that divides the sampling interval;
    # a step within 1e-9 relative of dividing it is kept as given (2e-4 s at 1000 Hz).
    every = max(1, int(np.ceil(interval / dt * (1 - 1e-9))))
    if abs(every * dt - interval) > 1e-9 * interval:
        dt = interval / every
    return RunPlan(method, intervals, dt, t_end, every, every * n_samples, requested_rate)


class RK4Stepper(Stepper):
    """RK4 in the compiled fused kernel: the law's march of :data:`~vfm_analysis.simulation.kernel.MARCHES`.

    Parameters
    ----------
    law : object
        The fused law (its ``kernel_code`` picks its march in :data:`~vfm_analysis.simulation.kernel.MARCHES`).
    grid : Grid
        The FD grid of the run.
    plan_ : RunPlan
        The run's plan (its step ``dt`` [s]).
    y : ndarray
        The initial state (advanced in place by :meth:`march`; not kept).
    w0 : ndarray
        The initial deflection [m] at the nodes.
    k : ndarray
        The law's packed constants.
    damping : object
        The kernel's damping argument.
    act : object or None
        The kernel's actuator argument (None: ideal actuators).
    sensors : NoiseSource or None
        The run's sensor noise (:mod:`vfm_analysis.simulation.sensing`; None: the law sees the exact state).
    """

    cost_per_step = RK4_COST_PER_STEP

    def __init__(self, law, grid, plan_, y, w0, k, damping, act, sensors=None):
        self.code = law.kernel_code
        self.march_of_law = MARCHES[law.kernel_code]  # the law's fused march (kernel.MARCHES)
        self.grid = grid
        self.dt = plan_.dt
        self.w0 = w0
        self.k = k
        self.damping = damping
        self.act = act
        self.sensors = sensors
        self.no_output, self.no_inputs = np.zeros(0), np.zeros(3)  # written only when evaluating

    def evaluate(self, y):
        """The law's inputs at t = 0 and ``y``, and its breach index (an actuation record's row 0).

        Parameters
        ----------
        y : ndarray
            A state of the run's layout.

        Returns
        -------
        (ndarray (3,), int)
            tau [N m], u_m [N], u_L [N], and the breach index (0 inside the funnels).
        """
        g = self.grid
        u0 = np.zeros(3)
        # The compiled core is called directly (not through the njit wrappers of kernel.py): each wrapper
        # would compile its own copy of it.
        _, _, _, breach = self.march_of_law(y, 0, self.dt, 0, 1, g.intervals, self.w0, self.k, g.nodes, g.weights,
                                 g.masses, np.zeros((1, y.size)), np.zeros((1, 3)), 0, np.full(3, np.nan), True,
                                 np.zeros(y.size), u0, None, self.damping, self.act,
                                 None if self.sensors is None else self.sensors.kernel_argument(0, 0))
        return u0, int(breach)

    def march(self, y, step0, n_steps, every, states, inputs, sample_index, crossed):
        """Up to ``n_steps`` RK4 steps in place (see :meth:`Stepper.march`).

        Parameters
        ----------
        y : ndarray
            The state, advanced in place.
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
            (status code of :data:`~vfm_analysis.simulation.kernel.STATUS_OF`, steps taken, next sample row,
            breach index).
        """
        g = self.grid
        if self.sensors is None:
            return self.march_of_law(y, step0, self.dt, n_steps, every, g.intervals, self.w0, self.k, g.nodes,
                          g.weights, g.masses, states, inputs, sample_index, crossed, False, self.no_output,
                          self.no_inputs, None, self.damping, self.act)
        # With sensor noise: marches whose noise tables stay small (the run does not depend on the split).
        done, most = 0, self.sensors.max_steps()
        while True:
            todo = min(most, n_steps - done)
            status, taken, sample_index, breach = self.march_of_law(
                y, step0 + done, self.dt, todo, every, g.intervals, self.w0, self.k, g.nodes, g.weights,
                g.masses, states, inputs, sample_index, crossed, False, self.no_output, self.no_inputs, None,
                self.damping, self.act, self.sensors.kernel_argument(step0 + done, todo))
            done += taken
            if status != 0 or done >= n_steps:
                return status, done, sample_index, breach


def _implicit(law, grid, plan_, y, w0, k, damping, act, sensors=None):
    """The implicit midpoint stepper of a run (imported on first use: its module compiles its own loop)."""
    from vfm_analysis.simulation.implicit import ImplicitStepper

    return ImplicitStepper(law.kernel_code, grid, plan_.dt, w0, k, y, sensors)


#: The steppers of the fused laws by method name:
#: ``METHODS[name](law, grid, plan, y, w0, k, damping, act, sensors)``.
METHODS = {"rk4": RK4Stepper, "implicit": _implicit}
