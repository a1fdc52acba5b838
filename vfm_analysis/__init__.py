"""vfm_analysis: control analysis of a moving vehicle-mounted flexible manipulator.

The model and controllers are those of Xing and Liu, "PDE model-based
state-feedback control of constrained moving vehicle-mounted flexible
manipulator with prescribed performance", J. Sound Vib. (2018).
"""

from vfm_analysis.controllers.base import Controller
from vfm_analysis.model.params import Params, load, paper
from vfm_analysis.results.files import save_params as save
from vfm_analysis.simulation.plant import plant_system
from vfm_analysis.simulation.simulate import SimulationResult, simulate, stable_dt

from vfm_analysis._version import __version__

__all__ = ["Controller", "Params", "SimulationResult", "load", "paper", "plant_system", "save", "simulate",
           "stable_dt", "__version__"]
