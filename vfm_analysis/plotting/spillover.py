"""Plots of the spillover study: eigenvalue maps, abscissae, residual energy.

Each function draws on ``ax`` (a new figure when ``None``) and returns a
:class:`~vfm_analysis.plotting.result.PlotResult`.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import NullFormatter

from vfm_analysis.plotting.result import PlotResult

__all__ = ["spillover_eigenvalue_map", "spillover_abscissa", "spillover_residual_energy", "spillover_paper",
           "spillover_critical_damping", "spillover_convergence"]


def _axes(ax, figsize=(6.4, 4.2)):
    if ax is None:
        _, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return ax


def spillover_eigenvalue_map(evaluation, ax=None) -> PlotResult:
    """Closed-loop eigenvalues of one design on its design model and on the truth.

    Real parts on a symmetric-log axis (instability shows on the right),
    imaginary parts [rad/s] on a symmetric-log axis too, so that real
    eigenvalues sit at Im = 0 (a log axis would have to move them).

    Parameters
    ----------
    evaluation : DesignEvaluation
        The design's evaluation (its closed-loop eigenvalues [1/s] on the
        truth and on the design model).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artists ``truth`` and ``design`` (PathCollection).
    """
    ax = _axes(ax)
    drawn = []
    for eig, style, label in ((evaluation.eigenvalues_truth, dict(marker=".", color="tab:red", s=12),
                               f"on the truth ({evaluation.truth_model}, {evaluation.truth_size})"),
                              (evaluation.eigenvalues_design, dict(marker="o", facecolors="none",
                                                                   edgecolors="tab:blue", s=36),
                               f"on the design model (n = {evaluation.design_modes})")):
        upper = eig[eig.imag >= 0]
        drawn.append(ax.scatter(upper.real, upper.imag, label=label, **style))
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1e-2)
    ax.set_yscale("symlog", linthresh=1.0)
    points = np.concatenate([e[e.imag >= 0] for e in (evaluation.eigenvalues_truth, evaluation.eigenvalues_design)])
    if points.size:  # limits with a margin on the axes' own (symlog) scale: no point on or past an edge
        ax.set_xlim(*_padded(ax.xaxis, min(points.real.min(), 0.0), max(points.real.max(), 0.0)))
        ax.set_ylim(-0.3, _padded(ax.yaxis, 0.0, points.imag.max())[1])
    else:
        ax.set_ylim(bottom=-0.3)
    # Every other decade on the real axis: a label per decade crowds (-10^3 ... 10^2 in 5 cm).
    lo, hi = ax.get_xlim()
    decades = range(-2, 9, 2)
    ticks = sorted([-(10.0**k) for k in decades if -(10.0**k) >= lo] + [0.0] + [10.0**k for k in decades if 10.0**k <= hi])
    ax.set_xticks(ticks)
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("Re(s) [1/s]")
    ax.set_ylabel("Im(s) [rad/s]")
    ax.set_title(evaluation.name)
    ax.legend(fontsize="small")
    return PlotResult.of(ax, truth=drawn[0], design=drawn[1])


def _padded(axis, lo: float, hi: float, margin: float = 0.05) -> tuple[float, float]:
    """``(lo, hi)`` widened by ``margin`` of their span on ``axis``'s scale (a symlog one pads by decades)."""
    forward = axis.get_transform()
    a, b = forward.transform([lo, hi])
    pad = margin * (b - a) if b > a else 0.5
    out = forward.inverted().transform([a - pad, b + pad])
    return float(out[0]), float(out[1])


