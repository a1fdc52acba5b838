"""Plots of simulated trajectories: time histories, funnels, 3-D surfaces.

Each function draws on ``ax`` (a new figure when ``None``) and returns a
:class:`~vfm_analysis.plotting.result.PlotResult`. Times are in s, lengths in m, angles in rad, as in the data given.

Examples
--------
>>> import numpy as np
>>> from vfm_analysis.plotting import tracking, funnel, surface
>>> t = np.linspace(0.0, 4.0, 81)
>>> drawn = tracking(t, 0.2 * (1 - np.exp(-t)), 0.2, label="Angle tracking",
...                  desired_label="Desired angle", ylabel="Angle tracking (rad)")
>>> drawn["signal"].get_label(), drawn["desired"].get_label()
('Angle tracking', 'Desired angle')
>>> lam = 0.4 * np.exp(-t) + 0.01
>>> drawn = funnel(t, 0.3 * np.exp(-2 * t), lam, name="e_1", zoom=(3.0, 4.0))
>>> sorted(drawn.artists)
['error', 'inset', 'lower', 'upper']
>>> x = np.linspace(0.0, 0.6, 11)
>>> drawn = surface(t, x, np.outer(np.sin(t), x), zlabel="Deflection (m)")
>>> drawn.axes[0].name
'3d'
"""

from __future__ import annotations

import re

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FuncFormatter, MaxNLocator

from vfm_analysis.plotting.result import PlotResult

__all__ = ["tracking", "funnel", "surface", "signal", "trajectory_plot", "case_label", "scaled_unit",
           "mark_stop"]

_TIME = "Time (s)"

_CASE_LABELS = {
    "open": "Case 1: no control",
    "pid": "Case 2: PID control",
    "proposed": "Case 3: proposed control",
}


def case_label(case: str) -> str:
    """Panel title for a case name (``open``, ``pid``, ``proposed``).

    Parameters
    ----------
    case : {"open", "pid", "proposed"}
        The run's case.

    Returns
    -------
    str
        The title the paper's figures give that case.

    Raises
    ------
    ValueError
        On an unknown case.
    """
    if case not in _CASE_LABELS:
        raise ValueError(f"unknown case {case!r}; allowed: {', '.join(_CASE_LABELS)}")
    return _CASE_LABELS[case]


_UNIT = re.compile(r"\(([^()]*)\)[\s|]*$")  # the last parenthesis, also in "|final e3 (m)|"


def scaled_unit(label: str, *values) -> tuple[float, str]:
    """A factor and label that show small or large data in scaled units, not with an offset multiplier.

    The unit is the last parenthesis of ``label`` (followed at most by
    spaces or ``|``); data whose peak is below
    0.01 of it are shown in milli- (below 1e-5: micro-) units, data above
    1e4 in kilo-units. Returns ``(factor, label)``; multiply the data by
    ``factor``.

    Parameters
    ----------
    label : str
        Axis label ending with its unit in parentheses, e.g. ``"w_L (m)"``.
    *values : array_like
        The data to be drawn in that unit (non-finite values ignored).

    Returns
    -------
    factor : float
        1, 1e3, 1e6 or 1e-3.
    label : str
        The label with the prefixed unit (unchanged when the factor is 1).

    Examples
    --------
    >>> scaled_unit("Boundary deflection (m)", [0.0, -8e-4])
    (1000.0, 'Boundary deflection (mm)')
    >>> scaled_unit("Angle tracking (rad)", [0.2])
    (1.0, 'Angle tracking (rad)')
    >>> scaled_unit("|final e3 (m)|", [1.4e-4, 1.6e-4])
    (1000.0, '|final e3 (mm)|')
    """
    match = _UNIT.search(label)
    finite = [np.abs(np.asarray(v, dtype=float)) for v in values]
    finite = [a[np.isfinite(a)] for a in finite]
    peak = max((float(a.max()) for a in finite if a.size), default=0.0)
    if match is None or peak == 0.0 or 1e-2 <= peak < 1e4:
        return 1.0, label
    factor, prefix = (1e6, "µ") if peak < 1e-5 else (1e3, "m") if peak < 1e-2 else (1e-3, "k")
    unit = match.group(1)
    return factor, label[: match.start(1)] + prefix + unit + label[match.end(1):]


