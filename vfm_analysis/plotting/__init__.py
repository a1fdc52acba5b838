"""Every matplotlib call of the package lives in this subpackage.

Plot functions take ``ax=None`` (or ``fig=None``) and return what they drew;
they compute nothing that is not already in the data they are given.
"""

import matplotlib

matplotlib.use("Agg")  # headless by default; an interactive user can switch back

from .linear import *  # noqa: E402,F401,F403
from .simulation import *  # noqa: E402,F401,F403
from .sweep import *  # noqa: E402,F401,F403
from .spillover import *  # noqa: E402,F401,F403
