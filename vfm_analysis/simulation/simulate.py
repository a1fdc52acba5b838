"""Time stepping of the finite-difference model under the paper's control cases.

:func:`simulate` is the entry point: ``simulate(controller, params, t_end=...)``
with a case name (``"open"``, ``"pid"``, ``"proposed"``), a
:class:`~vfm_analysis.controllers.base.Controller`, a python-control system or
a function, returning a :class:`~vfm_analysis.simulation.result.SimulationResult`
(the user guide's pages "The three cases" and "Your own controller" show it at
work). The rest of this description is the numerics.

The semi-discrete system M(q) q_tt = F(q, q_t, u) (see :mod:`vfm_analysis.model.fd`)
is integrated by the classical fourth-order Runge-Kutta method with a fixed
step. The accelerations of theta, r and w are solved together at every
stage. The state is (theta, r, w_1..w_N, theta_t, r_t, w_t_1..w_t_N, z1, z2,
z3), z being the integral states of Case 2.

Stability: the fastest discrete mode of the link, omega_max, is bounded by
the 5-point stencil, omega_max <= 4 sqrt(EI/rho) / dx^2 (model.md section
10); RK4 is stable on the imaginary axis for omega dt <= 2 sqrt(2). The step
bound is therefore ``dt_max = 2 sqrt(2) / omega_max`` with omega_max computed
from the grid's own stiffness and mass (largest generalised eigenvalue) and
the stiffer of EI and EI_eff, since Case 3 restores EI.

Controllers of the user's (a :class:`~vfm_analysis.controllers.base.Controller`,
a python-control system, a function) run on the generic path of
:mod:`vfm_analysis.simulation.generic`. Damping: ``plant.eta`` (Kelvin-Voigt,
the force -eta EI_eff Khat w_t, the short-circuit link's, under every law) and
``plant.zeta`` (modal, -C w_t with :func:`damping_matrix`); the result's
``dissipated`` is their work, integrated with the state.

The run's settings are resolved once into a frozen plan
(:func:`vfm_analysis.simulation.steppers.plan`), and one time loop drives every
integrator through the same interface (:class:`~vfm_analysis.simulation.kernel.Stepper`,
the fused laws' from the registry :data:`~vfm_analysis.simulation.steppers.METHODS`,
the generic path's :class:`~vfm_analysis.simulation.generic.GenericStepper`), with one
status table and one funnel monitor.

Cost: one step is O(N). The compiled core (the law's march, ``kernel.MARCHES``) fuses the control law
and the 2 x 2 Schur solve of :func:`fd.accelerations` into one pass over the
nodes per stage, evaluates the performance bounds once per stage time and
takes a sample's inputs from the next step's first stage. It is cached on
disk by numba; ``benchmarks/run.py`` (``vfm bench``) measures it.

Examples
--------
>>> from vfm_analysis import simulate, paper
>>> res = simulate("proposed", paper(), t_end=0.05)
>>> res.status, res.t.size
('completed', 51)
"""

from __future__ import annotations

import sys
import time

import numpy as np
import scipy.linalg

from vfm_analysis.controllers import laws
from vfm_analysis.controllers import paper as paper_laws
from vfm_analysis.controllers.base import Controller
from vfm_analysis.controllers.callable import FunctionController
from vfm_analysis.controllers.layout import KernelConstants
from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, check_initial_errors, paper
from vfm_analysis.simulation import actuation, generic, sensing
from vfm_analysis.simulation.kernel import COMPLETED, NEWTON_FAILED, STATUS_OF
from vfm_analysis.simulation.result import STATUSES, SimulationResult
from vfm_analysis.simulation.stability import MAX_STEPS, check_feasible, default_dt, stable_dt  # noqa: F401 (default_dt re-exported)
from vfm_analysis.simulation.steppers import METHODS, plan

__all__ = ["simulate", "SimulationResult", "stable_dt", "check_feasible", "STATUSES", "MAX_STEPS", "damping_matrix"]



