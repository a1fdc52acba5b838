"""Plots of the benchmark suite: cost and memory of a run against the grid size.

Examples
--------
>>> import numpy as np
>>> drawn = time_scaling([10, 20, 40], [0.004, 0.01, 0.06], exponent=2.6, reference_size=40)
>>> sorted(drawn.artists)
['fit', 'measured', 'model']
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from vfm_analysis.plotting.result import PlotResult

__all__ = ["time_scaling", "memory_scaling"]


def _axes(ax):
    if ax is None:
        _, ax = plt.subplots(figsize=(6.0, 4.0))
    return ax


def time_scaling(sizes, seconds, *, label="wall time per simulated second", exponent=None, reference_size=None,
                 fit_from=None, extra=None, model=None, ylabel="time per simulated second [s]", color=None,
                 ax=None) -> PlotResult:
    """Log-log plot of a cost against N, with a fitted power law N^p through one point.

    Parameters
    ----------
    sizes : array_like
        Grid sizes N (intervals).
    seconds : array_like
        Cost per simulated second [s] (or any positive cost).
    label : str
        Legend entry of ``seconds``.
    exponent : float, optional
        Fitted exponent p; drawn as a dotted line through the measured
        point at ``reference_size`` (default: the largest N), over the fit
        range N >= ``fit_from`` (default: all N).
    reference_size : float, optional
        The N whose measured point the fit passes through (default the
        largest; the nearest measured N is used).
    fit_from : float, optional
        Smallest N of the fit's line (default the smallest N).
    extra : dict of str -> array_like, optional
        Further measured curves on the same axes (e.g. CPU time), by label.
    model : (str, array_like), optional
        A fitted model evaluated at ``sizes`` (label, values), drawn as a thin line.
    ylabel : str, optional
        Label of the y axis.
    color : str, optional
        Colour of the measured curve and of its fit (several curves on one axes).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artists ``measured`` (line), ``fit`` (line or None), ``model`` (line or None) and one
        entry per ``extra`` label.
    """
    ax = _axes(ax)
    sizes = np.asarray(sizes, dtype=float)
    seconds = np.asarray(seconds, dtype=float)
    (measured,) = ax.loglog(sizes, seconds, "o-", label=label, color=color)
    drawn = {"measured": measured, "fit": None, "model": None}
    for name, values in (extra or {}).items():
        (drawn[name],) = ax.loglog(sizes, np.asarray(values, dtype=float), "s--", label=name, alpha=0.8)
    if model is not None:
        (drawn["model"],) = ax.loglog(sizes, np.asarray(model[1], dtype=float), "-", lw=1, color="C2",
                                      label=model[0])
    if exponent is not None:
        ref = sizes.max() if reference_size is None else float(reference_size)
        y_ref = seconds[np.argmin(np.abs(sizes - ref))]
        low = sizes.min() if fit_from is None else float(fit_from)
        grid = np.geomspace(low, sizes.max(), 50)
        (drawn["fit"],) = ax.loglog(grid, y_ref * (grid / ref) ** exponent, ":", color=color or "k",
                                    label=f"fit ~ N^{exponent:.2f}")
    ax.set_xlabel("intervals N")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return PlotResult.of(ax, **drawn)


def memory_scaling(sizes, peak_mb, *, runtime_mb=None, limit_mb=None, ax=None) -> PlotResult:
    """Peak resident memory of a run [MB] against N, with the runtime's own share and a limit.

    Parameters
    ----------
    sizes : array_like
        Grid sizes N (intervals).
    peak_mb : array_like
        Peak resident memory of each run [MB].
    runtime_mb : array_like, optional
        Resident memory before each run (interpreter and libraries) [MB].
    limit_mb : float, optional
        The target, drawn as a horizontal line [MB].
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artists ``peak`` (line), ``runtime`` (line or None), ``limit`` (line or None).
    """
    ax = _axes(ax)
    sizes = np.asarray(sizes, dtype=float)
    (peak,) = ax.plot(sizes, np.asarray(peak_mb, dtype=float), "o-", label="peak RSS of the run's process")
    drawn = {"peak": peak, "runtime": None, "limit": None}
    if runtime_mb is not None:
        (drawn["runtime"],) = ax.plot(sizes, np.asarray(runtime_mb, dtype=float), "s--",
                                      label="RSS before the run (interpreter, libraries)")
    if limit_mb is not None:
        drawn["limit"] = ax.axhline(limit_mb, color="C3", ls=":", label=f"target {limit_mb:g} MB")
    ax.set_xlabel("intervals N")
    ax.set_ylabel("memory [MB]")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return PlotResult.of(ax, **drawn)
