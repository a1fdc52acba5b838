"""Stability bound of the explicit scheme, the choice of integrator and the feasibility checks of a run.

RK4 is stable on the imaginary axis for omega dt <= 2 sqrt(2); the fastest
discrete mode omega_max of the link comes from the grid's own stiffness and
mass (largest generalised eigenvalue), with the stiffer of EI and EI_eff,
since Case 3 restores EI (model.md section 10). The mass is diagonal and the
stiffness 5-diagonal, so omega_max^2 is the top eigenvalue of the symmetric
banded matrix diag(mu)^-1/2 EI Khat diag(mu)^-1/2: LAPACK's banded
eigensolver gives it in O(N^2) time and O(N) memory (to rounding the same
number as the dense solver, which is kept below :data:`DENSE_BELOW`
intervals so that the steps chosen there, and the stored results made with
them, stay bit for bit those of earlier versions); from
:data:`GERSHGORIN_FROM` intervals on, Gershgorin's O(N) upper bound (above
the top eigenvalue by O(1/N^2), so the step stays stable).

The implicit integrator (:mod:`vfm_analysis.simulation.implicit`) has no
stability bound; :func:`resolve_integrator` says which one a run uses.
"""

from __future__ import annotations

import math
import os
from functools import lru_cache

import numpy as np

from vfm_analysis.model import fd
from vfm_analysis.model.params import INTEGRATORS, PAPER_DT, Params

__all__ = ["stable_dt", "default_dt", "check_feasible", "check_grid_size", "resolve_integrator", "INTEGRATORS",
           "MAX_STEPS", "MAX_DENSE_DAMPING", "IMPLICIT_ROUNDING_MAX", "check_implicit_conditioning"]

# INTEGRATORS (from model.params): those of :func:`vfm_analysis.simulate` (``auto`` resolves to one of the first two).
#: Below this many intervals the stability bound uses the dense symmetric eigensolver.
DENSE_BELOW = 320
#: From this many intervals on, Gershgorin's O(N) upper bound replaces the banded eigensolver (whose
#: reduction costs O(N^2)); it is above the top eigenvalue by less than 1e-7 relative there.
GERSHGORIN_FROM = 20000
#: Bytes per interval of a run's grid, operators and time-loop arrays (samples are counted apart).
_BYTES_PER_INTERVAL = 8.0 * 60

#: Dense N x N arrays that damping builds: the RK4 step check (Khat and diag(M), and eigh's copies) and
#: the modal damping matrix (Phi, M, M Phi, C and eigh's work arrays); counted in the memory estimate.
_DENSE_COPIES_STEP_CHECK = 4
_DENSE_COPIES_MODAL = 7
#: Most intervals with damping on: its dense generalised eigenproblem costs O(N^3) (tens of seconds at 2000),
#: the same bound as the dense linear analysis of the command line.
MAX_DENSE_DAMPING = 2000

#: Most time steps a run may take: about 12 days at a million steps per second.
MAX_STEPS = 10**12

#: Largest eps (h omega_max)^2 (h = dt/2, eps the double's machine epsilon) the implicit integrator takes:
#: its link matrix diag(mu) + h C + h^2 K has a condition number of about (h omega_max)^2, and its simplified
#: Newton iteration contracts at a rate that grows with eps times it. Measured on Case 3 at dt = 2e-4 s
#: (first two steps): N = 1e5 (eps (h omega)^2 = 0.07) converges in 4 iterations, N = 2e5 (1.1) in 8, N = 1e6
#: (680) not in its 40 (the run was called "diverged" in its first step).
IMPLICIT_ROUNDING_MAX = 2.0


# RK4's stability interval on the imaginary axis.
_RK4_IMAG = 2.0 * math.sqrt(2.0)
# Margin below the bound for an automatically chosen step.
_AUTO_SAFETY = 0.8


@lru_cache(maxsize=64)
def _omega_max(plant, intervals: int) -> float:
    grid = fd.Grid.make(plant, intervals)
    scale = 1.0 / np.sqrt(grid.masses)
    stiff = max(plant.EI, plant.EI_eff)
    if intervals < DENSE_BELOW:
        K = fd.stiffness_matrix(grid)
        top = np.linalg.eigvalsh(stiff * scale[:, None] * K * scale[None, :])[-1]
    elif intervals < GERSHGORIN_FROM:
        top = _top_banded(stiff, scale, grid)
    else:
        top = _top_gershgorin(stiff, scale, grid)
    return float(np.sqrt(top))


