"""Figures of the hardware study: the funnels under the critical actuator limit, the damping-delay curve.

Examples
--------
>>> import matplotlib.pyplot as plt
>>> curve = {"delays_s": [1e-4, 1e-3], "intervals": [10, 20],
...          "critical_eta": {"10": [0.0, 1e-4], "20": [2e-5, 1.1e-4]}}
>>> drawn = damping_delay_plot(curve, "eta")
>>> sorted(drawn.artists)
['10', '20']
>>> plt.close(drawn.figure)
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from vfm_analysis.plotting.result import PlotResult
from vfm_analysis.plotting.simulation import funnel

__all__ = ["critical_funnels_plot", "damping_delay_plot", "noise_share_plot"]

_UNITS = ("rad", "m", "m")


def critical_funnels_plot(result, *, title: str | None = None, axes=None) -> PlotResult:
    """The three errors of a run (e.g. under the critical actuator limit) in their funnels, one panel each.

    Parameters
    ----------
    result : SimulationResult
        The run (its ``t``, ``e`` and ``lam``).
    title : str, optional
        The figure's title.
    axes : sequence of three Axes, optional

    Returns
    -------
    PlotResult
        Artists ``e1``, ``e2``, ``e3`` (each the PlotResult of :func:`~vfm_analysis.plotting.simulation.funnel`).
    """
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.5), sharex=True)
    else:
        fig = axes[0].figure
    drawn = {}
    for i, ax in enumerate(axes):
        drawn[f"e{i + 1}"] = funnel(result.t, result.e[i], result.lam[i], name=f"e_{i + 1}",
                                    ylabel=f"$e_{i + 1}$ [{_UNITS[i]}]", ax=ax)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return PlotResult.of(list(axes), **drawn)


def damping_delay_plot(curve: dict, which: str = "eta", *, ax=None) -> PlotResult:
    """The critical damping (``eta`` [s] or ``zeta`` [-]) against the voltage's delay, one line per grid.

    Parameters
    ----------
    curve : dict
        :meth:`vfm_analysis.studies.hardware.DampingDelayCurve.as_dict`. Zeros (stable undamped) are
        drawn at the axis' bottom as open markers; None (no damping suffices) is left out.
    which : {"eta", "zeta"}
    ax : matplotlib Axes, optional

    Returns
    -------
    PlotResult
        Artists by grid N (as text): the Line2D of each grid.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 4.2))
    delays = np.asarray(curve["delays_s"], dtype=float)
    drawn = {}
    values = curve[f"critical_{which}"]
    positive = [v for n in curve["intervals"] for v in values[str(n)] if v]
    floor = min(positive) / 10 if positive else 1e-12
    for n in curve["intervals"]:
        v = np.array([np.nan if x is None else x for x in values[str(n)]], dtype=float)
        shown = np.where(v > 0, v, np.nan)
        (line,) = ax.loglog(delays, shown, "o-", label=f"N = {n}")
        zero = v == 0
        if zero.any():
            ax.loglog(delays[zero], np.full(zero.sum(), floor), "o", mfc="none", color=line.get_color())
        drawn[str(n)] = line
    ax.set_xlabel("voltage delay [s]")
    ax.set_ylabel("critical $\\eta$ [s]" if which == "eta" else "critical $\\zeta$ [-]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small", title="open markers: stable undamped")
    return PlotResult.of(ax, **drawn)


def noise_share_plot(noise: dict, case: str, *, axes=None) -> PlotResult:
    """The share of runs that keep every funnel against the noise level, one line per sensor, one panel per
    way of forming the rates (measured, by differences), for ``case``.

    Parameters
    ----------
    noise : dict
        :func:`vfm_analysis.studies.noise.noise_study`'s data.
    case : str
        ``proposed`` or ``pid``.
    axes : sequence of two Axes, optional

    Returns
    -------
    PlotResult
        Artists ``<rates>/<sensor>`` (one line each).

    Examples
    --------
    >>> d = {"settings": {"levels": [0.01, 1.0]}, "share": {"proposed": {"measured": {"theta_std": [1.0, 0.0]},
    ...      "differences": {"theta_std": [1.0, 0.5]}}}}
    >>> drawn = noise_share_plot(d, "proposed")
    >>> sorted(drawn.artists)
    ['differences/theta_std', 'measured/theta_std']
    >>> plt.close(drawn.figure)
    """
    levels = noise["settings"]["levels"]
    by_rates = noise["share"][case]
    if axes is None:
        fig, axes = plt.subplots(1, len(by_rates), figsize=(10.0, 3.8), sharey=True, squeeze=False)
        axes = axes[0]
    else:
        fig = axes[0].figure
    drawn = {}
    for ax, (rates, by_sensor) in zip(axes, by_rates.items()):
        for sensor, shares in by_sensor.items():
            (drawn[f"{rates}/{sensor}"],) = ax.semilogx(levels, shares, marker="o", label=sensor)
        ax.set_xlabel("noise std / reference std")
        ax.set_title(f"rates {rates}")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("share of runs keeping every funnel")
    fig.tight_layout()
    return PlotResult.of(list(axes), **drawn)
