"""Every matplotlib call of the package lives in this subpackage.

Plot functions take ``ax=None`` (or ``fig=None``) and return what they drew;
they compute nothing that is not already in the data they are given.
"""

from vfm_analysis.plotting.linear import *  # noqa: F401,F403
from vfm_analysis.plotting.performance import *  # noqa: F401,F403
from vfm_analysis.plotting.simulation import *  # noqa: F401,F403
from vfm_analysis.plotting.sweep import *  # noqa: F401,F403
from vfm_analysis.plotting.spillover import *  # noqa: F401,F403