def spillover_abscissa(designs, ax=None, *, truth_model="fd") -> PlotResult:
    """Spectral abscissa against the design order n, for each design family, on design and truth.

    Parameters
    ----------
    designs : sequence of DesignEvaluation
        The evaluations; those of one kind and settings form a family.
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).
    truth_model : {"fd", "modal"}, optional
        Only the evaluations on this truth are drawn (default ``"fd"``).

    Returns
    -------
    PlotResult
        Artists ``truth`` and ``design`` (lists of Line2D, one per family).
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
    # Beside the axes, not over the curves (seven designs fill the upper half of the plot).
    ax.legend(fontsize="x-small", ncol=1, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return PlotResult.of(ax, truth=truth, design=design)


def spillover_residual_energy(energies, ax=None) -> PlotResult:
    """Share of the link's energy in the residual modes against time; artist ``lines`` (one per run).

    Parameters
    ----------
    energies : sequence of ResidualEnergy
        The runs; each is drawn where the link holds at least 1 % of its
        peak energy.
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artist ``lines`` (list of Line2D).
    """
    ax = _axes(ax)
    lines = []
    for r in energies:
        label = r.name + (f" [{r.status} at {r.stop_time:.3g} s]" if r.status != "completed" else "")
        # The share where the link holds at least 1 % of its peak energy (as the table's peak share).
        lines.append(ax.plot(r.t, r.significant_share, label=label)[0])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("residual share of link energy [-]\n(where the link holds >= 1 % of its peak energy)")
    ax.set_ylim(0, 1)
    ax.legend(fontsize="x-small")
    return PlotResult.of(ax, lines=lines)


def spillover_paper(papers, ax=None) -> PlotResult:
    """The paper's control on the FD truth: spectral abscissa and smallest damping against N.

    Parameters
    ----------
    papers : sequence of PaperEvaluation
        The paper's control evaluated on FD truths (its spectral abscissa
        [1/s] and smallest damping ratio [-] at each N); only the
        ``distributed`` variant is drawn.
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Axes ``(ax, twin)`` and artists ``abscissa`` and ``damping`` (Line2D).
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


def spillover_critical_damping(rows, ax=None, *, band=None, upper=None, xlabel="critical damping") -> PlotResult:
    """Critical damping of each loop on a log axis, with the band of real links shaded.

    Parameters
    ----------
    rows : sequence of (label, value)
        ``value`` 0 (stable undamped: drawn at the left edge, open marker),
        positive, or None (unstable over the range: drawn at ``upper`` with
        an arrow).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).
    band : (float, float), optional
        Damping of real links, shaded.
    upper : float, optional
        Largest value tried.
    xlabel : str, optional
        Label of the x axis, with units.

    Returns
    -------
    PlotResult
        The axes, without named artists.
    """
    rows = list(rows)
    ax = _axes(ax, figsize=(7.5, 0.28 * len(rows) + 1.4))
    y = np.arange(len(rows))[::-1]
    values = [v for _, v in rows if v]
    lo = min(values + ([band[0]] if band else [])) / 30 if (values or band) else 1e-12
    hi = upper if upper is not None else max(values + [1.0])
    for yi, (_, v) in zip(y, rows):
        if v is None:
            ax.plot([hi], [yi], ">", color="tab:red")
        elif v == 0:
            ax.plot([lo], [yi], "o", mfc="none", color="tab:green")
        else:
            ax.plot([v], [yi], "o", color="tab:blue")
    if band is not None:
        ax.axvspan(band[0], band[1], color="tab:orange", alpha=0.25, label="real metal links")
        ax.legend(fontsize="x-small", loc="lower right")
    ax.set_xscale("log")
    ax.set_xlim(lo / 2, hi * 3)
    ax.set_yticks(y)
    ax.set_yticklabels([label for label, _ in rows], fontsize="x-small")
    ax.set_xlabel(xlabel)
    ax.set_title("o open: stable undamped; > red: unstable over the whole range", fontsize="x-small")
    return PlotResult.of(ax)


def spillover_convergence(series, ax=None, *, ylabel="", logy=True) -> PlotResult:
    """Values of several loops against the FD grid N.

    Parameters
    ----------
    series : sequence of (label, intervals, values)
        ``values`` may hold None (not plotted) and 0 (drawn on a linear axis only).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).
    ylabel : str, optional
        Label of the y axis, with units.
    logy : bool, optional
        Log y axis (default True).

    Returns
    -------
    PlotResult
        The axes, without named artists.
    """
    ax = _axes(ax)
    grids = set()
    markers = "os^vD<>ph*"
    for i, (label, n, values) in enumerate(series):
        grids.update(n)
        pts = [(a, b) for a, b in zip(n, values) if b is not None and (b > 0 or not logy)]
        if pts:
            ax.plot(*zip(*pts), "-", marker=markers[i % len(markers)], label=label, ms=3, lw=0.8)
    ax.set_xscale("log", base=2)
    if grids:
        ax.set_xticks(sorted(grids))
        ax.set_xticklabels([str(g) for g in sorted(grids)])
        ax.minorticks_off()
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("FD intervals N")
    ax.set_ylabel(ylabel)
    return PlotResult.of(ax)
