"""Plots of the spillover study: eigenvalue maps, abscissae, residual energy.

Each function draws on ``ax`` (a new figure when ``None``) and returns a
:class:`~vfm_analysis.plotting.result.PlotResult`.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from vfm_analysis.plotting.result import PlotResult

__all__ = ["spillover_eigenvalue_map", "spillover_abscissa", "spillover_residual_energy", "spillover_paper"]


def _axes(ax, figsize=(6.4, 4.2)):
    if ax is None:
        _, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return ax


def spillover_eigenvalue_map(evaluation, ax=None) -> PlotResult:
    """Closed-loop eigenvalues of one design on its design model and on the truth.

    Real parts on a symmetric-log axis (instability shows on the right),
    imaginary parts [rad/s] on a log axis; the truth's residual frequencies
    are marked on the right edge. Returns a PlotResult with artists
    ``truth`` and ``design`` (PathCollection).
    """
    ax = _axes(ax)
    drawn = []
    for eig, style, label in ((evaluation.eigenvalues_truth, dict(marker=".", color="tab:red", s=12),
                               f"on the truth ({evaluation.truth_model}, {evaluation.truth_size})"),
                              (evaluation.eigenvalues_design, dict(marker="o", facecolors="none",
                                                                   edgecolors="tab:blue", s=36),
                               f"on the design model (n = {evaluation.design_modes})")):
        upper = eig[eig.imag >= 0]
        drawn.append(ax.scatter(upper.real, np.maximum(upper.imag, 1e-1), label=label, **style))
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1e-2)
    ax.set_yscale("log")
    ax.set_xlabel("Re(s) [1/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    ax.set_title(evaluation.name)
    ax.legend(fontsize="small")
    return PlotResult.of(ax, truth=drawn[0], design=drawn[1])


def spillover_abscissa(designs, ax=None, *, truth_model="fd") -> PlotResult:
    """Spectral abscissa against the design order n, for each design family, on design and truth.

    Returns a PlotResult with artists ``truth`` and ``design`` (lists of Line2D, one per family).
    """
    ax = _axes(ax)
    groups = {}
    for d in designs:
        if d.truth_model != truth_model:
            continue
        if d.kind == "lqr_observer":
            label = f"LQR+Kalman{' +strain' if d.settings.get('strain') else ''}, obs x{d.settings.get('observer_scale'):g}"
        else:
            label = "modal PD (collocated)"
        groups.setdefault(label, []).append(d)
    truth, design = [], []
    for label, items in sorted(groups.items()):
        items = sorted(items, key=lambda d: d.design_modes)
        n = [d.design_modes for d in items]
        line, = ax.plot(n, [d.spectral_abscissa_truth for d in items], "o-", label=f"{label}: truth")
        truth.append(line)
        design.append(ax.plot(n, [d.spectral_abscissa_design for d in items], "x:", color=line.get_color())[0])
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e-2)
    ax.set_xlabel("design modes n")
    ax.set_ylabel("spectral abscissa [1/s] (o truth, x design)")
    ax.legend(fontsize="x-small", ncol=1)
    return PlotResult.of(ax, truth=truth, design=design)


def spillover_residual_energy(energies, ax=None) -> PlotResult:
    """Share of the link's energy in the residual modes against time; artist ``lines`` (one per run)."""
    ax = _axes(ax)
    lines = []
    for r in energies:
        label = r.name + (f" [{r.status} at {r.stop_time:.3g} s]" if r.status != "completed" else "")
        lines.append(ax.plot(r.t, r.share, label=label)[0])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("residual share of link energy [-]")
    ax.set_ylim(0, 1)
    ax.legend(fontsize="x-small")
    return PlotResult.of(ax, lines=lines)


def spillover_paper(papers, ax=None) -> PlotResult:
    """The paper's control on the FD truth: spectral abscissa and smallest damping against N.

    Returns a PlotResult with axes ``(ax, twin)`` and artists ``abscissa`` and ``damping`` (Line2D).
    """
    ax = _axes(ax)
    items = sorted((p for p in papers if p.variant == "distributed"), key=lambda p: p.intervals)
    N = [p.intervals for p in items]
    (abscissa,) = ax.plot(N, [p.spectral_abscissa for p in items], "o-", label="spectral abscissa [1/s]")
    ax.set_xscale("log")
    ax.set_xlabel("FD intervals N")
    ax.set_ylabel("spectral abscissa [1/s]")
    twin = ax.twinx()
    (damping,) = twin.loglog(N, [p.min_damping for p in items], "s--", color="tab:orange", label="smallest damping ratio")
    twin.set_ylabel("smallest damping ratio [-]")
    lines = ax.get_lines() + twin.get_lines()
    ax.legend(lines, [line.get_label() for line in lines], fontsize="small")
    return PlotResult.of((ax, twin), abscissa=abscissa, damping=damping)
