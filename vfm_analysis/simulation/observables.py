"""Quantities evaluated along sampled trajectories: voltage, energy, Lyapunov V.

All functions take sampled arrays (leading axis = time) on a :class:`fd.Grid`,
with w, w_t at the free nodes x_1..x_N unless said otherwise.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.integrate import cumulative_trapezoid

from vfm_analysis.model import fd
from vfm_analysis.controllers import laws

__all__ = ["double_integral", "curvature", "voltage", "total_energy", "lyapunov"]


def double_integral(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """int_0^x int_0^chi f dsigma dchi by the trapezoidal rule, along the last axis."""
    if np.size(x) <= fd.DENSE_BELOW:
        # The rule is linear: apply it twice to the identity once, then one matrix product for all samples.
        once = cumulative_trapezoid(np.eye(np.size(x)), x, axis=0, initial=0.0)
        return np.asarray(f) @ (once @ once).T
    # Fine grids: the same rule applied twice along each sample, O(S N) instead of O(S N^2 + N^3).
    f = np.asarray(f, dtype=float)
    rows = np.ascontiguousarray(f.reshape(-1, f.shape[-1]))
    return _double_trapezoid(rows, np.asarray(x, dtype=float)).reshape(f.shape)


@numba.njit(cache=True)
def _double_trapezoid(f, x):
    """Both cumulative trapezoidal integrals of each row of f in one pass."""
    out = np.zeros(f.shape)
    for i in range(f.shape[0]):
        once = 0.0
        twice = 0.0
        for j in range(1, f.shape[1]):
            half = 0.5 * (x[j] - x[j - 1])
            new = once + half * (f[i, j] + f[i, j - 1])
            twice += half * (once + new)
            once = new
            out[i, j] = twice
    return out


def curvature(grid: fd.Grid, w_nodes: np.ndarray) -> np.ndarray:
    """w_xx at all grid points x_0..x_N [1/m] (the scheme's nodal curvatures)."""
    return fd.curvatures(np.atleast_2d(w_nodes), grid.dx)


def voltage(case: str, params, grid: fd.Grid, theta, w, w_t) -> np.ndarray:
    """Piezo voltage v(x, t) [V] of the law as written, at all grid points.

    Case 3 (26): kp4 c1 II[w] + kd4 c1 II[w_t] - g rho c1 x^2 cos(theta)/2 + c2 w_xx;
    Case 2 (65): k10 II[w] + k11 II[w_t] + k12 II[w - w(x,0)] -/+ g rho c1 x^2 cos(theta)/2;
    Case 1: 0. ``w`` and ``w_t`` include the clamp column (shape (S, N+1)).
    """
    w = np.asarray(w)
    if case == "open":
        return np.zeros_like(w)
    pl = params.plant
    x = grid.x
    c = np.cos(np.asarray(theta))[:, None]
    gravity = pl.g * pl.rho * pl.c1 * x[None, :] ** 2 * c / 2.0
    if case == "proposed":
        g = params.proposed
        return (
            g.kp4 * pl.c1 * double_integral(w, x)
            + g.kd4 * pl.c1 * double_integral(w_t, x)
            - gravity
            + pl.c2 * curvature(grid, w[:, 1:])
        )
    if case == "pid":
        k = params.pid
        sign = 1.0 if params.choices.pid_gravity_sign == "compensating" else -1.0
        return (
            k.k10 * double_integral(w, x)
            + k.k11 * double_integral(w_t, x)
            + k.k12 * double_integral(w - w[:1], x)
            - sign * gravity
        )
    raise ValueError(f"unknown case {case!r}; allowed: {', '.join(laws.CASES)}")


def total_energy(params, grid: fd.Grid, theta, w, theta_t, r_t, w_t, *, kinetic=None) -> np.ndarray:
    """E_k + E_p [J] with EI_eff and gravity (the conserved quantity of Case 1).

    ``kinetic`` may pass E_k already computed (:func:`vfm_analysis.model.fd.kinetic_energy`).
    """
    if kinetic is None:
        kinetic = fd.kinetic_energy(grid, params.plant, theta, w, theta_t, r_t, w_t)
    return kinetic + fd.potential_energy(grid, params.plant, theta, w)


def lyapunov(params, grid: fd.Grid, t, theta, r, w, theta_t, r_t, w_t, *, kinetic=None) -> np.ndarray:
    """V = V1 + V2 + V3 of (27)-(30) with the proposed gains [J-like units].

    V1 = E_k + EI/2 int w_xx^2, V2 = sum kp_i e_i^2 / 2 + kp4/2 int w^2,
    V3 = sum (lambda_i^2 - e_i^2) e_i eps_i / 2 + e_i^2 lambda_i / 2.
    NaN where some |e_i| >= lambda_i (V3 is undefined there). ``kinetic``
    may pass E_k already computed.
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