def _top_gershgorin(stiff: float, scale: np.ndarray, grid) -> float:
    """Gershgorin's upper bound on the top eigenvalue of stiff diag(scale) Khat diag(scale), O(N).

    An upper bound, so the RK4 step it gives is stable; for the 5-point stencil it is the interior
    rows' 16 EI / (rho dx^4), which the top eigenvalue approaches as 1 - O(1/N^2).
    """
    from vfm_analysis.simulation.kernel import _stiffness_band

    n = grid.intervals
    band = _stiffness_band(n, grid.dx)  # band[d, j] = Khat[j, j + d - 2]
    radius = np.zeros(n)
    for d in range(5):
        cols = np.arange(n) + d - 2
        ok = (cols >= 0) & (cols < n)
        radius[ok] += np.abs(stiff * scale[ok] * band[d, ok] * scale[cols[ok]])
    return float(np.max(radius))


def _top_banded(stiff: float, scale: np.ndarray, grid) -> float:
    """Largest eigenvalue of stiff diag(scale) Khat diag(scale) from its 5 diagonals (LAPACK dsbevx)."""
    from scipy.linalg import eigvals_banded

    from vfm_analysis.simulation.kernel import _stiffness_band

    n = grid.intervals
    band = _stiffness_band(n, grid.dx)  # band[d, j] = Khat[j, j + d - 2]
    upper = np.zeros((3, n))  # LAPACK upper storage: upper[2 + i - j, j] = S[i, j], i <= j
    for d in range(3):  # S[j, j + d] for d = 0, 1, 2
        cols = np.arange(n - d)
        upper[2 - d, cols + d] = stiff * scale[cols] * band[d + 2, cols] * scale[cols + d]
    top = eigvals_banded(upper, lower=False, select="i", select_range=(n - 1, n - 1), check_finite=False)
    return float(top[-1])


def stable_dt(params: Params, intervals: int | None = None) -> float:
    """Largest stable RK4 step [s] for the grid: 2 sqrt(2) / omega_max.

    Parameters
    ----------
    params : Params
        The parameters (the plant's stiffer of EI and EI_eff sets omega_max).
    intervals : int, optional
        N; ``params.numerics.intervals`` by default.

    Returns
    -------
    float
        The step bound [s].

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> 1e-3 < stable_dt(paper()) < 2e-3
    True
    """
    n = params.numerics.intervals if intervals is None else intervals
    return float(_RK4_IMAG / _omega_max(params.plant, int(n)))


def default_dt(params: Params, intervals: int) -> float:
    """The paper's 2e-4 s where it is stable, else a step 20 % inside the bound.

    Parameters
    ----------
    params : Params
        The parameters.
    intervals : int
        N.

    Returns
    -------
    float
        The RK4 step [s] a run takes when none is given.
    """
    bound = stable_dt(params, intervals)
    if PAPER_DT <= _AUTO_SAFETY * bound:
        return PAPER_DT
    return _AUTO_SAFETY * bound


#: Rough wall cost of one RK4 step [s] as a + b N (the compiled kernel, measured by benchmarks/run.py).
RK4_COST_PER_STEP = (4e-7, 1.5e-8)