def mark_stop(ax, stop_time: float, status: str, *, title: bool = True) -> None:
    """Mark where a run stopped early: a vertical line at ``stop_time`` [s] and (``title``) the reason in the title.

    For a 3-D axes only the title says it.

    Parameters
    ----------
    ax : matplotlib Axes
        The panel.
    stop_time : float
        Time the run stopped [s].
    status : str
        Why it stopped (the run's status, e.g. ``diverged``).
    title : bool, optional
        Add the reason to the panel's title (default True).
    """
    reason = status.replace("_", " ")
    if getattr(ax, "name", "") != "3d":
        ax.axvline(stop_time, color="k", ls=":", lw=1.2)
    if not title:
        return
    title = ax.get_title()
    ax.set_title(f"{title}\nstopped at t = {stop_time:.3g} s: {reason}" if title else
                 f"stopped at t = {stop_time:.3g} s: {reason}", fontsize="medium", color="firebrick")


def _axes(ax, projection=None):
    if ax is None:
        fig = plt.figure()
        ax = fig.add_subplot(projection=projection)
    return ax


def tracking(t, y, desired, *, label: str, desired_label: str, ylabel: str, ax=None) -> PlotResult:
    """A signal and its set point against time (the paper's tracking panels).

    Parameters
    ----------
    t : array (S,)
        Time [s].
    y : array (S,)
        The signal, in the units of ``ylabel``.
    desired : float or array (S,)
        The set point (drawn dashed).
    label, desired_label, ylabel : str
        Legend entries and the y-axis label (with units).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artists ``signal`` and ``desired`` (Line2D).
    """
    ax = _axes(ax)
    t = np.asarray(t)
    desired = np.broadcast_to(np.asarray(desired, dtype=float), t.shape)
    factor, ylabel = scaled_unit(ylabel, y, desired)
    line = ax.plot(t, factor * np.asarray(y), "b-", lw=1.2, label=label)[0]
    ref = ax.plot(t, factor * desired, "r--", lw=1.2, label=desired_label)[0]
    ax.set_xlabel(_TIME)
    ax.set_ylabel(ylabel)
    ax.set_xlim(t[0], t[-1])
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return PlotResult.of(ax, signal=line, desired=ref)


def signal(t, y, *, ylabel: str, label: str | None = None, ax=None) -> PlotResult:
    """One signal against time (the paper's control-input panels); artist ``signal`` (Line2D).

    Parameters
    ----------
    t : array (S,)
        Time [s].
    y : array (S,)
        The signal, in the units of ``ylabel``.
    ylabel : str
        The y-axis label, with units (rescaled by :func:`scaled_unit`).
    label : str, optional
        Legend entry (no legend without it).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artist ``signal`` (Line2D).
    """
    ax = _axes(ax)
    t = np.asarray(t)
    factor, ylabel = scaled_unit(ylabel, y)
    line = ax.plot(t, factor * np.asarray(y), "b-", lw=1.2, label=label)[0]
    ax.set_xlabel(_TIME)
    ax.set_ylabel(ylabel)
    ax.set_xlim(t[0], t[-1])
    ax.grid(True, alpha=0.3)
    if label:
        ax.legend(loc="best", fontsize="small")
    return PlotResult.of(ax, signal=line)


