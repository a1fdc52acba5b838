"""vfm_analysis: control analysis of a moving vehicle-mounted flexible manipulator.

The model and controllers are those of Xing and Liu, "PDE model-based
state-feedback control of constrained moving vehicle-mounted flexible
manipulator with prescribed performance", J. Sound Vib. (2018).
"""

from .params import Params, load, paper, save
from .simulate import SimulationResult, simulate, stable_dt

__version__ = "0.1.0"

__all__ = ["Params", "SimulationResult", "load", "paper", "save", "simulate", "stable_dt", "__version__"]