# ------------------------------------------------------------------ driver


def _initial_state(params: Params, grid: fd.Grid, work: bool = False) -> np.ndarray:
    """(theta, r, w, theta_t, r_t, w_t, z1, z2, z3[, dissipated work]) at t = 0."""
    n = grid.intervals
    init = params.initial
    y = np.zeros(2 * n + 7 + int(work))
    y[0] = init.theta
    y[1] = init.r
    y[2 : 2 + n] = init.w_L * fd.static_tip_shape(grid.nodes, grid.length)
    y[2 + n] = init.theta_t
    y[3 + n] = init.r_t
    return y



def _controller_of(controller):
    """The controller object of what ``simulate`` was given."""
    if isinstance(controller, str):
        return paper_laws.law(controller)
    if isinstance(controller, Controller):
        return controller
    # python-control (seconds to import) is loaded only for its systems: an object of it means it is loaded.
    ct = sys.modules.get("control")
    if ct is not None and isinstance(controller, ct.InputOutputSystem):
        from vfm_analysis.controllers.statespace import SystemController

        return SystemController(controller)
    if callable(controller):
        return FunctionController(controller)
    raise ValueError(f"controller must be a case name ({', '.join(paper_laws.PAPER_LAWS)}), a Controller, a "
                     f"control.StateSpace/NonlinearIOSystem or a callable f(t, measurements), "
                     f"got {type(controller).__name__}")


def damping_matrix(grid: fd.Grid, EI: float, zeta: float) -> np.ndarray:
    """C = M Phi diag(2 zeta omega_i) Phi^T M [N s/m]: ratio zeta on every mode of the clamped grid link.

    Phi are the mass-normalised generalised eigenvectors of (EI Khat, M), M = diag(node masses);
    then Phi^T C Phi = diag(2 zeta omega_i).

    Parameters
    ----------
    grid : fd.Grid
        The FD grid.
    EI : float
        The bending stiffness [N m^2] of the modes damped.
    zeta : float
        The damping ratio of every mode [-].

    Returns
    -------
    ndarray (N, N)
        C [N s/m], symmetric.
    """
    M = np.diag(grid.masses)
    omega2, phi = scipy.linalg.eigh(EI * fd.stiffness_matrix(grid), M)
    omega = np.sqrt(np.clip(omega2, 0.0, None))
    Mphi = M @ phi
    return (Mphi * (2.0 * zeta * omega)) @ Mphi.T


def _check_damping_step(params: Params, grid: fd.Grid, EI: float, dt: float) -> None:
    """Refuse a step that RK4 cannot take with the damping's fastest decay.

    A mode omega with damping ratio z has roots omega (-z +/- sqrt(z^2 - 1)): for z <= 1 of
    modulus omega, which the undamped bound already covers; for z > 1 the fast real root
    omega (z + sqrt(z^2 - 1)) must stay within RK4's real-axis interval, |lambda| dt <= 2.78.
    ``EI`` is the elastic stiffness the law leaves (EI under the proposed law, else EI_eff); the
    damping is the short-circuit link's (EI_eff). At the grid's highest clamped-link eigenvalue
    lambda (of Khat and the node masses, per unit rigidity) omega = sqrt(EI lambda), Kelvin-Voigt
    gives z = eta EI_eff lambda / (2 omega) and modal damping z = zeta sqrt(EI_eff / EI).
    """
    pl = params.plant
    if pl.eta == 0.0 and pl.zeta == 0.0:
        return
    n = grid.intervals
    top = scipy.linalg.eigh(fd.stiffness_matrix(grid), np.diag(grid.masses), eigvals_only=True,
                            subset_by_index=[n - 1, n - 1])
    lam = float(top[0])
    omega = float(np.sqrt(EI * lam))
    rate = 0.0
    for z in (pl.eta * pl.EI_eff * lam / (2.0 * omega), pl.zeta * np.sqrt(pl.EI_eff / EI)):
        if z > 1.0:
            rate = max(rate, omega * (z + np.sqrt(z * z - 1.0)))
    if rate * dt > 2.78:
        if not np.isfinite(rate) or 2.78 / rate < 1e-300:  # "allowed: dt <= 0 s" would say nothing
            raise ValueError(f"the damping (plant.eta = {pl.eta:g} s, plant.zeta = {pl.zeta:g}) on intervals = {n} "
                             f"decays faster than any explicit step can follow (its fastest rate overflows); "
                             f"lower plant.eta or plant.zeta")
        raise ValueError(f"dt = {dt:g} s is too long for the damping (plant.eta = {pl.eta:g} s, plant.zeta = "
                         f"{pl.zeta:g}) on intervals = {n}; allowed: dt <= {2.78 / rate:.4g} s")