def funnel(t, e, lam, *, name: str, ylabel: str | None = None, error_label: str | None = None,
           bound_label: str | None = None, zoom: tuple[float, float] | None = None, ax=None) -> PlotResult:
    """An error with its prescribed-performance funnel +/- lambda(t) (Figs. 12-14).

    Parameters
    ----------
    t, e, lam : arrays (S,)
        Time [s], the error and its bound lambda(t) (same units).
    name : str
        Index name used in default labels, e.g. ``"e_1"`` gives ``$e_1(t)$``.
    ylabel, error_label, bound_label : str, optional
        Axis label and legend entries.
    zoom : (t0, t1), optional
        Add an inset magnifying the window t0 <= t <= t1 (as the paper's
        Figs. 12(b)-14(b)).
    ax : matplotlib Axes, optional
        Axes to draw on (default a new figure).

    Returns
    -------
    PlotResult
        Artists ``error``, ``upper``, ``lower`` (Line2D) and ``inset`` (Axes or None).
    """
    ax = _axes(ax)
    t = np.asarray(t)
    error_label = error_label or f"${name}(t)$"
    index = name.split("_")[-1]
    bound_label = bound_label or rf"$\pm\lambda_{index}(t)$"
    factor, ylabel = scaled_unit(ylabel, e, lam) if ylabel else (1.0, None)
    e = factor * np.asarray(e, dtype=float)
    lam = factor * np.asarray(lam, dtype=float)
    drawn = {
        "error": ax.plot(t, e, "b-", lw=1.2, label=error_label)[0],
        "upper": ax.plot(t, lam, "r--", lw=1.2, label=bound_label)[0],
        "lower": ax.plot(t, -lam, "r--", lw=1.2)[0],
        "inset": None,
    }
    ax.set_xlabel(_TIME)
    ax.set_ylabel(ylabel or f"${name}$")
    ax.set_xlim(t[0], t[-1])
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    if zoom is not None:
        t0, t1 = zoom
        inside = (t >= t0) & (t <= t1)
        if np.count_nonzero(inside) >= 2:
            inset = ax.inset_axes([0.45, 0.12, 0.5, 0.35])
            inset.plot(t[inside], np.asarray(e)[inside], "b-", lw=1.0)
            inset.plot(t[inside], np.asarray(lam)[inside], "r--", lw=1.0)
            inset.plot(t[inside], -np.asarray(lam)[inside], "r--", lw=1.0)
            inset.set_xlim(t0, t1)
            inset.tick_params(labelsize="x-small")
            # Plain tick labels in the units of the main axes: an offset text ("1e-5") would sit on the
            # main axes' curves above the inset.
            inset.yaxis.set_major_formatter(FuncFormatter(_plain))
            inset.xaxis.set_major_locator(MaxNLocator(4))
            drawn["inset"] = inset
    return PlotResult.of(ax, **drawn)


def _plain(value, _position=None) -> str:
    """A tick label without offset or float noise: 0.0004, -2e-05, 3."""
    return f"{round(value, 12):.3g}"


def surface(t, x, z, *, zlabel: str, title: str | None = None, rows: int = 400, ax=None,
            colorbar: bool = True) -> PlotResult:
    """A field z(x, t) as a 3-D surface over x [m] and time [s] (Figs. 3, 4, 10, 11, 18).

    Parameters
    ----------
    t : array (S,)
        Time [s].
    x : array (P,)
        Positions on the link [m].
    z : array (S, P)
        The field, in the units of ``zlabel``.
    zlabel : str
        Label of the vertical axis, with units.
    title : str, optional
        Title of the panel.
    rows : int
        Largest number of time rows drawn (matplotlib samples the rows evenly).
    ax : Axes3D, optional
        A ``projection="3d"`` axes; a new one when ``None``.
    colorbar : bool
        Add a colour bar of z next to the axes.

    Returns
    -------
    PlotResult
        Artists ``surface`` (Poly3DCollection, unshaded: its faces are the
        colour bar's colours), ``mesh_lines`` (Line3DCollection, the shape at
        about 16 times) and ``colorbar``.
    """
    ax = _axes(ax, projection="3d")
    if getattr(ax, "name", "") != "3d":
        raise ValueError("surface() needs a 3-D axes (projection='3d')")
    t = np.asarray(t)
    x = np.asarray(x)
    z = np.asarray(z)
    if z.shape != (t.size, x.size):
        raise ValueError(f"z has shape {z.shape}, expected (len(t), len(x)) = ({t.size}, {x.size})")
    factor, zlabel = scaled_unit(zlabel, z)
    X, T = np.meshgrid(x, t)
    # Faces in the colour bar's colours: no light-source shading (which darkened a surface facing away from
    # the light nearly to black, Fig. 18) and no black edge on each of the ~400 rows (which covered the faces);
    # the link's shape at about 16 times (thin lines along x) shows the form instead.
    mesh = ax.plot_surface(X, T, factor * z, cmap="viridis", rcount=min(rows, t.size), ccount=x.size,
                           linewidth=0, edgecolor="none", antialiased=False, shade=False)
    lines = ax.plot_wireframe(X, T, factor * z, rcount=min(16, t.size), ccount=0, color="k", linewidth=0.3,
                              alpha=0.6)
    ax.set_xlabel("x (m)", labelpad=6)
    ax.set_ylabel(_TIME, labelpad=14)
    ax.set_zlabel(zlabel, labelpad=14)  # clear of the tick labels
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(t[0], t[-1])
    # Few ticks on the foreshortened axes (time recedes along the view), plain z tick labels.
    ax.xaxis.set_major_locator(MaxNLocator(4, prune="lower"))  # x = 0 is the corner shared with t = 0
    ax.yaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
    ax.zaxis.set_major_locator(MaxNLocator(6))
    ax.zaxis.set_major_formatter(FuncFormatter(_plain))
    ax.view_init(elev=25, azim=-120)  # time receding to the left, x towards the tip on the right
    if title:
        ax.set_title(title, fontsize="medium")
    artists = {"surface": mesh, "mesh_lines": lines}
    if colorbar:
        bar = ax.figure.colorbar(mesh, ax=ax, shrink=0.6, pad=0.12, location="right")
        bar.set_label(zlabel)
        bar.formatter = FuncFormatter(_plain)
        bar.update_ticks()
        artists["colorbar"] = bar
    return PlotResult.of(ax, **artists)


