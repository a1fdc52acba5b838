"""Plots of the linear models: Bode overlays, eigenvalue maps, convergence, cross-validation.

Each function draws the data of a :mod:`vfm_analysis.linear.analysis` result on the
axes given (new ones when ``None``) and returns a
:class:`~vfm_analysis.plotting.result.PlotResult`. Frequencies
are in rad/s, eigenvalues in 1/s.

Examples
--------
>>> import numpy as np
>>> from vfm_analysis.linear.analysis import FrequencyData
>>> from vfm_analysis.plotting import bode
>>> w = np.logspace(-1, 2, 50)
>>> data = FrequencyData("plant", "fd", 10, "tau", "theta", w, 1.0 / (1j * w) ** 2)
>>> drawn = bode([data])
>>> [line.get_label() for line in drawn["magnitude"]], len(drawn.axes)
(['fd N=10'], 2)
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import NullFormatter

from vfm_analysis.plotting.result import PlotResult

__all__ = ["bode", "eigenvalue_map", "eigen_convergence_plot", "response_distance_plot", "cross_validation"]

_STYLES = {"fd": dict(color="tab:blue", ls="-", lw=1.6), "modal": dict(color="tab:red", ls="--", lw=1.3)}
_UNITS = {"theta": "rad", "r": "m", "w_L": "m", "tau": "N m", "u_m": "N", "u_L": "N",
          "theta_d": "rad", "r_d": "m"}


_EXTRA_STYLES = (dict(color="tab:green", ls=":", lw=1.8), dict(color="tab:purple", ls="-.", lw=1.2),
                 dict(color="tab:gray", ls=(0, (5, 1)), lw=1.2))


def _style(model: str, index: int, extra: int) -> dict:
    """Blue solid for the first FD curve, red dashed for the first modal one, then distinct others."""
    if model in _STYLES and index == 0:
        return dict(_STYLES[model])
    return dict(_EXTRA_STYLES[extra % len(_EXTRA_STYLES)])


def bode(responses, axes=None) -> PlotResult:
    """Overlay frequency responses on a magnitude and a phase axis.

    Parameters
    ----------
    responses : sequence of FrequencyData
        Same input and output; one curve each, labelled ``fd N=..`` /
        ``modal n=..``.
    axes : (Axes, Axes), optional
        Magnitude and phase axes; a new two-row figure when None.

    Returns
    -------
    PlotResult
        Axes ``(magnitude, phase)``; artists ``magnitude`` and ``phase``
        (lists of Line2D, one per response).
    """
    responses = list(responses)
    if not responses:
        raise ValueError("responses must hold at least one FrequencyData")
    if axes is None:
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    ax_mag, ax_phase = axes
    seen: dict[str, int] = {}
    mags, phases = [], []
    extra = 0
    for data in responses:
        index = seen.get(data.model, 0)
        style = _style(data.model, index, extra)
        extra += index > 0 or data.model not in _STYLES
        seen[data.model] = index + 1
        mags.append(ax_mag.loglog(data.omega, data.magnitude, label=data.label, **style)[0])
        phases.append(ax_phase.semilogx(data.omega, data.phase_deg, label=data.label, **style)[0])
    first = responses[0]
    unit_in = _UNITS.get(first.input, "input unit")
    unit_out = _UNITS.get(first.output, "output unit")
    ax_mag.set_ylabel(f"|{first.output} / {first.input}| ({unit_out}/{unit_in})")
    ax_mag.set_title(f"{first.case}: {first.input} -> {first.output}")
    ax_mag.grid(True, which="both", alpha=0.3)
    ax_mag.legend(loc="best", fontsize="small")
    ax_phase.set_ylabel("Phase (deg)")
    ax_phase.set_xlabel("Angular frequency (rad/s)")
    ax_phase.grid(True, which="both", alpha=0.3)
    return PlotResult.of((ax_mag, ax_phase), magnitude=mags, phase=phases)


def eigenvalue_map(summaries, ax=None) -> PlotResult:
    """Eigenvalues of several models in the complex plane (symlog real axis).

    Parameters
    ----------
    summaries : sequence of EigenSummary
        The models' eigenvalues [1/s], one scatter each.
    ax : Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artist ``eigenvalues``: one PathCollection (scatter) per summary.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.8))
    markers = {"fd": "o", "modal": "x"}
    drawn = []
    for s in summaries:
        label = f"{s.model} " + (f"N={s.intervals}" if s.model == "fd" else f"n={s.modes}")
        kw = dict(marker=markers.get(s.model, "."), label=label, s=22)
        if kw["marker"] == "o":
            kw.update(facecolors="none", edgecolors="tab:blue")
        else:
            kw.update(color="tab:red")
        drawn.append(ax.scatter(s.eigenvalues.real, s.eigenvalues.imag, **kw))
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("Re(lambda) (1/s)")
    ax.set_ylabel("Im(lambda) (rad/s)")
    ax.axvline(0.0, color="k", lw=0.6)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return PlotResult.of(ax, eigenvalues=drawn)