def resolve_integrator(params: Params, intervals: int, dt: float | None, integrator: str, *,
                       t_end: float | None = None) -> str:
    """The integrator a run uses: ``rk4`` or ``implicit`` as asked; ``auto`` picks the cheaper.

    The rule of ``auto``: the requested step ``dt`` is the accuracy asked
    for. Given a step, RK4 runs it when it is within RK4's stability bound
    (there RK4 is fourth order, more accurate than the second-order implicit
    midpoint rule at the same step, and cheaper per step), the implicit
    integrator otherwise (RK4 cannot take it). Without a step, RK4's default
    (the paper's 2e-4 s, or 80 % of its bound on fine grids) competes with
    the implicit integrator at the paper's 2e-4 s, and the one whose steps
    cost less in all (the per-step costs :data:`RK4_COST_PER_STEP` and
    ``implicit.COST_PER_STEP``, measured) is chosen: RK4 on the paper's
    grid, the implicit integrator from about N = 50 on. With modal damping
    (``plant.zeta``), which only RK4 models, ``auto`` is RK4; :func:`simulate`
    also runs user controllers with RK4 under ``auto``.

    Parameters
    ----------
    params : Params
        The parameters.
    intervals : int
        N.
    dt : float or None
        The requested step [s] (None: each integrator's default).
    integrator : {"rk4", "implicit", "auto"}
        What was asked for.
    t_end : float, optional
        The span [s] (``params.numerics.t_end`` by default), for the cost of each.

    Returns
    -------
    str
        ``rk4`` or ``implicit``.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> resolve_integrator(paper(), 10, None, "auto"), resolve_integrator(paper(), 200, None, "auto")
    ('rk4', 'implicit')
    >>> resolve_integrator(paper(), 200, 1e-6, "auto")
    'rk4'
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    if integrator != "auto":
        return integrator
    if params.plant.zeta:
        return "rk4"  # modal damping: the implicit integrator does not model it
    from vfm_analysis.simulation.implicit import COST_PER_STEP

    bound = stable_dt(params, intervals)
    if dt is not None:
        return "rk4" if dt <= bound else "implicit"
    span = params.numerics.t_end if t_end is None else t_end
    rk4 = math.ceil(span / default_dt(params, intervals)) * (RK4_COST_PER_STEP[0] + RK4_COST_PER_STEP[1] * intervals)
    implicit = math.ceil(span / PAPER_DT) * (COST_PER_STEP[0] + COST_PER_STEP[1] * intervals)
    return "rk4" if rk4 <= implicit else "implicit"


def _physical_memory() -> float | None:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # not every system tells
        return None


def check_grid_size(params: Params, intervals: int, *, integrator: str = "rk4", what: str = "numerics.intervals") -> None:
    """Refuse, before anything is allocated, a grid whose arrays would not fit in memory.

    The grid, its operators and the time loop need O(N) memory; damping adds
    dense N x N arrays (the RK4 step check of any damping, the modal damping
    matrix of ``plant.zeta``) and an O(N^3) eigenproblem, so with damping N
    is also bounded by :data:`MAX_DENSE_DAMPING`.

    Parameters
    ----------
    params : Params
        The parameters (their damping).
    intervals : int
        N.
    integrator : str
        The integrator that runs.
    what : str
        The setting named in the message.

    Raises
    ------
    ValueError
        N not a positive integer, or too large to fit.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> check_grid_size(paper(), 10**12)
    Traceback (most recent call last):
    ...
    ValueError: numerics.intervals = 1000000000000 needs about ...
    >>> check_grid_size(paper().replace(plant={"zeta": 0.01}), 10**5)
    Traceback (most recent call last):
    ...
    ValueError: numerics.intervals = 100000 with damping (plant.eta = 0, plant.zeta = 0.01) builds dense ...
    """
    n = intervals
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{what} must be a positive integer, got {n!r}")
    ram = _physical_memory()
    # The stability bound and the run need O(N) memory (dense only below DENSE_BELOW intervals, a few MB).
    need = _BYTES_PER_INTERVAL * (n + 1.0)
    if ram is not None and need > ram / 2:
        raise ValueError(f"{what} = {n} needs about {need / 1e9:.3g} GB for the grid and its operators, "
                         f"more than half this machine's {ram / 1e9:.3g} GB; use fewer intervals")
    pl = params.plant
    copies = ((_DENSE_COPIES_MODAL if pl.zeta != 0.0 else 0)
              + (_DENSE_COPIES_STEP_CHECK if (pl.eta != 0.0 or pl.zeta != 0.0) and integrator != "implicit" else 0))
    if copies:
        dense = copies * 8.0 * float(n) ** 2
        if n > MAX_DENSE_DAMPING or (ram is not None and need + dense > ram / 2):
            room = (f"about {(need + dense) / 1e9:.3g} GB, more than half this machine's {ram / 1e9:.3g} GB"
                    if ram is not None and need + dense > ram / 2 else
                    f"an O(N^3) eigenproblem, allowed up to {MAX_DENSE_DAMPING} intervals")
            raise ValueError(f"{what} = {n} with damping (plant.eta = {pl.eta:g}, plant.zeta = {pl.zeta:g}) builds "
                             f"dense {n} x {n} matrices: {room}; use at most {MAX_DENSE_DAMPING} intervals, or "
                             f"Kelvin-Voigt damping (plant.eta) alone with the implicit integrator")


def check_implicit_conditioning(params: Params, intervals: int, dt: float) -> None:
    """Refuse an implicit step that double precision cannot solve on ``intervals`` (see :data:`IMPLICIT_ROUNDING_MAX`).

    Parameters
    ----------
    params : Params
        The plant and law of the run.
    intervals : int
        N.
    dt : float
        The implicit step [s].

    Raises
    ------
    ValueError
        One line naming N, dt, the rounding measure and the largest step and grid allowed.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> check_implicit_conditioning(paper(), 10**5, 2e-4)
    >>> check_implicit_conditioning(paper(), 10**6, 2e-4)
    Traceback (most recent call last):
    ...
    ValueError: intervals = 1000000 with dt = 0.0002 s: the implicit step's link matrix ...
    """
    omega = _RK4_IMAG / stable_dt(params, intervals)
    h = 0.5 * dt
    measure = float(np.finfo(float).eps) * (h * omega) ** 2
    if measure <= IMPLICIT_ROUNDING_MAX:
        return
    dt_max = 2.0 * math.sqrt(IMPLICIT_ROUNDING_MAX / np.finfo(float).eps) / omega
    n_max = int(intervals * (IMPLICIT_ROUNDING_MAX / measure) ** 0.25)  # omega_max grows as N^2
    raise ValueError(f"intervals = {intervals} with dt = {dt:g} s: the implicit step's link matrix has a condition "
                     f"number of about {(h * omega) ** 2:.2g} ((dt/2 omega_max)^2), beyond what double precision "
                     f"solves (eps times it {measure:.3g}, allowed up to {IMPLICIT_ROUNDING_MAX:g}); use dt <= "
                     f"{dt_max:.3g} s or at most about {n_max} intervals")


def check_feasible(params: Params, *, numerics=None, require_samples: bool = True,
                   integrator: str = "rk4") -> None:
    """Refuse, before it starts, a run that could never finish or fit in memory.

    Each parameter may be valid on its own and the run still impossible:
    extreme plant constants with no finite stability bound, a step count
    beyond :data:`MAX_STEPS`, a sample rate giving no sample after t = 0
    (unless ``require_samples`` is false), or
    more samples than the machine's memory holds. A time step above the stability bound or a sample rate
    above 1/dt is left to :func:`simulate`, which refuses them naming the
    bound; :func:`simulate` calls this with the numerics it resolved.

    Parameters
    ----------
    params : Params
    numerics : Numerics, optional
        Grid and time settings to check instead of ``params.numerics``.
    require_samples : bool
        Refuse a run shorter than one sampling interval (the CLI does; the
        Python API allows it, e.g. for a warm-up call).
    integrator : {"rk4", "implicit", "auto"}
        The integrator of the run (see :func:`resolve_integrator`); the
        implicit one has no stability bound and defaults to the paper's step.

    Raises
    ------
    ValueError
        One line naming the parameters and what is allowed.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> check_feasible(paper())
    >>> check_feasible(paper().replace(numerics={"dt": 1e-300}))
    Traceback (most recent call last):
    ...
    ValueError: t_end / dt = 4 / 1e-300 = 4e+300 time steps, more than 1e+12; shorten numerics.t_end or raise numerics.dt
    """
    num = params.numerics if numerics is None else numerics
    n = num.intervals
    ram = _physical_memory()
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    check_grid_size(params, n, integrator=integrator)
    with np.errstate(all="ignore"):
        try:
            bound = stable_dt(params, n)
        except (ArithmeticError, np.linalg.LinAlgError):
            bound = math.nan
    if not (math.isfinite(bound) and bound > 0):
        pl = params.plant
        raise ValueError(f"the plant gives no finite stability bound on {n} intervals (L = {pl.L:g}, "
                         f"rho = {pl.rho:g}, EI = {pl.EI:g}); the values are too extreme for the solver")
    integrator = resolve_integrator(params, n, num.dt, integrator, t_end=num.t_end)
    if integrator == "implicit":
        dt = PAPER_DT if num.dt is None else num.dt
        check_implicit_conditioning(params, n, dt)
    else:
        dt = default_dt(params, n) if num.dt is None else num.dt
        if dt > bound:
            return  # simulate() refuses it with the bound
    steps = num.t_end / dt
    if steps > MAX_STEPS:
        fix = ("shorten numerics.t_end or raise numerics.dt" if num.dt is not None else
               f"the step is the stability bound's on {n} intervals: shorten t_end, use fewer intervals "
               f"or less extreme plant constants")
        raise ValueError(f"t_end / dt = {num.t_end:g} / {dt:.3g} = {steps:.3g} time steps, more than "
                         f"{MAX_STEPS:.0e}; {fix}")
    if num.sample_rate > (1.0 / dt) * (1 + 1e-9):
        return  # simulate() refuses it with 1/dt
    if require_samples and num.sample_rate * num.t_end < 1.0:
        raise ValueError(f"sample_rate = {num.sample_rate:g} Hz gives no sample after t = 0 within t_end = "
                         f"{num.t_end:g} s; it must be at least 1/t_end = {1.0 / num.t_end:.6g} Hz")
    every = max(1, round(1.0 / (num.sample_rate * dt)))
    samples = math.ceil(steps) // every + 1
    # Per sample: the packed state and inputs, then w, w_t, v and their temporaries of N + 1 nodes.
    need = samples * 8.0 * (2 * n + 10 + 6 * (n + 1) + 20)
    if ram is not None and need > ram / 2:
        raise ValueError(f"{samples:.3g} samples of {n + 1} nodes need about {need / 1e9:.3g} GB, more than half this "
                         f"machine's {ram / 1e9:.3g} GB; lower numerics.sample_rate or numerics.t_end")