def _damping(params: Params, grid: fd.Grid, EI: float):
    """The kernel's damping argument: None undamped, else C (N x N) or an empty array (Kelvin-Voigt only)."""
    pl = params.plant
    if pl.eta == 0.0 and pl.zeta == 0.0:
        return None
    if pl.zeta == 0.0:
        return np.zeros((0, 0))
    return damping_matrix(grid, EI, pl.zeta)


def simulate(
    controller,
    params: Params | None = None,
    *,
    intervals: int | None = None,
    dt: float | None = None,
    t_end: float | None = None,
    sample_rate: float | None = None,
    progress: bool | None = None,
    integrator: str | None = None,
) -> SimulationResult:
    """Simulate the nonlinear FD model under one of the paper's laws or a controller of your own.

    Parameters
    ----------
    controller : str, Controller, control.StateSpace, control.NonlinearIOSystem or callable
        ``"open"`` (Case 1, no control), ``"pid"`` (Case 2, PID with gravity
        compensation) or ``"proposed"`` (Case 3, the prescribed-performance
        control): these run in the compiled fused kernel. Or a
        :class:`~vfm_analysis.controllers.base.Controller`; a python-control
        system whose input names are measurements (``theta``, ``theta_t``,
        ``r``, ``r_t``, ``w_L``, ``w_L_t``) and output names actuators
        (``tau``, ``u_m``, ``u_L``); or a function ``f(t, measurements: dict)
        -> dict`` of actuators (also ``w``, ``w_t`` nodal arrays in, ``f_w``
        nodal forces out). Actuators not named are zero; no error signals
        are formed (the set point is the controller's business). These run
        on the generic path: the compiled plant, the controller called per
        RK4 stage from Python (a function: about 30 us per step at N = 10,
        50-75 times the fused kernel; see :mod:`vfm_analysis.controllers.callable`).
    params : Params, optional
        Parameters; the paper's by default. ``plant.eta`` (Kelvin-Voigt) and
        ``plant.zeta`` (modal damping) damp the link.
    intervals : int, optional
        Number N of intervals on the link (default ``params.numerics``, 10).
    dt : float, optional
        Time step [s]. Default: the paper's 2e-4 s where stable, else 80 % of
        the stability bound. A step above the bound is refused (RK4; the
        implicit integrator takes any step and defaults to 2e-4 s). A step
        that does not divide the sampling interval is shortened to the
        largest one that does (``result.dt`` is the step taken).
    t_end : float, optional
        Simulated time [s] (default 4).
    sample_rate : float, optional
        Output sampling rate [Hz] (default 1000), at most 1/dt. The samples
        are at k t_end / n (k = 0..n, the last at t_end) with
        n = round(t_end * sample_rate): the requested rate when it divides
        the run, else the nearest rate that does (``result.sample_rate``;
        ``summary.json`` gives both).
    progress : bool, optional
        Show a progress bar on stderr; default: only for runs expected to
        take more than about two seconds.
    integrator : {"rk4", "implicit", "auto"}, optional
        Default ``params.numerics.integrator`` (``rk4``). ``rk4``: the explicit fourth-order kernel, whose step is
        bounded by :func:`stable_dt` (~dx^2). ``implicit``: the implicit
        midpoint rule of :mod:`vfm_analysis.simulation.implicit`, second
        order, no stability bound, default step the paper's 2e-4 s.
        ``auto``: the cheaper of the two for the requested step and N (see
        :func:`vfm_analysis.simulation.stability.resolve_integrator`).

    Returns
    -------
    SimulationResult
        Never raises for a funnel breach or a divergence: the result's
        ``status`` and ``message`` say what happened and when, and it holds
        the trajectory up to that time; nor for a user's controller that
        raises after its first call (status ``controller_error``, the
        message naming its exception). ``case`` is the case or the
        controller's name; the funnel fields are computed against the
        params' performance bounds for every controller.

    Raises
    ------
    ValueError
        Unknown case, bad grid, a time step above the stability bound, etc.
    """
    law = _controller_of(controller)
    params = paper() if params is None else params
    if not isinstance(params, Params):
        raise ValueError(f"params must be a Params, got {type(params).__name__}")
    if getattr(law, "name", None) == "proposed" and isinstance(law, (paper_laws.PaperLaw, paper_laws.Unfused)):
        check_initial_errors(params)  # Assumption 2: the law is defined inside its funnels only
    run = plan(law, params, intervals=intervals, dt=dt, t_end=t_end, sample_rate=sample_rate, integrator=integrator)
    # The result's parameters say what was run: the resolved grid, step and span, the requested rate.
    params = run.params(params)
    grid = fd.Grid.make(params.plant, run.intervals)
    if not isinstance(law, paper_laws.PaperLaw):
        return _simulate_generic(law, params, grid, run, progress)
    case = law.name
    n = grid.intervals
    dt, method = run.dt, run.method
    # Structural damping is the plant's: defined on the short-circuit link (EI_eff) under every law,
    # as in linear.models.structural_damping.
    EI_link = params.plant.EI_eff
    if method == "rk4":  # the implicit midpoint rule is A-stable: any damping, any step
        _check_damping_step(params, grid, params.plant.EI if case == "proposed" else EI_link, dt)
    damping = _damping(params, grid, EI_link)
    y = _initial_state(params, grid, work=damping is not None)
    w0 = y[2 : 2 + n].copy()
    k = law.constants(params, grid).pack()
    states = np.zeros((run.n_samples, y.size))
    inputs = np.zeros((run.n_samples, 3))
    crossed = np.full(3, np.nan)
    act_settings = actuation.settings(params, dt)
    act = (None if act_settings is None
           else actuation.kernel_arguments(act_settings, n, run.n_samples, _tip_slope(params, case)))

    stepper = METHODS[method](law, grid, run, y, w0, k, damping, act, _noise_source(params, n, dt, y))
    status, message, stop_time, steps_done, next_sample, wall = _drive(stepper, y, states, inputs, crossed, run,
                                                                       params, progress, f"{case} N={n}")
    record = None
    if act is not None:
        record = actuation.ActuatorRecord.build(act_settings, act[3][:next_sample], act[4], act[5])
    return _assemble(law, status, message, stop_time, params, grid, states[:next_sample],
                     inputs[:next_sample], run.every * run.dt, run.dt, crossed, wall, steps_done, method, record)


