"""The metrics a sweep records for every run, and the labels of the table's columns.

:data:`METRICS` names each metric, the columns it adds and how it is
computed from a :class:`~vfm_analysis.SimulationResult`; :func:`column_label`
gives a column's axis label with its unit.

Examples
--------
>>> METRICS["settling_time"].columns
('settling_e1', 'settling_e2', 'settling_e3')
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vfm_analysis.controllers import laws

__all__ = ["Metric", "METRICS", "DEFAULT_METRICS", "settling_times", "column_label", "linear_module"]

_ERRORS = ("e1", "e2", "e3")


@dataclass(frozen=True)
class Metric:
    """A quantity recorded for every run.

    Parameters
    ----------
    name : str
        Name used in the spec's ``metrics`` list.
    columns : tuple of str
        Columns it adds to the table.
    description : str
        What the columns hold, with units.
    compute : callable
        ``compute(result) -> {column: value}`` for a :class:`SimulationResult`.
    cases : tuple of str
        Cases for which it is defined.
    any_controller : bool
        Whether it is defined for a user's controller too (from the
        trajectory alone, not from a paper law's linearisation).

    Examples
    --------
    >>> METRICS["peak_errors"].columns, METRICS["spectral_abscissa"].cases
    (('peak_e1', 'peak_e2', 'peak_e3'), ('pid', 'proposed'))
    """

    name: str
    columns: tuple
    description: str
    compute: Callable = field(repr=False)
    cases: tuple = tuple(laws.CASES)
    any_controller: bool = True


def settling_times(result) -> tuple:
    """Settling time [s] of each error e1, e2, e3 of a run.

    The settling time of e_i is the first sample time after which |e_i| stays
    at or below lambda_i_inf, the final width of its performance funnel (16),
    up to the end of the run. It is NaN when the run did not complete or
    when |e_i| is above lambda_i_inf at the last sample (it has not settled
    within t_end). It is resolved to the output sampling interval. The
    definition is :func:`vfm_analysis.simulation.settling.settling_time`.

    Parameters
    ----------
    result : SimulationResult
        A run of :func:`~vfm_analysis.simulate`.

    Returns
    -------
    tuple of float
        The settling times of e1, e2 and e3 [s], NaN where not settled.

    Examples
    --------
    >>> from vfm_analysis import simulate, paper
    >>> ts = settling_times(simulate("proposed", paper()))
    >>> bool(0.5 < ts[0] < 2.0), bool(ts[1] < 4.0)
    (True, True)
    """
    from vfm_analysis.simulation.settling import settling_times as _one_definition

    return _one_definition(result)


def _all_held(held) -> bool | None:
    """True if every funnel held, False if any was crossed, else None (undecided)."""
    if any(h is False for h in held):
        return False
    if all(h is True for h in held):
        return True
    return None


def _funnel_held(result):
    held = [None if h is None else bool(h) for h in result.funnel_held]
    return {"funnel_held": _all_held(held), **{f"funnel_held_{e}": h for e, h in zip(_ERRORS, held)}}


def _settling(result):
    return {f"settling_{e}": ts for e, ts in zip(_ERRORS, settling_times(result))}


def _peak_inputs(result):
    return {f"peak_{name}": float(np.max(np.abs(a))) if a.size else math.nan
            for name, a in (("tau", result.tau), ("u_m", result.u_m), ("u_L", result.u_L), ("v", result.v))}


def _final_errors(result):
    return {f"final_{e}": float(result.e[i, -1]) for i, e in enumerate(_ERRORS)}


def _peak_errors(result):
    return {f"peak_{e}": float(np.max(np.abs(result.e[i]))) for i, e in enumerate(_ERRORS)}


def linear_module():
    """The linearisation module :mod:`vfm_analysis.linear.models`, imported when a metric first needs it.

    Returns
    -------
    module
        :mod:`vfm_analysis.linear.models`.

    Raises
    ------
    ValueError
        One line saying why the metric ``spectral_abscissa`` is not available.
    """
    try:
        from vfm_analysis.linear import models
    except ImportError as exc:
        raise ValueError(f"metric spectral_abscissa is not available: vfm_analysis.linear.models cannot be "
                         f"imported ({exc})") from None
    if not hasattr(models, "state_space"):
        raise ValueError("metric spectral_abscissa is not available: vfm_analysis.linear.models has no state_space()")
    return models


def _spectral_abscissa(result):
    # The FD Jacobian on the run's own grid, so that it is the linearisation of the simulated model.
    model = linear_module().state_space(result.case, "fd", result.params, intervals=result.intervals)
    return {"spectral_abscissa": float(np.max(np.real(np.linalg.eigvals(model.A))))}


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("funnel_held", ("funnel_held", "funnel_held_e1", "funnel_held_e2", "funnel_held_e3"),
           "whether |e_i| < lambda_i(t) at every step (all three, and each): True only for a run that "
           "completed inside the funnel, False once it was crossed, empty (undecided) for a run that "
           "stopped first", _funnel_held),
    Metric("settling_time", ("settling_e1", "settling_e2", "settling_e3"),
           "settling time [s]: first time after which |e_i| <= lambda_i_inf to the end (NaN: not settled)",
           _settling),
    Metric("peak_inputs", ("peak_tau", "peak_u_m", "peak_u_L", "peak_v"),
           "largest |tau| [N m], |u_m| [N], |u_L| [N], |v(x,t)| [V] over the run", _peak_inputs),
    Metric("final_errors", ("final_e1", "final_e2", "final_e3"),
           "errors at the last sample: e1 [rad], e2 [m], e3 [m]", _final_errors),
    Metric("peak_errors", ("peak_e1", "peak_e2", "peak_e3"),
           "largest |e1| [rad], |e2| [m], |e3| [m] over the run", _peak_errors),
    Metric("spectral_abscissa", ("spectral_abscissa",),
           "largest real part [1/s] of the eigenvalues of the closed loop linearised about the set point",
           _spectral_abscissa, cases=("pid", "proposed"), any_controller=False),
)}

DEFAULT_METRICS = ("funnel_held", "settling_time", "peak_inputs", "final_errors")

_COLUMN_LABELS = {
    "funnel_held": "funnels held (all three)",
    **{f"funnel_held_{e}": f"funnel of {e} held" for e in _ERRORS},
    **{f"settling_{e}": f"settling time of {e} (s)" for e in _ERRORS},
    "peak_tau": "peak |tau| (N m)", "peak_u_m": "peak |u_m| (N)", "peak_u_L": "peak |u_L| (N)",
    "peak_v": "peak |v| (V)",
    "final_e1": "final e1 (rad)", "final_e2": "final e2 (m)", "final_e3": "final e3 (m)",
    "peak_e1": "peak |e1| (rad)", "peak_e2": "peak |e2| (m)", "peak_e3": "peak |e3| (m)",
    "spectral_abscissa": "spectral abscissa (1/s)",
}
_PARAMETER_UNITS = {
    "plant.L": "m", "plant.rho": "kg/m", "plant.M": "kg", "plant.EI": "N m^2", "plant.I_h": "kg m^2",
    "plant.m": "kg", "plant.b": "m", "plant.g": "m/s^2", "setpoint.theta_d": "rad", "setpoint.r_d": "m",
    "numerics.dt": "s", "numerics.t_end": "s", "numerics.sample_rate": "Hz",
}


def column_label(name: str) -> str:
    """Axis label of a table column, with units where known.

    Parameters
    ----------
    name : str
        A column of a sweep table.

    Returns
    -------
    str
        Its label: the metric's words and unit, or the parameter's name and unit, else ``name``.

    Examples
    --------
    >>> column_label("settling_e1"), column_label("plant.M"), column_label("proposed.kp1")
    ('settling time of e1 (s)', 'plant.M (kg)', 'proposed.kp1')
    """
    if name in _COLUMN_LABELS:
        return _COLUMN_LABELS[name]
    if name in _PARAMETER_UNITS:
        return f"{name} ({_PARAMETER_UNITS[name]})"
    return name
