"""The paper's Figs. 3-18 drawn from simulation results.

Figs. 3-6 show Case 1 (no control); Figs. 7-18 show Case 2 (PID, panel (a))
and Case 3 (proposed control, panel (b)) side by side, with the paper's
quantities, layouts and legends. A result is anything with ``arrays()``
(the ``result.npz`` names) and ``params``: a :class:`SimulationResult` or a
:class:`vfm_analysis.results.files.StoredResult`.

Given only some cases, a figure shows the panels of those cases (this is
what ``vfm simulate --plot`` draws for one run).

Examples
--------
>>> from vfm_analysis import simulate, paper
>>> from vfm_analysis.plotting.paper import draw, numbers_for
>>> res = simulate("proposed", paper(), t_end=0.05)
>>> numbers_for("proposed")[:3]
(7, 8, 9)
>>> drawn = draw(12, {"proposed": res})
>>> [ax.get_title() for ax in drawn.axes if ax.get_title()]
['(b) Case 3: proposed control']
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping

import numpy as np

from vfm_analysis.plotting.result import PlotResult
from vfm_analysis.plotting.simulation import case_label, funnel, mark_stop, signal, surface, tracking

__all__ = ["FIGURE_NUMBERS", "CAPTIONS", "FIGURE_CASES", "numbers_for", "draw", "draw_figures", "file_name"]

#: The paper's simulation figures.
FIGURE_NUMBERS = tuple(range(3, 19))

#: The paper's captions.
CAPTIONS = {
    3: "The elastic deflection of the flexible manipulator without control.",
    4: "The speed of the elastic deflection of the flexible manipulator without control.",
    5: "The angular position and speed of the joint without control.",
    6: "The position and speed of the vehicle without control.",
    7: "The angular position and speed of the joint.",
    8: "The position and speed of the vehicle.",
    9: "The elastic deflection and speed of the elastic deflection at the end of the flexible manipulator.",
    10: "The elastic deflection of the flexible manipulator.",
    11: "The speed of the elastic deflection of the flexible manipulator.",
    12: "The tracking error of the joint.",
    13: "The tracking error of the vehicle.",
    14: "The error of the boundary deflection of the flexible manipulator.",
    15: "Control input tau(t).",
    16: "Control input u_m(t).",
    17: "Boundary control input u_L(t).",
    18: "Distributed control voltage v(x,t).",
}

#: The cases shown by each figure, in panel order.
FIGURE_CASES = {n: ("open",) if n <= 6 else ("pid", "proposed") for n in FIGURE_NUMBERS}

_PANEL_LETTER = {"pid": "(a) ", "proposed": "(b) ", "open": ""}

_SPEED = r"(m s$^{-1}$)"
_RATE = r"(rad s$^{-1}$)"

# (kind, array, labels...) of every figure; the kinds are drawn by _draw_panel.
_CONTENT = {
    "w_surface": ("surface", "w", "Deflection (m)", "Elastic deflection of the flexible manipulator"),
    "w_t_surface": ("surface", "w_t", f"Speed of deflection {_SPEED}",
                    "Speed of elastic deflection of the flexible manipulator"),
    "v_surface": ("surface", "v", "Distributed control voltage v(x,t) (V)", None),
}
_FIGURE_KIND = {
    3: "w_surface", 4: "w_t_surface", 5: "joint", 6: "vehicle", 7: "joint", 8: "vehicle", 9: "tip",
    10: "w_surface", 11: "w_t_surface", 12: "e1", 13: "e2", 14: "e3", 15: "tau", 16: "u_m", 17: "u_L",
    18: "v_surface",
}
_TWO_ROWS = ("joint", "vehicle", "tip")


def numbers_for(case: str) -> tuple[int, ...]:
    """The figure numbers that show ``case`` (``open``: 3-6, ``pid``/``proposed``: 7-18).

    Parameters
    ----------
    case : {"open", "pid", "proposed"}
        The run's case.

    Returns
    -------
    tuple of int
        The paper's figure numbers, increasing.

    Raises
    ------
    ValueError
        On an unknown case.
    """
    numbers = tuple(n for n in FIGURE_NUMBERS if case in FIGURE_CASES[n])
    if not numbers:
        raise ValueError(f"unknown case {case!r}; allowed: open, pid, proposed")
    return numbers


def file_name(number: int) -> str:
    """``fig03.png`` ... ``fig18.png``.

    Parameters
    ----------
    number : int
        The paper's figure number.

    Returns
    -------
    str
        The file name of that figure.
    """
    return f"fig{number:02d}.png"


def _check_number(number) -> int:
    if isinstance(number, bool) or not isinstance(number, (int, np.integer)) or number not in FIGURE_NUMBERS:
        raise ValueError(f"figure number {number!r} is not one of the paper's Figs. 3-18")
    return int(number)


def draw(number: int, results: Mapping[str, object], *, fig=None) -> PlotResult:
    """Draw the paper's Fig. ``number`` from ``results`` (case name -> result).

    Parameters
    ----------
    number : int
        3 ... 18.
    results : mapping
        ``{"open": ..., "pid": ..., "proposed": ...}``; cases the figure does
        not show are ignored, missing ones leave out their panel.
    fig : matplotlib Figure, optional
        Drawn into (cleared first); a new one when ``None``.

    Returns
    -------
    PlotResult
        The figure and all its axes (panels, insets); no named artists.

    Raises
    ------
    ValueError
        For a number outside 3-18 or when none of the figure's cases is given.
    """
    import matplotlib.pyplot as plt

    number = _check_number(number)
    cases = [c for c in FIGURE_CASES[number] if c in results]
    if not cases:
        raise ValueError(
            f"Fig. {number} shows case(s) {', '.join(FIGURE_CASES[number])}; got only {', '.join(results) or 'none'}"
        )
    kind = _FIGURE_KIND[number]
    rows = 2 if kind in _TWO_ROWS else 1
    width = 6.4 * len(cases)
    height = 7.0 if rows == 2 else 5.0
    if fig is None:
        fig = plt.figure(figsize=(width, height))
    else:
        fig.clear()
        fig.set_size_inches(width, height)
    for col, case in enumerate(cases):
        res = results[case]
        data = res.arrays()
        setpoint = res.params.setpoint
        title = f"{_PANEL_LETTER[case] if len(FIGURE_CASES[number]) > 1 else ''}{case_label(case)}"
        if kind.endswith("_surface"):
            _, key, zlabel, heading = _CONTENT[kind]
            ax = fig.add_subplot(1, len(cases), col + 1, projection="3d")
            surface(data["t"], data["x"], data[key], zlabel=zlabel, ax=ax,
                    title=f"{heading}\n{title}" if heading else title)
            panels = [ax]
        elif rows == 2:
            top = fig.add_subplot(2, len(cases), col + 1)
            bottom = fig.add_subplot(2, len(cases), len(cases) + col + 1)
            _two_row_panel(kind, data, setpoint, top, bottom)
            top.set_title(title)
            panels = [top, bottom]
        else:
            ax = fig.add_subplot(1, len(cases), col + 1)
            _single_panel(kind, case, data, ax)
            ax.set_title(title)
            panels = [ax]
        status, stop_time = _stop(res)
        if status != "completed" and stop_time is not None:
            for i, ax in enumerate(panels):
                mark_stop(ax, stop_time, status, title=i == 0)
    # Wrapped to the figure's width (about 13 characters per inch at the medium font): a one-panel
    # figure is too narrow for the longest captions on one line.
    caption = textwrap.fill(f"Fig. {number}. {CAPTIONS[number]}", width=int(13 * width))
    fig.suptitle(caption, fontsize="medium")
    if kind.endswith("_surface"):
        # tight_layout does not see the 3-D axes' labels: room set by hand for the z label on the
        # left, the two-line titles on top and the colour bar on the right.
        fig.subplots_adjust(left=0.8 / width, right=1 - 0.4 / width, bottom=0.03, top=0.82, wspace=0.3)
    else:
        fig.tight_layout()
    return PlotResult(fig, tuple(fig.axes))


def _stop(res) -> tuple[str, float | None]:
    """Status and stop time of a result (a SimulationResult or a StoredResult)."""
    status = getattr(res, "status", "completed")
    stop = getattr(res, "stop_time", None)
    if stop is None and hasattr(res, "summary") and isinstance(res.summary, dict):
        stop = res.summary.get("stop_time")
    return status, stop


def _two_row_panel(kind, data, setpoint, top, bottom):
    t = data["t"]
    if kind == "joint":
        tracking(t, data["theta"], setpoint.theta_d, label="Angle tracking", desired_label="Desired angle",
                 ylabel="Angle tracking (rad)", ax=top)
        tracking(t, data["theta_t"], 0.0, label="Angle speed tracking", desired_label="Desired angle speed",
                 ylabel=f"Angle speed tracking {_RATE}", ax=bottom)
    elif kind == "vehicle":
        tracking(t, data["r"], setpoint.r_d, label="Position tracking", desired_label="Desired position",
                 ylabel="Vehicle tracking (m)", ax=top)
        tracking(t, data["r_t"], 0.0, label="Vehicle speed tracking", desired_label="Desired vehicle speed",
                 ylabel=f"Vehicle speed tracking {_SPEED}", ax=bottom)
    else:  # tip
        tracking(t, data["w"][:, -1], 0.0, label="Boundary deflection", desired_label="Desired boundary deflection",
                 ylabel="Boundary deflection (m)", ax=top)
        tracking(t, data["w_t"][:, -1], 0.0, label="Speed of boundary deflection",
                 desired_label="Desired speed of boundary deflection",
                 ylabel=f"Speed of boundary deflection {_SPEED}", ax=bottom)


def _single_panel(kind, case, data, ax):
    t = data["t"]
    if kind in ("e1", "e2", "e3"):
        i = kind[1]
        ylabel = {"1": "Tracking error of joint (rad)", "2": "Tracking error of vehicle (m)",
                  "3": "Boundary deflection error (m)"}[i]
        error_label = "$w(L,t)$" if i == "3" else None
        # The paper magnifies the last instants of Case 3 (Figs. 12(b)-14(b)).
        zoom = (t[-1] - 0.1, t[-1]) if case == "proposed" and t[-1] > 0.2 else None
        funnel(t, data[kind], data[f"lambda{i}"], name=f"e_{i}", ylabel=ylabel, error_label=error_label,
               zoom=zoom, ax=ax)
    else:
        ylabel = {"tau": r"Control input $\tau(t)$ (N m)", "u_m": "Control input $u_m(t)$ (N)",
                  "u_L": "Boundary control input $u_L(t)$ (N)"}[kind]
        signal(t, data[kind], ylabel=ylabel, ax=ax)


def draw_figures(results: Mapping[str, object], *, numbers=None, progress: bool = False):
    """Draw several of the paper's figures one after the other, with their file names (``figNN.png``).

    Parameters
    ----------
    results : mapping
        Case name -> result, as for :func:`draw`.
    numbers : iterable of int, optional
        Figures to draw; default: every figure that shows one of the given cases.
    progress : bool
        Show a progress bar (tqdm, on stderr) over the figures.

    Yields
    ------
    (str, PlotResult)
        In figure order, each drawn when asked for (so that a saver can close
        it before the next): :func:`vfm_analysis.reporting.figures.save_figures`.
    """
    if numbers is None:
        numbers = [n for n in FIGURE_NUMBERS if any(c in results for c in FIGURE_CASES[n])]
    from tqdm import tqdm

    for number in tqdm(list(numbers), desc="figures", unit="fig", disable=not progress, leave=False,
                       mininterval=0):
        yield file_name(number), draw(number, results)