#: Most steps of one compiled chunk of the time loop.
CHUNK_STEPS = 20000
#: Target wall time [s] of one chunk from the stepper's measured cost per step (a stop signal waits at most this
#: long on the machine the cost was measured on; ``vfm``'s supervisor ends a command that does not answer within
#: one second of CPU).
CHUNK_SECONDS = 0.1


def _drive(stepper, y, states, inputs, crossed, run, params, progress, label):
    """Run ``stepper`` over ``run``: sample 0, then chunks; (status, message, stop time, steps, samples, wall [s]).

    The one time loop of every stepper (:class:`~vfm_analysis.simulation.steppers.Stepper`): the
    codes it returns are named by the one status table (:data:`~vfm_analysis.simulation.kernel.STATUS_OF`);
    ``crossed`` receives the funnel crossings; a funnel breach at t = 0 stops the run before any step.
    """
    dt, t_end, every, n_steps = run.dt, run.t_end, run.every, run.n_steps
    # Sample 0: the initial state and the inputs there.
    u0, breach0 = stepper.evaluate(y)
    states[0] = y
    inputs[0] = u0
    next_sample = 1

    # Chunks keep the compiled loop long while letting a progress bar and Ctrl-C through: at most
    # CHUNK_STEPS steps and about CHUNK_SECONDS of the stepper's measured cost, so that a stop signal is
    # handled (and the partial result saved) well within the supervisor's grace on any grid. The march
    # samples by the global step count, so a chunk need not be a whole number of sampling intervals.
    cost = stepper.cost_per_step
    per_step = cost[0] + cost[1] * run.intervals
    chunk = max(1, min(n_steps, CHUNK_STEPS, int(CHUNK_SECONDS / per_step) if per_step > 0 else CHUNK_STEPS))
    expected_s = n_steps * per_step  # the stepper's cost per step, measured
    bar = _bar(progress, expected_s, t_end, label)

    status, breach, steps_done, stop_time = "completed", 0, 0, None
    code_out = COMPLETED
    start = time.perf_counter()  # the compiled code is loaded by now: wall_s is the time stepping alone
    try:
        if breach0:
            status, breach, stop_time = "funnel_breach", int(breach0), 0.0
        while status == "completed" and steps_done < n_steps:
            todo = min(chunk, n_steps - steps_done)
            code_out, taken, next_sample, breach_i = stepper.march(y, steps_done, todo, every, states, inputs,
                                                                   next_sample, crossed)
            steps_done += taken
            if bar is not None:
                bar.update(taken * dt)
            if code_out != COMPLETED:
                status, breach, stop_time = STATUS_OF[code_out], int(breach_i), steps_done * dt
    except KeyboardInterrupt:
        status, stop_time = "interrupted", steps_done * dt
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start

    # A stop inside the first step is not "at t = 0 s": the step's stages reach up to t = dt.
    when = (f"within the first step (t < dt = {dt:.6g} s)" if status != "completed" and steps_done == 0
            and not breach0 else None)
    message = _message(status, breach, stop_time, t_end, steps_done, params.performance, when)
    if code_out == NEWTON_FAILED:  # the implicit step's iteration failed with the state still finite
        message = (f"diverged: the implicit step's Newton iteration did not converge "
                   f"{when or f'at t = {stop_time:.6g} s'} (the state was still finite); partial result saved; "
                   f"a smaller dt may get through")
    if stepper.error is not None:  # a user's controller that raised (the generic path)
        message = f"{stepper.error}; partial result saved"
    if status == "funnel_breach":
        crossed[breach - 1] = stop_time if np.isnan(crossed[breach - 1]) else crossed[breach - 1]
    return status, message, stop_time, steps_done, next_sample, wall


