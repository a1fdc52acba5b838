"""vfm_analysis: control analysis of a moving vehicle-mounted flexible manipulator.

The model and controllers are those of Xing and Liu, "PDE model-based
state-feedback control of constrained moving vehicle-mounted flexible
manipulator with prescribed performance", J. Sound Vib. (2018).

The names below are loaded on first use (PEP 562), so that ``import
vfm_analysis`` and the start of the ``vfm`` command stay light: the compiled
kernels and python-control are imported only by what needs them.
"""

import importlib

from vfm_analysis._version import __version__

#: Public name -> (module, attribute).
_EXPORTS = {
    "Controller": ("vfm_analysis.controllers.base", "Controller"),
    "Params": ("vfm_analysis.model.params", "Params"),
    "load": ("vfm_analysis.model.params", "load"),
    "paper": ("vfm_analysis.model.params", "paper"),
    "save": ("vfm_analysis.results.files", "save_params"),
    "plant_system": ("vfm_analysis.simulation.plant", "plant_system"),
    "SimulationResult": ("vfm_analysis.simulation.simulate", "SimulationResult"),
    "simulate": ("vfm_analysis.simulation.simulate", "simulate"),
    "stable_dt": ("vfm_analysis.simulation.simulate", "stable_dt"),
}

__all__ = ["Controller", "Params", "SimulationResult", "load", "paper", "plant_system", "save", "simulate",
           "stable_dt", "__version__"]


def __getattr__(name):
    if name in _EXPORTS:
        module, attribute = _EXPORTS[name]
        value = getattr(importlib.import_module(module), attribute)
        globals()[name] = value  # later look-ups find it directly
        return value
    raise AttributeError(f"module 'vfm_analysis' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
