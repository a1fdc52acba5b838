"""Every matplotlib call of the package lives in this subpackage.

Plot functions take ``ax=None`` (or ``fig=None``) and return what they drew;
they compute nothing that is not already in the data they are given.
"""

from .linear import *  # noqa: F401,F403
from .performance import *  # noqa: F401,F403
from .simulation import *  # noqa: F401,F403
from .sweep import *  # noqa: F401,F403
from .spillover import *  # noqa: F401,F403
