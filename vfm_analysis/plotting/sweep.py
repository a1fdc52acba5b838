"""Plots of parameter sweeps and Monte Carlo studies.

Each function draws on ``ax`` (a new figure when ``None``) and returns a
:class:`~vfm_analysis.plotting.result.PlotResult`; :func:`standard_figures`
draws the standard set of a stored sweep
(:class:`vfm_analysis.studies.sweep.Sweep`), by file name; saving them is
:func:`vfm_analysis.reporting.figures.save_figures`.

Examples
--------
>>> import numpy as np
>>> from vfm_analysis.plotting import metric_line, metric_heatmap, metric_histogram, funnel_share
>>> drawn = metric_line([20.0, 40.0, 60.0], [1.2, 0.9, 0.8], xlabel="proposed.kp1", ylabel="settling time (s)")
>>> drawn["line"].get_xdata().tolist()
[20.0, 40.0, 60.0]
>>> drawn = metric_heatmap([1.0, 2.0], [10.0, 20.0, 30.0], np.arange(6.0).reshape(2, 3),
...                       xlabel="a", ylabel="b", zlabel="z")
>>> drawn["mesh"].get_array().shape
(3, 2)
>>> drawn = metric_histogram([0.1, 0.2, np.nan, 0.25], xlabel="x", bins=4)
>>> len(drawn["patches"])
1
>>> drawn = funnel_share({"Case 3": {"e1": 1.0, "e2": 1.0, "e3": 0.9, "all": 0.9}})
>>> [round(float(b.get_height()), 2) for b in drawn["bars"][0]]
[1.0, 1.0, 0.9, 0.9]
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from vfm_analysis.plotting.result import PlotResult
from vfm_analysis.plotting.simulation import scaled_unit

__all__ = ["metric_line", "metric_heatmap", "metric_histogram", "funnel_share", "standard_figures"]

_SHARE_KEYS = ("e1", "e2", "e3", "all")


def _axes(ax):
    if ax is None:
        ax = plt.figure().add_subplot()
    return ax


def metric_line(x, y, *, xlabel: str, ylabel: str, label: str | None = None, band=None, ax=None) -> PlotResult:
    """A metric against one parameter, optionally with a shaded range.

    Parameters
    ----------
    x, y : arrays (P,)
        Parameter values and the metric (in the units of the labels).
    xlabel, ylabel : str
        Axis labels with units.
    label : str, optional
        Legend entry.
    band : (low, high) arrays (P,), optional
        A range drawn shaded around the line (e.g. min and max over the
        other parameters of a grid).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artists ``line`` (Line2D) and ``band`` (PolyCollection or None).
    """
    ax = _axes(ax)
    line = ax.plot(x, y, "o-", lw=1.2, ms=3, label=label)[0]
    shade = None
    if band is not None:
        shade = ax.fill_between(x, band[0], band[1], color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if label:
        ax.legend(loc="best", fontsize="small")
    return PlotResult.of(ax, line=line, band=shade)


def metric_heatmap(x, y, z, *, xlabel: str, ylabel: str, zlabel: str, ax=None) -> PlotResult:
    """A metric over two parameters as a heat map (cells centred on the grid values).

    Parameters
    ----------
    x : array (P,)
        Values of the first parameter (horizontal axis).
    y : array (Q,)
        Values of the second parameter (vertical axis).
    z : array (P, Q)
        The metric, ``z[i, j]`` at ``(x[i], y[j])``; NaN cells are blank.
    xlabel, ylabel, zlabel : str
        Labels with units (``zlabel`` on the colour bar).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artists ``mesh`` (QuadMesh) and ``colorbar``.
    """
    ax = _axes(ax)
    z = np.asarray(z, dtype=float)
    if z.shape != (len(x), len(y)):
        raise ValueError(f"z has shape {z.shape}, expected (len(x), len(y)) = ({len(x)}, {len(y)})")
    mesh = ax.pcolormesh(np.asarray(x, dtype=float), np.asarray(y, dtype=float), z.T, shading="nearest",
                         cmap="viridis")
    colorbar = ax.figure.colorbar(mesh, ax=ax, label=zlabel)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    return PlotResult.of(ax, mesh=mesh, colorbar=colorbar)


def metric_histogram(values, *, xlabel: str, label: str | None = None, bins=20, logx: bool = False,
                     color=None, ax=None) -> PlotResult:
    """Histogram of a metric over the runs of a Monte Carlo study (NaN values left out).

    Parameters
    ----------
    values : array (R,)
        One value per run.
    xlabel : str
        Axis label with units.
    label : str, optional
        Legend entry (the number of runs drawn is appended).
    bins : int or array
        Number of bins or their edges (pass the same edges to compare studies).
    logx : bool
        Logarithmic axis with logarithmic bins (positive values only).
    color : matplotlib colour, optional
        Fill colour (keep one colour per study across panels).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artist ``patches``: the drawn histogram (an empty list when no value is finite);
        ``line`` (a LineCollection) instead of bars when every run has (nearly) the same value.
        The count axis has integer ticks; the legend sits above the axes, where no bar can be.
    """
    ax = _axes(ax)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of runs: 0, 5, 10, never 2.5
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if logx:
        v = v[v > 0]
    elif v.size:
        # Scaled units (mm, not 0.00072 m or an offset multiplier) on a linear axis.
        factor, xlabel = scaled_unit(xlabel, v)
        v = factor * v
        bins = bins if np.isscalar(bins) else factor * np.asarray(bins, dtype=float)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")
    ax.grid(True, alpha=0.3)
    if v.size == 0:
        if label:  # a legend entry, so that it does not cover another study's bars
            ax.plot([], [], " ", label=f"{label}: undefined in every run")
            _legend_above(ax)
        else:
            ax.text(0.5, 0.5, "undefined in every run", transform=ax.transAxes, ha="center", va="center",
                    fontsize="small")
        return PlotResult.of(ax, patches=[])
    if logx:
        ax.set_xscale("log")
    centre, spread = float(np.median(v)), float(v.max() - v.min())
    if spread <= 1e-3 * abs(centre):
        # (Nearly) one value in every run: a histogram would be one thin bar; a line as high as the
        # number of runs says it with its value (and its spread, when there is one).
        value = f"{centre:.4g}" if spread <= 1e-9 * abs(centre) else f"{centre:.4g} +/- {spread / 2:.1g}"
        line = ax.vlines(centre, 0, v.size, color=color, lw=3, alpha=0.8,
                         label=f"{label + ': ' if label else ''}{value}, all {v.size} runs")
        ax.set_ylim(bottom=0)
        _legend_above(ax)
        return PlotResult.of(ax, patches=[], line=line)
    if logx and np.isscalar(bins):
        lo, hi = v.min(), v.max()
        bins = np.geomspace(lo, hi * (1 + 1e-9), int(bins) + 1)
    _, _, patches = ax.hist(v, bins=bins, histtype="stepfilled", alpha=0.45, edgecolor="k", lw=0.6, color=color,
                            label=None if label is None else f"{label} ({v.size} runs)")
    if label:
        _legend_above(ax)
    ax.xaxis.set_major_locator(MaxNLocator(5) if not logx else ax.xaxis.get_major_locator())
    return PlotResult.of(ax, patches=list(patches) if not isinstance(patches, list) else patches)


def _legend_above(ax):
    """The axes' legend just above it (outside the bars: a legend inside covered the tallest ones)."""
    return ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), fontsize="x-small", frameon=False,
                     borderaxespad=0.1, handlelength=1.5)


