"""``vfm_analysis.sweep``: the stable name of :mod:`vfm_analysis.studies.sweep`.

Importing this module gives the sweep module itself (``read_table``,
``load_spec``, ``run``, ...), so that scripts written against the flat layout
keep working: ``vfm_analysis.sweep.read_table(path).to_pandas()``.
"""

import sys

from vfm_analysis.studies import sweep as _sweep

sys.modules[__name__] = _sweep
