"""Time stepping of the finite-difference model under the paper's control cases.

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

Cost: one step is O(N). The compiled core (``_march``) fuses the control law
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

import time

import numpy as np

from vfm_analysis.controllers import laws
from vfm_analysis.model import fd
from vfm_analysis.model.params import PAPER_DT, Numerics, Params, paper
from vfm_analysis.simulation.kernel import _march
from vfm_analysis.simulation.result import STATUSES, SimulationResult
from vfm_analysis.simulation.stability import (
    MAX_STEPS, RK4_COST_PER_STEP, check_feasible, default_dt, resolve_integrator, stable_dt,
)

__all__ = ["simulate", "SimulationResult", "stable_dt", "check_feasible", "STATUSES", "MAX_STEPS"]

_STATUS_CODES = {0: "completed", 1: "funnel_breach", 2: "diverged"}


# ------------------------------------------------------------------ driver


def _initial_state(params: Params, grid: fd.Grid) -> np.ndarray:
    n = grid.intervals
    init = params.initial
    y = np.zeros(2 * n + 7)
    y[0] = init.theta
    y[1] = init.r
    y[2 : 2 + n] = init.w_L * fd.static_tip_shape(grid.nodes, grid.length)
    y[2 + n] = init.theta_t
    y[3 + n] = init.r_t
    return y



def _resolve_numerics(params: Params, intervals, dt, t_end, sample_rate, integrator="rk4"):
    num = params.numerics
    intervals = num.intervals if intervals is None else intervals
    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 4:
        raise ValueError(f"intervals must be an integer of at least 4, got {intervals!r}")
    intervals = int(intervals)
    t_end = num.t_end if t_end is None else float(t_end)
    if not np.isfinite(t_end) or t_end <= 0:
        raise ValueError(f"t_end must be positive, got {t_end!r}")
    dt = num.dt if dt is None else float(dt)
    if dt is not None and (not np.isfinite(dt) or dt <= 0):
        raise ValueError(f"dt must be positive, got {dt!r}")
    sample_rate = num.sample_rate if sample_rate is None else float(sample_rate)
    if not np.isfinite(sample_rate) or sample_rate <= 0:
        raise ValueError(f"sample_rate must be positive, got {sample_rate!r}")
    # Each value is fine on its own; refuse a run that could never finish or fit in memory.
    # (A run shorter than one sampling interval is allowed here: it returns the t = 0 sample, e.g. a warm-up.)
    check_feasible(params, numerics=Numerics(intervals, dt, t_end, sample_rate), require_samples=False,
                   integrator=integrator)
    bound = stable_dt(params, intervals)
    implicit = resolve_integrator(params, intervals, dt, integrator, t_end=t_end) == "implicit"
    if dt is None:
        dt = PAPER_DT if implicit else default_dt(params, intervals)  # the implicit step has no bound
    elif dt > bound and not implicit:
        raise ValueError(f"dt = {dt:g} s is above the stability bound {bound:.4g} s for intervals = {intervals}")
    if sample_rate > 1.0 / dt * (1 + 1e-9):
        raise ValueError(f"sample_rate = {sample_rate:g} Hz is above 1/dt = {1.0 / dt:g} Hz")
    every = max(1, int(round(1.0 / (sample_rate * dt))))
    n_steps = int(round(t_end / dt))
    if abs(n_steps * dt - t_end) > 1e-9 * max(1.0, t_end):
        # A step that does not divide t_end is shortened so that the run ends at t_end.
        n_steps = int(np.ceil(t_end / dt))
        dt = t_end / n_steps
    return intervals, dt, t_end, every, n_steps


def simulate(
    case: str,
    params: Params | None = None,
    *,
    intervals: int | None = None,
    dt: float | None = None,
    t_end: float | None = None,
    sample_rate: float | None = None,
    progress: bool | None = None,
    integrator: str = "rk4",
) -> SimulationResult:
    """Simulate the nonlinear FD model under one of the paper's cases.

    Parameters
    ----------
    case : {"open", "pid", "proposed"}
        Case 1 (no control), Case 2 (PID with gravity compensation) or
        Case 3 (the proposed prescribed-performance control).
    params : Params, optional
        Parameters; the paper's by default.
    intervals : int, optional
        Number N of intervals on the link (default ``params.numerics``, 10).
    dt : float, optional
        Time step [s]. Default: the paper's 2e-4 s where stable, else 80 % of
        the stability bound. A step above the bound is refused (RK4; the
        implicit integrator takes any step and defaults to 2e-4 s).
    t_end : float, optional
        Simulated time [s] (default 4).
    sample_rate : float, optional
        Output sampling rate [Hz] (default 1000), at most 1/dt.
    progress : bool, optional
        Show a progress bar on stderr; default: only for runs expected to
        take more than about two seconds.
    integrator : {"rk4", "implicit", "auto"}
        ``rk4`` (default): the explicit fourth-order kernel, whose step is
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
        the trajectory up to that time.

    Raises
    ------
    ValueError
        Unknown case, bad grid, a time step above the stability bound, etc.
    """
    if case not in laws.CASES:
        raise ValueError(f"unknown case {case!r}; allowed: {', '.join(laws.CASES)}")
    params = paper() if params is None else params
    if not isinstance(params, Params):
        raise ValueError(f"params must be a Params, got {type(params).__name__}")
    method = resolve_integrator(params, intervals if intervals is not None else params.numerics.intervals,
                                dt if dt is not None else params.numerics.dt, integrator,
                                t_end=t_end) if integrator == "auto" else integrator
    if method not in ("rk4", "implicit"):
        raise ValueError(f"integrator must be one of rk4, implicit, auto, got {integrator!r}")
    intervals, dt, t_end, every, n_steps = _resolve_numerics(params, intervals, dt, t_end, sample_rate, method)
    # The result's parameters say what was run: the resolved grid, step and span, the requested rate.
    requested_rate = params.numerics.sample_rate if sample_rate is None else float(sample_rate)
    params = params.replace(numerics={"intervals": intervals, "dt": dt, "t_end": t_end,
                                      "sample_rate": requested_rate})
    grid = fd.Grid.make(params.plant, intervals)
    n = grid.intervals
    y = _initial_state(params, grid)
    w0 = y[2 : 2 + n].copy()
    k = laws.pack_constants(params, grid)
    n_samples = n_steps // every + 1
    states = np.zeros((n_samples, y.size))
    inputs = np.zeros((n_samples, 3))
    crossed = np.full(3, np.nan)
    code = laws.CASES[case]

    # Sample 0: the initial state and the inputs there.
    # The compiled core is called directly (not through the njit wrappers _derivative and
    # _integrate): each wrapper would compile its own copy of it.
    u0 = np.zeros(3)
    if method == "implicit":
        from vfm_analysis.simulation.implicit import COST_PER_STEP, ImplicitStepper

        stepper = ImplicitStepper(code, grid, dt, w0, k, y)
        u0, breach0 = stepper.evaluate(y, 0.0)
        cost = COST_PER_STEP
    else:
        _, _, _, breach0 = _march(code, y, 0, dt, 0, every, n, w0, k, grid.nodes, grid.weights, grid.masses,
                                  states, inputs, 0, crossed, True, np.zeros(y.size), u0)
        cost = RK4_COST_PER_STEP
    states[0] = y
    inputs[0] = u0
    next_sample = 1

    # Chunks keep the compiled loop long while letting a progress bar and Ctrl-C through.
    chunk = max(every, min(n_steps, (20000 // every) * every))
    expected_s = n_steps * (cost[0] + cost[1] * n)  # the integrator's cost per step, measured (benchmarks/)
    show = progress if progress is not None else expected_s > 2.0
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=round(t_end, 6), unit="s sim", desc=f"{case} N={n}", leave=False,
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")

    status, breach, steps_done, stop_time = "completed", 0, 0, None
    no_output, no_inputs = np.zeros(0), np.zeros(3)  # written only when evaluating
    start = time.perf_counter()  # the compiled code is loaded by now: wall_s is the time stepping alone
    try:
        if breach0:
            status, breach, stop_time = "funnel_breach", int(breach0), 0.0
        while status == "completed" and steps_done < n_steps:
            todo = min(chunk, n_steps - steps_done)
            if method == "implicit":
                code_out, taken, next_sample, breach_i = stepper.march(y, steps_done, todo, every, states, inputs,
                                                                       next_sample, crossed)
            else:
                code_out, taken, next_sample, breach_i = _march(
                    code, y, steps_done, dt, todo, every, n, w0, k, grid.nodes, grid.weights, grid.masses,
                    states, inputs, next_sample, crossed, False, no_output, no_inputs,
                )
            steps_done += taken
            if bar is not None:
                bar.update(taken * dt)
            if code_out != 0:
                status, breach, stop_time = _STATUS_CODES[code_out], int(breach_i), steps_done * dt
    except KeyboardInterrupt:
        status, stop_time = "interrupted", steps_done * dt
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start

    if status == "funnel_breach":
        message = (f"funnel breach: |e{breach}| reached lambda{breach} at t = {stop_time:.6g} s "
                   f"(the proposed law (21) is undefined there); partial result saved")
        crossed[breach - 1] = stop_time if np.isnan(crossed[breach - 1]) else crossed[breach - 1]
    elif status == "diverged":
        message = f"diverged: the state became non-finite at t = {stop_time:.6g} s; partial result saved"
    elif status == "interrupted":
        message = f"interrupted at t = {stop_time:.6g} s; partial result saved"
    else:
        message = f"completed {t_end:g} s in {steps_done} steps"
    return _assemble(case, status, message, stop_time, params, grid, states[:next_sample],
                     inputs[:next_sample], every * dt, dt, crossed, wall, steps_done, method)


def _assemble(case, status, message, stop_time, params, grid, states, inputs, sample_dt, dt,
              crossed, wall, steps, integrator="rk4") -> SimulationResult:
    from vfm_analysis.simulation import observables

    n = grid.intervals
    t = np.arange(states.shape[0]) * sample_dt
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
    held = tuple(bool(np.isnan(c)) for c in crossed)
    first = tuple(None if np.isnan(c) else float(c) for c in crossed)
    v = observables.voltage(case, params, grid, theta, w, w_t)
    kinetic = fd.kinetic_energy(grid, params.plant, theta, w[:, 1:], theta_t, r_t, w_t[:, 1:])
    energy = observables.total_energy(params, grid, theta, w[:, 1:], theta_t, r_t, w_t[:, 1:], kinetic=kinetic)
    lyap = observables.lyapunov(params, grid, t, theta, r, w[:, 1:], theta_t, r_t, w_t[:, 1:], kinetic=kinetic)
    return SimulationResult(
        case=case, status=status, message=message, stop_time=stop_time, t=t, x=grid.x.copy(),
        theta=theta, theta_t=theta_t, r=r, r_t=r_t, w=w, w_t=w_t,
        tau=inputs[:, 0].copy(), u_m=inputs[:, 1].copy(), u_L=inputs[:, 2].copy(), v=v,
        e=e, lam=lam, energy=energy, lyapunov=lyap, funnel_held=held, first_crossing=first,
        dt=dt, intervals=n, wall_s=wall, steps=steps, params=params, integrator=integrator,
    )