def funnel_share(shares: dict, *, ax=None) -> PlotResult:
    """Share of runs whose performance funnels held, as grouped bars.

    Parameters
    ----------
    shares : dict
        ``{label: {"e1": f, "e2": f, "e3": f, "all": f}}`` with f in [0, 1]
        (see :meth:`vfm_analysis.studies.sweep.Table.funnel_share`).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artist ``bars``: one BarContainer per label.
    """
    ax = _axes(ax)
    x = np.arange(len(_SHARE_KEYS))
    width = 0.8 / max(1, len(shares))
    drawn = []
    for k, (label, share) in enumerate(shares.items()):
        heights = [share[key] for key in _SHARE_KEYS]
        bars = ax.bar(x + (k - (len(shares) - 1) / 2) * width, heights, width, label=label)
        ax.bar_label(bars, labels=[f"{100 * h:.0f} %" if math.isfinite(h) else "n/a" for h in heights],
                     fontsize="x-small")
        drawn.append(bars)
    ax.set_xticks(x, [r"$e_1$", r"$e_2$", r"$e_3$", "all three"])
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("share of runs with |e_i| < lambda_i(t) throughout")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    return PlotResult.of(ax, bars=drawn)


# ------------------------------------------------------------ standard set


def _numeric_columns(table):
    return [c for c in table.metric_columns if not c.startswith("funnel_held")]


def _panel_grid(n):
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.8 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def _finish(fig):
    fig.tight_layout()
    return PlotResult(fig, tuple(fig.axes))


def _title(sweep) -> str:
    counts = ", ".join(f"{n} {s}" for s, n in sorted(sweep.table.status_counts().items()))
    return f"{sweep.case}, {len(sweep.table)} runs ({counts or 'none yet'})"


