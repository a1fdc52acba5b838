"""Report writers behind ``vfm report``.

Every module here that defines ``write(reports_dir, *, progress=True) -> Path``
contributes one Markdown report (with its PNG figures) to ``reports/``;
``vfm report`` runs them all in the order of ``ORDER`` (others after, by name).
"""

from __future__ import annotations

import importlib
import pkgutil

ORDER = ("paper", "linear", "spillover", "performance", "robustness", "hardware")
#: Modules here that serve the writers and write no report themselves.
HELPERS = ("figures",)


def writers():
    """``[(name, write_function), ...]`` of every report module.

    Returns
    -------
    list of (str, callable)
        The report modules' names and their ``write(reports_dir, ...)``, in the
        order of ``ORDER`` (the others after it, by name).
    """
    names = [m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_") and m.name not in HELPERS]
    names.sort(key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n))
    found = []
    for name in names:
        module = importlib.import_module(f"{__name__}.{name}")
        if hasattr(module, "write"):
            found.append((name, module.write))
    return found
