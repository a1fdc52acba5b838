"""Stability bound of the explicit scheme and the feasibility checks of a run.

RK4 is stable on the imaginary axis for omega dt <= 2 sqrt(2); the fastest
discrete mode omega_max of the link comes from the grid's own stiffness and
mass (largest generalised eigenvalue), with the stiffer of EI and EI_eff,
since Case 3 restores EI (model.md section 10).
"""

from __future__ import annotations

import math
import os
from functools import lru_cache

import numpy as np

from vfm_analysis.model import fd
from vfm_analysis.model.params import PAPER_DT, Params

__all__ = ["stable_dt", "default_dt", "check_feasible", "MAX_STEPS"]

#: Most time steps a run may take: about 12 days at a million steps per second.
MAX_STEPS = 10**12


# RK4's stability interval on the imaginary axis.
_RK4_IMAG = 2.0 * math.sqrt(2.0)
# Margin below the bound for an automatically chosen step.
_AUTO_SAFETY = 0.8


@lru_cache(maxsize=64)
def _omega_max(plant, intervals: int) -> float:
    grid = fd.Grid.make(plant, intervals)
    K = fd.stiffness_matrix(grid)
    scale = 1.0 / np.sqrt(grid.masses)
    stiff = max(plant.EI, plant.EI_eff)
    top = np.linalg.eigvalsh(stiff * scale[:, None] * K * scale[None, :])[-1]
    return float(np.sqrt(top))


def stable_dt(params: Params, intervals: int | None = None) -> float:
    """Largest stable RK4 step [s] for the grid: 2 sqrt(2) / omega_max.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> 1e-3 < stable_dt(paper()) < 2e-3
    True
    """
    n = params.numerics.intervals if intervals is None else intervals
    return float(_RK4_IMAG / _omega_max(params.plant, int(n)))


def default_dt(params: Params, intervals: int) -> float:
    """The paper's 2e-4 s where it is stable, else a step 20 % inside the bound."""
    bound = stable_dt(params, intervals)
    if PAPER_DT <= _AUTO_SAFETY * bound:
        return PAPER_DT
    return _AUTO_SAFETY * bound


def _physical_memory() -> float | None:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # not every system tells
        return None


def check_feasible(params: Params, *, numerics=None, require_samples: bool = True) -> None:
    """Refuse, before it starts, a run that could never finish or fit in memory.

    Each parameter may be valid on its own and the run still impossible:
    extreme plant constants with no finite stability bound, a step count
    beyond :data:`MAX_STEPS`, a sample rate giving no sample after t = 0
    (unless ``require_samples`` is false), or
    more samples (or a larger stability eigenproblem) than the machine's
    memory holds. A time step above the stability bound or a sample rate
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
    # The stability bound solves a dense N x N eigenproblem (a few copies of the matrix).
    need = 4.0 * 8.0 * (n + 1.0) ** 2
    if ram is not None and need > ram / 2:
        raise ValueError(f"numerics.intervals = {n} needs about {need / 1e9:.3g} GB for the stability bound, more "
                         f"than half this machine's {ram / 1e9:.3g} GB; use fewer intervals")
    with np.errstate(all="ignore"):
        try:
            bound = stable_dt(params, n)
        except (ArithmeticError, np.linalg.LinAlgError):
            bound = math.nan
    if not (math.isfinite(bound) and bound > 0):
        pl = params.plant
        raise ValueError(f"the plant gives no finite stability bound on {n} intervals (L = {pl.L:g}, "
                         f"rho = {pl.rho:g}, EI = {pl.EI:g}); the values are too extreme for the solver")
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
