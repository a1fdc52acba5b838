"""Settling time: the one definition used by every report and sweep.

The settling time of an error e(t) to a threshold h is the first sample time
after which |e| stays at or below h up to the end of the data; NaN when the
last sample is above h (it has not settled within the data). It is resolved
to the sampling interval. The thresholds differ by study (the paper report
uses 2 % of |e_i(0)|, the sweeps the funnel's final width lambda_i_inf); the
definition does not.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 4.0, 401)
>>> round(settling_time(t, np.exp(-2.0 * t), 0.02), 2)  # ln(50) / 2 = 1.956
1.96
>>> settling_time(t, np.ones_like(t), 0.5)
nan
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["settling_time", "settling_times"]


def settling_time(t, e, threshold: float) -> float:
    """First time [s] after which |e| <= ``threshold`` until the end of the data.

    Parameters
    ----------
    t : array (S,)
        Sample times [s].
    e : array (S,)
        The error.
    threshold : float
        Positive bound, in the units of ``e``.

    Returns
    -------
    float
        ``t[0]`` if |e| is never above the threshold, NaN if the last sample
        is (NaN samples count as above).
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.shape != e.shape or t.ndim != 1 or t.size == 0:
        raise ValueError(f"t and e must be 1-D arrays of the same length, got shapes {t.shape} and {e.shape}")
    if not threshold > 0:
        raise ValueError(f"threshold must be positive, got {threshold!r}")
    above = ~(np.abs(e) <= threshold)  # NaN counts as not settled
    if above[-1]:
        return math.nan
    if not above.any():
        return float(t[0])
    return float(t[np.flatnonzero(above)[-1] + 1])


def settling_times(result, thresholds=None) -> tuple[float, float, float]:
    """Settling times [s] of e1, e2, e3 of a simulation result.

    Parameters
    ----------
    result : SimulationResult
    thresholds : (float, float, float), optional
        Default: lambda_i_inf, the final widths of the performance funnels (16).

    Returns
    -------
    tuple of float
        NaN for each error of a run that did not complete, or that has not settled.
    """
    if result.status != "completed":
        return (math.nan,) * 3
    if thresholds is None:
        thresholds = tuple(b[1] for b in result.params.performance.bounds())
    return tuple(settling_time(result.t, result.e[i], h) for i, h in enumerate(thresholds))