def eigen_convergence_plot(conv, ax=None) -> PlotResult:
    """Relative eigenvalue error (or change) against N or n, log-log, one line per eigenvalue.

    Parameters
    ----------
    conv : EigenConvergence
        From :func:`vfm_analysis.linear.analysis.eigen_convergence`.
    ax : Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artist ``lines``: one Line2D per eigenvalue.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.8))
    lines = []
    for k in range(conv.errors.shape[1]):
        lam = conv.eigenvalues[-1, k]
        order = conv.orders[k]
        if np.isfinite(order):
            tag = f"order {order:.2f}"
        elif np.nanmax(np.append(conv.errors[:, k], 0.0)) < 1e-11:
            tag = "exact to rounding"
        else:
            tag = "no asymptotic range"
        label = f"lambda {lam.real:.3g}{lam.imag:+.3g}j ({tag})"
        err = np.where(conv.errors[:, k] > 0, conv.errors[:, k], np.nan)
        lines.append(ax.loglog(conv.sizes, err, "o-", ms=4, label=label)[0])
    what = "N (intervals)" if conv.model == "fd" else "n (modes)"
    ax.set_xlabel(what)
    # The levels as plain tick labels (log-axis minor labels such as 3x10^0 crowd at small n).
    ax.set_xticks([int(n) for n in conv.sizes], [str(int(n)) for n in conv.sizes])
    ax.xaxis.set_minor_formatter(NullFormatter())
    if conv.error_kind == "exact":
        ax.set_ylabel("|lambda - exact| / |exact|")
    else:
        ax.set_ylabel("|lambda_l - lambda_(l+1)| / |lambda_(l+1)|")
    ax.set_title(f"{conv.case}, {conv.model}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="x-small")
    return PlotResult.of(ax, lines=lines)


def response_distance_plot(distances, ax=None) -> PlotResult:
    """Relative distance of modal to FD frequency responses against n.

    Parameters
    ----------
    distances : sequence of ResponseDistance
        From :func:`vfm_analysis.linear.analysis.response_distance`.
    ax : Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artist ``lines``: one Line2D per distance.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.8))
    lines = []
    for d in distances:
        lines.append(ax.semilogy(d.modes, d.distance, "o-", ms=4,
                                 label=f"{d.case}: {d.input} -> {d.output}")[0])
    if distances:
        ax.set_title(f"modal vs FD (N={distances[0].intervals}), "
                     f"{distances[0].omega[0]:.3g}-{distances[0].omega[-1]:.3g} rad/s")
    ax.set_xlabel("n (modes)")
    ax.set_ylabel("||H_modal - H_fd|| / ||H_fd||")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="x-small")
    return PlotResult.of(ax, lines=lines)


def cross_validation(cv, axes=None) -> PlotResult:
    """Nonlinear and linear step responses of theta, r, w_L, one panel each.

    Parameters
    ----------
    cv : CrossValidation
        The nonlinear, LTI and LTV step responses to draw.
    axes : sequence of three Axes, optional
        The panels of theta, r and w_L (default a new three-row figure).

    Returns
    -------
    PlotResult
        Artists ``theta``, ``r``, ``w_L``: each ``[Line2D nonlinear, Line2D LTI, Line2D LTV]``.
    """
    if axes is None:
        _, axes = plt.subplots(3, 1, sharex=True, figsize=(6.4, 7.2))
    out = {}
    ylabels = {"theta": "theta - theta_d0 (rad)", "r": "r - r_d0 (m)", "w_L": "w_L (m)"}
    for ax, name in zip(axes, ("theta", "r", "w_L")):
        out[name] = [
            ax.plot(cv.t, cv.nonlinear[name], "k-", lw=1.8, label="nonlinear FD")[0],
            ax.plot(cv.t, cv.lti[name], "--", color="tab:orange", lw=1.2,
                    label=f"LTI, lambda_inf ({100 * cv.errors_lti[name]:.2g} %)")[0],
            ax.plot(cv.t, cv.ltv[name], ":", color="tab:blue", lw=1.6,
                    label=f"LTV, lambda(t) ({100 * cv.errors_ltv[name]:.2g} %)")[0],
        ]
        ax.set_ylabel(ylabels[name])
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    axes[-1].set_xlabel("Time (s)")
    axes[0].set_title(f"Case 3, step of {cv.theta_step:g} rad and {cv.r_step:g} m, N={cv.intervals}")
    return PlotResult.of(tuple(axes), **out)