def _noise_source(params: Params, n: int, dt: float, y: np.ndarray):
    """The run's :class:`~vfm_analysis.simulation.sensing.NoiseSource` (None: exact measurements)."""
    s = sensing.settings(params, n, dt)
    if s is None:
        return None
    source = sensing.NoiseSource(s)
    source.start_positions(y)
    return source


def _tip_slope(params: Params, case: str) -> float:
    """v_x(L) of the law's voltage field beyond its c2 w_xx, per unit w_xxx(L) [V m]: (38) under PID."""
    nominal = params.controller.resolved(params.plant)
    c2 = nominal.h_L / params.plant.b  # the law's c2
    if case == "pid" and params.choices.pid_boundary_voltage == "law38":
        return nominal.c2_tip_ratio * c2
    if case == "proposed":  # its c2 w_xx already gives v_x(L) = c2 w_xxx(L); the ratio adds the rest
        return (nominal.c2_tip_ratio - 1.0) * c2
    return 0.0


def _bar(progress, expected_s, t_end, desc):
    show = progress if progress is not None else expected_s > 2.0
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=round(t_end, 6), unit="s sim", desc=desc, leave=False,
                bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")


def _message(status, breach, stop_time, t_end, steps_done, performance=None, when=None):
    """How a run ended, in one line; ``when`` replaces "at t = ..." (a stop inside the first step).

    The words are the Python API's (a result is returned, not saved; settings are ``performance.*``
    of the Params), with the parameter file's table and keys beside them for the command line.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> print(_message("funnel_breach", 3, 0.03, 4.0, 150, paper().performance))  # doctest: +NORMALIZE_WHITESPACE
    funnel breach: |e3| reached lambda3 at t = 0.03 s (the proposed law (21) is undefined there); the result
    holds the run up to then; to give the error more room widen performance.lambda3_0 (now 0.002 m) or slow
    its decay performance.l3 (now 2 1/s): params.replace(performance={"lambda3_0": ..., "l3": ...}), or
    lambda3_0 and l3 of [performance] in a parameter file
    >>> _message("diverged", 0, 1.5, 4.0, 7500)
    'diverged: the state became non-finite at t = 1.5 s; the result holds the run up to then'
    """
    when = f"at t = {stop_time:.6g} s" if when is None and stop_time is not None else when
    held = "the result holds the run up to then"
    if status == "funnel_breach":
        message = (f"funnel breach: |e{breach}| reached lambda{breach} {when} "
                   f"(the proposed law (21) is undefined there); {held}")
        if performance is not None:  # point to the setting that gives the error more room
            unit = ("rad", "m", "m")[breach - 1]
            bound, rate = f"lambda{breach}_0", f"l{breach}"
            message += (f"; to give the error more room widen performance.{bound} (now "
                        f"{getattr(performance, bound):g} {unit}) or slow its decay performance.{rate} "
                        f"(now {getattr(performance, rate):g} 1/s): params.replace(performance={{\"{bound}\": ..., "
                        f"\"{rate}\": ...}}), or {bound} and {rate} of [performance] in a parameter file")
        return message
    if status == "diverged":
        return f"diverged: the state became non-finite {when}; {held}"
    if status == "interrupted":
        return f"interrupted at t = {stop_time:.6g} s; {held}"
    return f"completed {t_end:g} s in {steps_done} steps"