#: The panels of :func:`trajectory_plot`: (array of ``result.arrays()``, y label with units), outputs then inputs.
_TRAJECTORY_PANELS = (
    ("theta", "Joint angle θ (rad)"), ("r", "Vehicle position r (m)"), ("w_L", "Tip deflection w(L) (m)"),
    ("tau", "Joint torque τ (N m)"), ("u_m", "Vehicle force u_m (N)"), ("u_L", "Tip force u_L (N)"),
)


def trajectory_plot(result, *, axes=None) -> PlotResult:
    """A run's outputs (theta, r, w_L) and inputs (tau, u_m, u_L) against time, one panel each.

    What ``SimulationResult.plot()`` draws, as python-control's
    ``TimeResponseData.plot`` draws outputs and inputs: the outputs in the
    left column, the inputs in the right; a run that stopped early is
    marked where it stopped (:func:`mark_stop`).

    Parameters
    ----------
    result : SimulationResult
        The run (anything with ``arrays()``, ``case``, ``status`` and
        ``stop_time``, e.g. a run read back by ``SimulationResult.load``).
    axes : sequence of 6 matplotlib Axes, optional
        The panels theta, r, w_L, tau, u_m, u_L (default a new figure of
        3 x 2 panels).

    Returns
    -------
    PlotResult
        Artists ``theta``, ``r``, ``w_L``, ``tau``, ``u_m``, ``u_L`` (Line2D).

    Examples
    --------
    >>> from vfm_analysis import simulate, paper
    >>> drawn = simulate("pid", paper(), t_end=0.01).plot()
    >>> sorted(drawn.artists), len(drawn.axes)
    (['r', 'tau', 'theta', 'u_L', 'u_m', 'w_L'], 6)
    """
    if axes is None:
        fig, grid = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
        axes = [grid[i, 0] for i in range(3)] + [grid[i, 1] for i in range(3)]
    axes = list(axes)
    if len(axes) != len(_TRAJECTORY_PANELS):
        raise ValueError(f"axes must hold {len(_TRAJECTORY_PANELS)} axes (theta, r, w_L, tau, u_m, u_L), "
                         f"got {len(axes)}")
    arrays = result.arrays()
    drawn = {}
    for ax, (name, ylabel) in zip(axes, _TRAJECTORY_PANELS):
        drawn[name] = signal(arrays["t"], arrays[name], ylabel=ylabel, ax=ax)["signal"]
        if result.status != "completed" and result.stop_time is not None:
            mark_stop(ax, result.stop_time, result.status, title=False)
    axes[0].set_title(_CASE_LABELS.get(result.case, f"Controller {result.case}"), fontsize="medium")
    if result.status != "completed" and result.stop_time is not None:
        mark_stop(axes[0], result.stop_time, result.status)
    axes[0].figure.align_ylabels(axes)
    return PlotResult.of(axes, **drawn)
