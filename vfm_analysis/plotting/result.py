"""The one return type of every plot function: :class:`PlotResult`.

Like python-control's ``ControlPlot``, a plot function returns the figure,
the axes it drew on and its artists by name, whatever it drew.

Examples
--------
>>> import matplotlib.pyplot as plt
>>> fig, ax = plt.subplots()
>>> (line,) = ax.plot([0, 1], [0, 1])
>>> drawn = PlotResult.of(ax, line=line)
>>> drawn.figure is fig, drawn["line"] is line, drawn.axes == (ax,)
(True, True, True)
>>> plt.close(fig)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["PlotResult"]


@dataclass(frozen=True)
class PlotResult:
    """What a plot function drew.

    Parameters
    ----------
    figure : matplotlib.figure.Figure
        The figure drawn into.
    axes : tuple of matplotlib.axes.Axes
        The axes drawn on, in the order of the function's panels.
    artists : mapping of str to artist, list of artists or None
        The artists by name (each function's docstring lists its names);
        ``result[name]`` is ``result.artists[name]``.
    """

    figure: Any
    axes: tuple
    artists: Mapping[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str):
        return self.artists[name]

    @classmethod
    def of(cls, axes, **artists) -> PlotResult:
        """A result for one axes or a sequence of axes (the figure is that of the first).

        Parameters
        ----------
        axes : matplotlib.axes.Axes or sequence of Axes
            The axes drawn on.
        **artists
            The artists by name.

        Returns
        -------
        PlotResult
            The figure of the first axes, the axes as a tuple and the artists.
        """
        axes = tuple(axes) if isinstance(axes, (list, tuple)) else (axes,)
        return cls(axes[0].figure, axes, dict(artists))