def _simulate_generic(controller, params, grid, plan_, progress):
    """A controller object on the generic path (:mod:`vfm_analysis.simulation.generic`), RK4 on ``plan_``."""
    dt, every = plan_.dt, plan_.every
    run = controller.prepare(params, grid)
    fastest = run.fastest_rate() if hasattr(run, "fastest_rate") else 0.0
    if fastest * dt > 2.5:  # RK4's stability interval on the real axis is 2.78
        raise ValueError(f"dt = {dt:g} s is too long for the controller's fastest mode ({fastest:.4g} 1/s); "
                         f"allowed: dt <= {2.5 / fastest:.4g} s")
    n = grid.intervals
    _check_damping_step(params, grid, params.plant.EI_eff, dt)
    damping = _damping(params, grid, params.plant.EI_eff)
    y0 = _initial_state(params, grid, work=True)
    k = KernelConstants.from_params(params, grid).pack()
    x0 = run.initial_state(params)
    perf = params.performance.bounds()

    def bounds(t):
        return [laws.performance(t, *b)[0] for b in perf]

    act_settings = actuation.settings(params, dt)
    line = record = None
    if act_settings is not None:
        if act_settings.voltage:
            raise ValueError(f"actuators.v_max and v_delay act on the voltage field of the paper's fused laws; the "
                             f"{run.name} controller gives nodal forces f_w, not a voltage: leave them out (inf, 0)")
        line = actuation.DelayLine(act_settings)
        record = np.zeros((plan_.n_samples, 6))
    stepper = generic.GenericStepper(run, y0, x0, n, k, grid, damping, plan_, params.setpoint.theta_d,
                                     params.setpoint.r_d, bounds, line, record, _noise_source(params, n, dt, y0))
    states = np.zeros((plan_.n_samples, y0.size))
    inputs = np.zeros((plan_.n_samples, 3))
    crossed = np.full(3, np.nan)
    status, message, stop_time, steps, next_sample, wall = _drive(stepper, y0, states, inputs, crossed, plan_,
                                                                  params, progress, f"{run.name} N={n}")
    states, inputs = states[:next_sample], inputs[:next_sample]
    rec = None
    if line is not None:
        rec = actuation.ActuatorRecord.build(act_settings, record[: states.shape[0]], None, line.saturated)
    return _assemble(run, status, message, stop_time, params, grid, states, inputs, every * dt, dt, crossed,
                     wall, steps, actuation=rec)


