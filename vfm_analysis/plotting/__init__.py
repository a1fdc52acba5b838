"""Every matplotlib call of the package lives in this subpackage.

Plot functions take ``ax=None`` (or ``axes=None``, ``fig=None``) and return a
:class:`~vfm_analysis.plotting.result.PlotResult` (figure, axes, artists by
name); they compute nothing that is not already in the data they are given
and write no files (saving is :mod:`vfm_analysis.reporting.figures`).
"""

from vfm_analysis.plotting.hardware import *  # noqa: F401,F403
from vfm_analysis.plotting.linear import *  # noqa: F401,F403
from vfm_analysis.plotting.performance import *  # noqa: F401,F403
from vfm_analysis.plotting.result import PlotResult  # noqa: F401
from vfm_analysis.plotting.simulation import *  # noqa: F401,F403
from vfm_analysis.plotting.spillover import *  # noqa: F401,F403
from vfm_analysis.plotting.sweep import *  # noqa: F401,F403
