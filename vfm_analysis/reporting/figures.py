"""Saving figures: deterministic PNG files, written atomically.

The plot functions (:mod:`vfm_analysis.plotting`) draw and return a
:class:`~vfm_analysis.plotting.result.PlotResult`; this module is where a
figure becomes a file. A PNG is written so that the same figure gives the
same bytes on every run: no ``Software`` (matplotlib version) or date
metadata, a fixed dpi and SVG hash salt (:data:`RC`). Two machines with
different FreeType or matplotlib versions can still differ in a few
anti-aliased pixels; with ``previous`` given, a file whose image differs from
the previous one in at most :data:`PIXEL_TOLERANCE` of its pixels (and by at
most one grey level in 255 elsewhere) keeps the previous bytes, so that a
committed figure does not change through rendering noise.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from vfm_analysis.results import files

__all__ = ["RC", "METADATA", "PIXEL_TOLERANCE", "save_figure", "save_figures", "same_image"]

#: Settings under which every committed figure is rendered.
RC = {"svg.hashsalt": "vfm_analysis"}

#: PNG metadata: nothing that depends on the machine or the version.
METADATA = {"Software": None}

#: Largest share of pixels that may differ for a figure to count as unchanged.
PIXEL_TOLERANCE = 1e-3


def _figure(drawn):
    return getattr(drawn, "figure", drawn)


def same_image(a: str | Path, b: str | Path, *, tolerance: float = PIXEL_TOLERANCE) -> bool:
    """Whether two PNG files show the same picture up to rendering noise.

    Parameters
    ----------
    a, b : path
        PNG files.
    tolerance : float
        Largest share of pixels allowed to differ by more than 1/255.

    Returns
    -------
    bool
        False if a file is missing, unreadable or of another size.
    """
    import matplotlib.image as mpimg

    try:
        x, y = mpimg.imread(a), mpimg.imread(b)
    except (OSError, ValueError, SyntaxError):
        return False
    if x.shape != y.shape:
        return False
    diff = np.abs(x.astype(float) - y.astype(float))
    if diff.ndim == 3:
        diff = diff.max(axis=2)
    return bool(np.mean(diff > 1.5 / 255) <= tolerance)


def save_figure(drawn, path: str | Path, *, dpi: int = 110, previous: str | Path | None = None,
                bbox_inches=None, close: bool = True) -> Path:
    """Write a figure as a PNG file, deterministically and atomically.

    Parameters
    ----------
    drawn : PlotResult or matplotlib Figure
        What to save.
    path : path
        The PNG file (its folder must exist).
    dpi : int
        Resolution [dots per inch].
    previous : path, optional
        An earlier version of the file: kept (copied) instead of the new
        rendering when :func:`same_image` finds them equal.
    bbox_inches : str, optional
        Passed to ``savefig`` (``"tight"`` to crop).
    close : bool
        Close the figure afterwards.

    Returns
    -------
    Path
        The file written.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    fig = _figure(drawn)
    path = Path(path)
    try:
        with files.atomic_file(path) as tmp, matplotlib.rc_context(RC):
            fig.savefig(tmp, dpi=dpi, format="png", metadata=METADATA, bbox_inches=bbox_inches)
            if previous is not None and Path(previous).is_file() and same_image(tmp, previous):
                shutil.copyfile(previous, tmp)
    finally:
        if close:
            plt.close(fig)
    return path


def save_figures(drawn: Mapping | Iterable, directory: str | Path, *, dpi: int = 110,
                 previous: str | Path | None = None, bbox_inches=None) -> list[Path]:
    """Save several figures by file name into ``directory`` (created), closing each.

    Parameters
    ----------
    drawn : mapping or iterable of (str, PlotResult)
        File names and figures, e.g. from
        :func:`vfm_analysis.plotting.paper.draw_figures` or
        :func:`vfm_analysis.plotting.sweep.standard_figures`.
    directory : path
        The folder written to (created if missing).
    dpi : int
        Resolution [dots per inch].
    previous : path, optional
        Folder of the earlier versions (see :func:`save_figure`).
    bbox_inches : str, optional
        Passed to ``savefig`` (``"tight"`` to crop).

    Returns
    -------
    list of Path
        The files written, in order.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    items = drawn.items() if isinstance(drawn, Mapping) else drawn
    written = []
    for name, figure in items:
        old = None if previous is None else Path(previous) / name
        written.append(save_figure(figure, directory / name, dpi=dpi, previous=old, bbox_inches=bbox_inches))
    return written