def standard_figures(sweep) -> dict:
    """Draw the standard pictures of a stored sweep, by PNG file name.

    * ``funnel_share.png``: share of runs whose funnels held (e1, e2, e3, all);
    * grid of one parameter: ``metrics.png``, each metric against it;
    * grid of two: ``heatmap_<metric>.png`` for each metric;
    * grid of three or more: ``metrics_vs_<parameter>.png``, the mean over
      the other parameters with their min-max range;
    * Monte Carlo: ``histograms.png``, one histogram per metric.

    Parameters
    ----------
    sweep : vfm_analysis.studies.sweep.Sweep
        A sweep read with :func:`vfm_analysis.studies.sweep.load`.

    Returns
    -------
    dict of str to PlotResult
        ``{file name: drawn figure}`` in drawing order (save them with
        :func:`vfm_analysis.reporting.figures.save_figures`).
    """
    from vfm_analysis.studies.sweep import column_label

    table = sweep.table
    if len(table) == 0:
        raise ValueError(f"{sweep.path} holds no finished runs yet; nothing to plot")
    written = {}
    columns = _numeric_columns(table)

    if "funnel_held" in table.columns:
        fig, ax = plt.subplots(figsize=(6, 4))
        funnel_share({sweep.case: table.funnel_share()}, ax=ax)
        ax.set_title(_title(sweep), fontsize="small")
        written["funnel_share.png"] = _finish(fig)

    if sweep.kind == "grid":
        params = sweep.parameters
        plotted = columns + [c for c in table.metric_columns if c.startswith("funnel_held")]
        numeric = [all(isinstance(v, (int, float)) for v in values) for values in sweep.spec["grid"]]
        if len(params) == 1:
            fig, axes = _panel_grid(len(plotted))
            (values,) = sweep.spec["grid"]
            x = values if numeric[0] else np.arange(len(values))
            for ax, col in zip(axes, plotted):
                _, z = sweep.grid_array(col)
                metric_line(x, z, xlabel=column_label(params[0]), ylabel=column_label(col), ax=ax)
                if not numeric[0]:
                    ax.set_xticks(x, values)
            fig.suptitle(_title(sweep), fontsize="small")
            written["metrics.png"] = _finish(fig)
        elif len(params) == 2 and all(numeric):
            for col in plotted:
                axes_values, z = sweep.grid_array(col)
                fig, ax = plt.subplots(figsize=(5.5, 4))
                metric_heatmap(axes_values[0], axes_values[1], z, xlabel=column_label(params[0]),
                               ylabel=column_label(params[1]), zlabel=column_label(col), ax=ax)
                ax.set_title(_title(sweep), fontsize="small")
                written[f"heatmap_{col}.png"] = _finish(fig)
        else:
            for k, name in enumerate(params):
                fig, axes = _panel_grid(len(plotted))
                values = sweep.spec["grid"][k]
                x = values if numeric[k] else np.arange(len(values))
                for ax, col in zip(axes, plotted):
                    _, z = sweep.grid_array(col)
                    other = tuple(j for j in range(z.ndim) if j != k)
                    with np.errstate(all="ignore"), _quiet_nan():
                        mean = np.nanmean(z, axis=other)
                        band = (np.nanmin(z, axis=other), np.nanmax(z, axis=other))
                    metric_line(x, mean, xlabel=column_label(name), ylabel=column_label(col), band=band, ax=ax)
                    if not numeric[k]:
                        ax.set_xticks(x, values)
                fig.suptitle(_title(sweep) + "; mean and range over the other parameters", fontsize="small")
                written[f"metrics_vs_{name}.png"] = _finish(fig)
    else:
        fig, axes = _panel_grid(len(columns))
        for ax, col in zip(axes, columns):
            values = np.asarray(table[col], dtype=float)
            if col.startswith("final_"):
                magnitude = np.abs(values[np.isfinite(values)])
                # Logarithmic only when the magnitudes span decades (else the ticks crowd).
                spread = magnitude.size and magnitude.min() > 0 and magnitude.max() > 10 * magnitude.min()
                metric_histogram(np.abs(values), xlabel="|" + column_label(col) + "|", logx=bool(spread), ax=ax)
            else:
                metric_histogram(values, xlabel=column_label(col), ax=ax)
        fig.suptitle(_title(sweep), fontsize="small")
        written["histograms.png"] = _finish(fig)
    return written


class _quiet_nan:
    """Silence numpy's all-NaN slice warnings (an all-NaN slice is drawn blank)."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)