def _assemble(controller, status, message, stop_time, params, grid, states, inputs, sample_dt, dt,
              crossed, wall, steps, integrator="rk4", actuation=None) -> SimulationResult:
    from vfm_analysis.simulation import observables

    n = grid.intervals
    # Samples at k * t_end / n_samples (steppers.plan makes the run a whole number of sampling
    # intervals); linspace puts the last one at t_end exactly, not a few ulps off.
    span = params.numerics.t_end
    count = max(1, int(round(span / sample_dt)))
    t = np.linspace(0.0, span, count + 1)[: states.shape[0]]
    theta = states[:, 0].copy()
    r = states[:, 1].copy()
    w = np.zeros((t.size, n + 1))
    w[:, 1:] = states[:, 2 : 2 + n]
    w_t = np.zeros((t.size, n + 1))
    w_t[:, 1:] = states[:, 4 + n : 4 + 2 * n]
    theta_t = states[:, 2 + n].copy()
    r_t = states[:, 3 + n].copy()
    lam = np.array([laws.performance(t, *b)[0] for b in params.performance.bounds()])
    e = np.array([theta - params.setpoint.theta_d, r - params.setpoint.r_d, w[:, -1]])
    # Held only if the run completed without crossing; a crossing is a definite "no"; a run that
    # stopped (breach of another funnel, divergence, Ctrl-C) leaves the others undecided (None).
    held = tuple(False if not np.isnan(c) else (True if status == "completed" else None) for c in crossed)
    first = tuple(None if np.isnan(c) else float(c) for c in crossed)
    v = controller.voltage(params, grid, theta, w, w_t)
    dissipated = states[:, 2 * n + 7].copy() if states.shape[1] > 2 * n + 7 else np.zeros(t.size)
    kinetic = fd.kinetic_energy(grid, params.plant, theta, w[:, 1:], theta_t, r_t, w_t[:, 1:])
    energy = observables.total_energy(params, grid, theta, w[:, 1:], theta_t, r_t, w_t[:, 1:], kinetic=kinetic)
    lyap = observables.lyapunov(params, grid, t, theta, r, w[:, 1:], theta_t, r_t, w_t[:, 1:], kinetic=kinetic)
    return SimulationResult(
        case=controller.name, status=status, message=message, stop_time=stop_time, t=t, x=grid.x.copy(),
        theta=theta, theta_t=theta_t, r=r, r_t=r_t, w=w, w_t=w_t,
        tau=inputs[:, 0].copy(), u_m=inputs[:, 1].copy(), u_L=inputs[:, 2].copy(), v=v,
        e=e, lam=lam, energy=energy, lyapunov=lyap, funnel_held=held, first_crossing=first,
        dt=dt, intervals=n, wall_s=wall, steps=steps, params=params, dissipated=dissipated, integrator=integrator,
        actuation=actuation,
    )
