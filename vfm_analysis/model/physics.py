"""Facts of the continuous model that need no grid.

The frequency equation of the clamped link with a tip mass (hub and cart
held fixed) and its mode shapes. These are the independent references
against which the finite-difference and modal models are tested.

For an Euler-Bernoulli cantilever of length L, mass per length rho,
stiffness EI, with a point mass M at the free end (no rotary inertia), the
modes w = phi(x) exp(i omega t) with omega = beta^2 sqrt(EI/rho) satisfy

    1 + cos(bL) cosh(bL) + (M / (rho L)) bL (cos(bL) sinh(bL) - sin(bL) cosh(bL)) = 0

with bL = beta L.

Examples
--------
>>> from vfm_analysis.model.physics import frequency_roots
>>> [round(b, 4) for b in frequency_roots(0.0, 2)]   # plain cantilever
[1.8751, 4.6941]
"""

from __future__ import annotations

from typing import overload

import numpy as np
from scipy.optimize import brentq

__all__ = ["frequency_function", "frequency_roots", "clamped_frequencies", "damped_clamped_eigenvalues",
           "mode_shape"]


@overload
def frequency_function(beta_L: float, mass_ratio: float) -> float:
    """A float for a float beta L (the signature for the type checker)."""


@overload
def frequency_function(beta_L: np.ndarray, mass_ratio: float) -> np.ndarray:
    """An array for an array of beta L (the signature for the type checker)."""


def frequency_function(beta_L, mass_ratio):
    """The frequency equation divided by cosh(bL), well scaled for large bL.

    Parameters
    ----------
    beta_L : float or ndarray
        Dimensionless wavenumber beta L.
    mass_ratio : float
        Tip mass over link mass, M / (rho L).

    Returns
    -------
    float or ndarray
        The left side of the frequency equation over cosh(bL) [-] (an array
        for an array of ``beta_L``); zero at the roots.
    """
    b = beta_L
    return 1.0 / np.cosh(b) + np.cos(b) + mass_ratio * b * (np.cos(b) * np.tanh(b) - np.sin(b))


def frequency_roots(mass_ratio: float, count: int) -> list[float]:
    """The first ``count`` roots beta_k L of the frequency equation.

    Roots are bracketed on a fine grid (each lies within (k - 1/2) pi .. k pi
    + pi/2 for the cantilever family) and refined by Brent's method to
    machine precision.

    Parameters
    ----------
    mass_ratio : float
        Tip mass over link mass, M / (rho L).
    count : int
        How many roots (at least 1).

    Returns
    -------
    list of float
        beta_1 L < beta_2 L < ... [-], ``count`` of them.

    Raises
    ------
    ValueError
        When ``count`` is below 1.
    """
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    roots: list[float] = []
    grid = np.linspace(1e-6, (count + 2) * np.pi, 200 * (count + 2))
    values = frequency_function(grid, mass_ratio)
    for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:]):
        if fa == 0.0:
            roots.append(float(a))
        elif fa * fb < 0:
            roots.append(brentq(frequency_function, a, b, args=(mass_ratio,), xtol=1e-15, rtol=1e-15))
        if len(roots) == count:
            return roots
    raise RuntimeError("frequency roots not bracketed")  # pragma: no cover


def clamped_frequencies(plant, count: int, EI: float | None = None) -> np.ndarray:
    """Natural frequencies [rad/s] of the clamped link with tip mass.

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M used).
    count : int
        How many frequencies.
    EI : float, optional
        Flexural rigidity [N m^2]; default ``plant.EI_eff`` (piezo short-circuited, v = 0).

    Returns
    -------
    ndarray, shape (count,)
        omega_k = beta_k^2 sqrt(EI / rho) [rad/s], increasing.

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> w = clamped_frequencies(Plant(), 3)
    >>> bool(w[0] < w[1] < w[2])
    True
    """
    EI = plant.EI_eff if EI is None else EI
    betas = np.array(frequency_roots(plant.M / (plant.rho * plant.L), count)) / plant.L
    return betas**2 * np.sqrt(EI / plant.rho)


def damped_clamped_eigenvalues(plant, count: int) -> np.ndarray:
    """Eigenvalues [1/s] of the clamped link with the structural damping of ``plant``.

    Each undamped mode omega_k (:func:`clamped_frequencies`, EI_eff) obeys
    q_tt + (2 zeta omega_k + eta omega_k^2) q_t + omega_k^2 q = 0 when the
    moment is EI_eff (w_xx + eta w_xxt) (Kelvin-Voigt damping is
    stiffness-proportional) and zeta is the modal damping ratio, so

        s = -omega_k (z_k +/- sqrt(z_k^2 - 1)),   z_k = zeta + eta omega_k / 2,

    i.e. s = -eta omega^2/2 +/- i omega sqrt(1 - (eta omega/2)^2) for
    Kelvin-Voigt alone; modes with z_k > 1 are overdamped (two real roots).

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M, EI_eff and the damping eta [s] and
        zeta [-] used).
    count : int
        How many modes.

    Returns
    -------
    ndarray, complex, shape (count, 2)
        Both roots of every mode; for an underdamped mode the first has
        Im s > 0, for an overdamped one the first is the slower.

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> s = damped_clamped_eigenvalues(Plant(zeta=0.02), 2)
    >>> bool(np.allclose(-s.real / np.abs(s), 0.02))
    True
    """
    omega = clamped_frequencies(plant, count)
    z = plant.zeta + 0.5 * plant.eta * omega
    under = z < 1.0
    osc = omega * np.sqrt(np.clip(1.0 - z**2, 0.0, None))
    split = omega * np.sqrt(np.clip(z**2 - 1.0, 0.0, None))
    first = np.where(under, -omega * z + 1j * osc, -omega * z + split)
    second = np.where(under, -omega * z - 1j * osc, -omega * z - split)
    return np.stack([first, second], axis=1)


def mode_shape(plant, k: int, x: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Mode shape phi_k(x) (k = 1, 2, ...) or its derivative, unnormalised.

    phi = cosh(bx) - cos(bx) - sigma (sinh(bx) - sin(bx)) with sigma chosen
    so that phi''(L) = 0; phi(0) = phi'(0) = 0 hold by construction and the
    shear condition at L holds because beta_k solves the frequency equation.

    Parameters
    ----------
    plant : Plant
        Physical constants (L [m], rho [kg/m] and M [kg] used).
    k : int
        Mode number, 1 for the fundamental.
    x : ndarray
        Positions along the link [m].
    derivative : int, optional
        Order of the derivative in x (default 0, the shape itself).

    Returns
    -------
    ndarray
        The ``derivative``-th x-derivative of phi_k at ``x`` [1/m^derivative];
        phi_k itself is dimensionless, of order 1.
    """
    beta = frequency_roots(plant.M / (plant.rho * plant.L), k)[-1] / plant.L
    bL = beta * plant.L
    sigma = (np.cosh(bL) + np.cos(bL)) / (np.sinh(bL) + np.sin(bL))
    bx = beta * np.asarray(x, dtype=float)
    d = derivative % 4
    # Derivatives of the four functions cycle with period 4.
    ch = [np.cosh(bx), np.sinh(bx)][d % 2]
    c = [np.cos(bx), -np.sin(bx), -np.cos(bx), np.sin(bx)][d]
    sh = [np.sinh(bx), np.cosh(bx)][d % 2]
    s = [np.sin(bx), np.cos(bx), -np.sin(bx), -np.cos(bx)][d]
    return beta**derivative * (ch - c - sigma * (sh - s))
