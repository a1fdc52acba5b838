"""Quantities evaluated along sampled trajectories: voltage, energy, dissipated power, Lyapunov V.

All functions take sampled arrays (leading axis = time) on a :class:`fd.Grid`,
with w, w_t at the free nodes x_1..x_N unless said otherwise.
"""

from __future__ import annotations

import numpy as np

from vfm_analysis.controllers import laws
from vfm_analysis.controllers import paper as paper_laws
from vfm_analysis.controllers.paper import double_integral
from vfm_analysis.model import fd

__all__ = ["double_integral", "curvature", "voltage", "total_energy", "lyapunov"]


def curvature(grid: fd.Grid, w_nodes: np.ndarray) -> np.ndarray:
    """w_xx at all grid points x_0..x_N [1/m] (the scheme's nodal curvatures).

    Parameters
    ----------
    grid : fd.Grid
        The grid.
    w_nodes : ndarray (S, N) or (N,)
        Deflections [m] at x_1..x_N.

    Returns
    -------
    ndarray (S, N+1)
        The curvatures [1/m].
    """
    return fd.curvatures(np.atleast_2d(w_nodes), grid.dx)


def voltage(case, params, grid: fd.Grid, theta, w, w_t) -> np.ndarray:
    """Piezo voltage v(x, t) [V] a law applies, at all grid points: the controller's own
    :meth:`~vfm_analysis.controllers.base.Controller.voltage`.

    Parameters
    ----------
    case : str or Controller
        A case name (``open``, ``pid``, ``proposed``) or a controller object.
    params : Params
        The parameters.
    grid : fd.Grid
        The grid.
    theta : ndarray (S,)
        The joint angle [rad].
    w, w_t : ndarray (S, N+1)
        Deflections [m] and rates [m/s], the clamp column included.

    Returns
    -------
    ndarray (S, N+1)
        v [V] at x_0..x_N.
    """
    controller = paper_laws.law(case) if isinstance(case, str) else case
    return controller.voltage(params, grid, theta, np.asarray(w), np.asarray(w_t))


def total_energy(params, grid: fd.Grid, theta, w, theta_t, r_t, w_t, *, kinetic=None) -> np.ndarray:
    """E_k + E_p [J] with EI_eff and gravity (the conserved quantity of Case 1).

    Parameters
    ----------
    params : Params
        The parameters.
    grid : fd.Grid
        The grid.
    theta, theta_t, r_t : ndarray (S,)
        Joint angle [rad], its rate [rad/s], the cart's speed [m/s].
    w, w_t : ndarray (S, N)
        Deflections [m] and rates [m/s] at x_1..x_N.
    kinetic : ndarray (S,), optional
        E_k [J] already computed (:func:`vfm_analysis.model.fd.kinetic_energy`).

    Returns
    -------
    ndarray (S,)
        The energy [J].
    """
    if kinetic is None:
        kinetic = fd.kinetic_energy(grid, params.plant, theta, w, theta_t, r_t, w_t)
    return kinetic + fd.potential_energy(grid, params.plant, theta, w)


def lyapunov(params, grid: fd.Grid, t, theta, r, w, theta_t, r_t, w_t, *, kinetic=None) -> np.ndarray:
    """V = V1 + V2 + V3 of (27)-(30) with the proposed gains [J-like units].

    V1 = E_k + EI/2 int w_xx^2, V2 = sum kp_i e_i^2 / 2 + kp4/2 int w^2,
    V3 = sum (lambda_i^2 - e_i^2) e_i eps_i / 2 + e_i^2 lambda_i / 2.
    NaN where some |e_i| >= lambda_i (V3 is undefined there).

    Parameters
    ----------
    params : Params
        The parameters (the proposed gains and the bounds).
    grid : fd.Grid
        The grid.
    t : ndarray (S,)
        The sample times [s].
    theta, r, theta_t, r_t : ndarray (S,)
        Joint angle [rad], cart position [m] and their rates.
    w, w_t : ndarray (S, N)
        Deflections [m] and rates [m/s] at x_1..x_N.
    kinetic : ndarray (S,), optional
        E_k [J] already computed.

    Returns
    -------
    ndarray (S,)
        V, NaN outside the funnels.
    """
    pl = params.plant
    g = params.proposed
    w = np.asarray(w)
    if kinetic is None:
        kinetic = fd.kinetic_energy(grid, pl, theta, w, theta_t, r_t, w_t)
    V1 = kinetic + 0.5 * pl.EI * fd.bending_form(grid, w)
    errors = (theta - params.setpoint.theta_d, r - params.setpoint.r_d, w[:, -1])
    gains = (g.kp1, g.kp2, g.kp3)
    V2 = sum(0.5 * kp * e**2 for kp, e in zip(gains, errors)) + 0.5 * g.kp4 * (w**2 @ grid.weights)
    V3 = np.zeros_like(V1)
    inside = np.ones(V1.shape, dtype=bool)
    for e, bound in zip(errors, params.performance.bounds()):
        lam = laws.performance(np.asarray(t, dtype=float), *bound)[0]
        ok = np.abs(e) < lam
        inside &= ok
        e_in = np.where(ok, e, 0.0)
        eps = laws.transform(e_in, lam)
        V3 = V3 + 0.5 * (lam**2 - e_in**2) * e_in * eps + 0.5 * e_in**2 * lam
    return np.where(inside, V1 + V2 + V3, np.nan)
