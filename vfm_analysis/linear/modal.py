"""Assumed modes of the clamped link with tip mass and their Galerkin matrices.

The truncated modal (ODE) model writes the deflection as

    w(x, t) = sum_{k=1..n} phi_k(x) q_k(t)

with phi_k the mode shapes of the link clamped at the hub and carrying the
payload M at its free end (hub and cart held fixed). They come from the
frequency equation (:mod:`vfm_analysis.model.physics`), are computed analytically
and are independent of any finite-difference grid.

Numerically stable shapes: the textbook form phi = cosh(bx) - cos(bx) - sigma (sinh(bx) - sin(bx)),
sigma = (cosh bL + cos bL)/(sinh bL + sin bL), loses every digit for high
modes: cosh(bx) - sigma sinh(bx) is a difference of two numbers of size
exp(bL)/2 whose result is O(1). Written with decaying exponentials only,

    phi(x) = C_d exp(-b x) + C_g exp(-b (L - x)) - cos(b x) + sigma sin(b x),

    D     = 1 - exp(-2bL) + 2 sin(bL) exp(-bL)          (= 2 e^{-bL} (sinh bL + sin bL) > 0)
    sigma = (1 + exp(-2bL) + 2 cos(bL) exp(-bL)) / D
    C_d   = (1 + (sin bL + cos bL) exp(-bL)) / D         (= (1 + sigma)/2)
    C_g   = (sin bL - cos bL - exp(-bL)) / D             (= (1 - sigma) e^{bL}/2)

every term is O(1) for any b x in [0, bL], and derivatives are exact.

Normalisation: the shapes are orthogonal with respect to the link's mass
distribution rho + M delta(x - L); each is scaled so that its modal mass
int rho phi^2 dx + M phi(L)^2 equals the moving mass rho L + M. The phi_k
are then dimensionless and q_k is in metres.

Galerkin projection: composite Gauss-Legendre quadrature (16 points per
panel, at least two panels per half wavelength of the highest mode), exact
to rounding for these smooth shapes.

Examples
--------
>>> from vfm_analysis.model.params import Plant
>>> basis = mode_basis(Plant(), 3)
>>> from vfm_analysis.model.physics import clamped_frequencies
>>> bool(np.allclose(basis.frequencies(), clamped_frequencies(Plant(), 3), rtol=1e-14))
True
>>> g = galerkin(Plant(), 3)
>>> bool(np.allclose(g.mass, (Plant().rho * Plant().L + Plant().M) * np.eye(3), atol=1e-12))
True
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from vfm_analysis.model.params import Plant
from vfm_analysis.model.physics import frequency_roots

__all__ = ["MAX_MODES", "ModeBasis", "mode_basis", "shape_functions", "GalerkinMatrices", "galerkin"]

#: Largest number of modes accepted (the shapes stay exact well beyond it; the
#: limit keeps a typing slip from asking for a huge dense model).
MAX_MODES = 400

_GAUSS_ORDER = 16


def shape_functions(beta: ArrayLike, length: float, x: ArrayLike, derivative: int = 0) -> np.ndarray:
    """Unnormalised clamped-free shapes, or a derivative, in the stable form.

    Parameters
    ----------
    beta : array_like, shape (n,)
        Wavenumbers beta_k [1/m], roots of the frequency equation over L.
    length : float
        Link length L [m].
    x : array_like, shape (m,)
        Positions in [0, L] [m].
    derivative : int
        Order of the x-derivative (0 to 4); the result is in 1/m^derivative.

    Returns
    -------
    ndarray, shape (n, m)
        phi_k(x) with phi(0) = phi'(0) = 0 and phi''(L) = 0; phi(x) is the
        textbook cosh - cos - sigma (sinh - sin) exactly, without its
        cancellation.

    Examples
    --------
    >>> from vfm_analysis.model.physics import frequency_roots
    >>> b = np.array(frequency_roots(0.0, 1)) / 1.0
    >>> float(np.round(shape_functions(b, 1.0, [1.0])[0, 0], 6))   # cantilever tip value
    2.0
    """
    if derivative not in (0, 1, 2, 3, 4):
        raise ValueError(f"derivative must be 0..4, got {derivative!r}")
    b = np.asarray(beta, dtype=float)[:, None]
    x = np.asarray(x, dtype=float)[None, :]
    bL = b * length
    decay = np.exp(-bL)
    denom = 1.0 - decay**2 + 2.0 * np.sin(bL) * decay
    sigma = (1.0 + decay**2 + 2.0 * np.cos(bL) * decay) / denom
    c_d = (1.0 + (np.sin(bL) + np.cos(bL)) * decay) / denom
    c_g = (np.sin(bL) - np.cos(bL) - decay) / denom
    bx = b * x
    d = derivative
    # d^d/dx^d of cos and sin cycle with period 4.
    cos_d = (np.cos(bx), -np.sin(bx), -np.cos(bx), np.sin(bx))[d % 4]
    sin_d = (np.sin(bx), np.cos(bx), -np.sin(bx), -np.cos(bx))[d % 4]
    return b**d * (
        c_d * (-1.0) ** d * np.exp(-bx) + c_g * np.exp(-(bL - bx)) - cos_d + sigma * sin_d
    )


@lru_cache(maxsize=32)
def _roots(mass_ratio: float, count: int) -> tuple[float, ...]:
    # Beyond beta L ~ 710 the frequency function's 1/cosh(bL) overflows to 1/inf = 0: exact, so quiet.
    with np.errstate(over="ignore"):
        return tuple(frequency_roots(mass_ratio, count))


def _gauss_rule(length: float, wavenumber: float) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes and weights on [0, L]."""
    half_waves = wavenumber * length / np.pi
    panels = max(8, int(np.ceil(2 * half_waves)))
    t, w = np.polynomial.legendre.leggauss(_GAUSS_ORDER)
    edges = np.linspace(0.0, length, panels + 1)
    h = np.diff(edges)[:, None]
    nodes = (edges[:-1, None] + 0.5 * h * (t[None, :] + 1.0)).ravel()
    weights = (0.5 * h * w[None, :]).ravel()
    return nodes, weights


@dataclass(frozen=True)
class ModeBasis:
    """The first ``count`` modes of the clamped link with tip mass, normalised.

    Build it with :func:`mode_basis`.

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M are used; EI only for frequencies).
    beta : ndarray, shape (n,)
        Wavenumbers beta_k [1/m] (beta_k L solves the frequency equation).
    scale : ndarray, shape (n,)
        Factors applied to :func:`shape_functions` so that every modal mass
        int rho phi^2 + M phi(L)^2 is rho L + M [kg].
    """

    plant: Plant
    beta: np.ndarray
    scale: np.ndarray

    @property
    def count(self) -> int:
        """Number of modes n."""
        return int(self.beta.size)

    @property
    def modal_mass(self) -> float:
        """rho L + M [kg], the modal mass of every normalised mode."""
        return self.plant.rho * self.plant.L + self.plant.M

    def frequencies(self, EI: float | None = None) -> np.ndarray:
        """Natural frequencies beta_k^2 sqrt(EI/rho) [rad/s]; EI defaults to EI_eff.

        Parameters
        ----------
        EI : float, optional
            Flexural rigidity [N m^2] (default the plant's EI_eff, the piezo
            short-circuited).

        Returns
        -------
        ndarray, shape (n,)
            omega_k [rad/s], increasing.
        """
        EI = self.plant.EI_eff if EI is None else EI
        return self.beta**2 * np.sqrt(EI / self.plant.rho)

    def shape(self, x: ArrayLike, derivative: int = 0) -> np.ndarray:
        """phi_k(x) (or a derivative [1/m^derivative]) of every mode, shape (n, m).

        Parameters
        ----------
        x : array_like, shape (m,)
            Positions in [0, L] [m].
        derivative : int, optional
            Order of the x-derivative, 0 (default) to 4.

        Returns
        -------
        ndarray, shape (n, m)
            The normalised shapes (dimensionless) or their derivative
            [1/m^derivative].
        """
        return self.scale[:, None] * shape_functions(self.beta, self.plant.L, x, derivative)


def mode_basis(plant, count: int) -> ModeBasis:
    """The first ``count`` normalised modes of the clamped link with tip mass.

    Parameters
    ----------
    plant : Plant
        Physical constants.
    count : int
        Number of modes n, 1 to :data:`MAX_MODES`.

    Returns
    -------
    ModeBasis
        The modes, each scaled to the modal mass rho L + M.

    Raises
    ------
    ValueError
        When ``count`` is not an integer from 1 to :data:`MAX_MODES`.

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> b = mode_basis(Plant(), 2)
    >>> bool(np.allclose(b.shape([0.0]), 0.0, atol=1e-14))   # clamped at the hub
    True
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)):
        raise ValueError(f"modes must be an integer, got {count!r}")
    if not 1 <= count <= MAX_MODES:
        raise ValueError(f"modes must be between 1 and {MAX_MODES}, got {count}")
    beta = np.array(_roots(plant.M / (plant.rho * plant.L), int(count))) / plant.L
    x, w = _gauss_rule(plant.L, beta[-1])
    phi = shape_functions(beta, plant.L, x)
    tip = shape_functions(beta, plant.L, [plant.L])[:, 0]
    mass = plant.rho * (phi**2 @ w) + plant.M * tip**2
    scale = np.sqrt((plant.rho * plant.L + plant.M) / mass)
    for a in (beta, scale):
        a.setflags(write=False)
    return ModeBasis(plant, beta, scale)


@dataclass(frozen=True)
class GalerkinMatrices:
    """Projections of the linearised link equations on a :class:`ModeBasis`.

    With w = sum phi_k q_k (q in metres), each matrix is the corresponding
    integral of the continuous model; indices k, l run over the modes.

    Parameters
    ----------
    basis : ModeBasis
        The modes projected on.
    mass : ndarray (n, n)
        int rho phi_k phi_l dx + M phi_k(L) phi_l(L) [kg] (diagonal, rho L + M).
    overlap : ndarray (n, n)
        int phi_k phi_l dx [m] (not diagonal: the tip mass is left out).
    bending : ndarray (n, n)
        int phi_k'' phi_l'' dx [1/m^3]; EI times it is the elastic stiffness.
    moment : ndarray (n,)
        rho int x phi_k dx + M L phi_k(L) [kg m], the coupling with theta_tt.
    mass_sum : ndarray (n,)
        rho int phi_k dx + M phi_k(L) [kg], the coupling with r_tt (times -sin theta).
    tip : ndarray (n,)
        phi_k(L), so that w(L) = tip . q.
    tip_shear : ndarray (n,)
        phi_k'''(L) [1/m^3], so that w_xxx(L) = tip_shear . q.
    hub_inertia : float
        I_h + rho L^3/3 + M L^2 [kg m^2].
    first_moment : float
        rho L^2/2 + M L [kg m].
    total_mass : float
        m + M + rho L [kg].
    """

    basis: ModeBasis
    mass: np.ndarray
    overlap: np.ndarray
    bending: np.ndarray
    moment: np.ndarray
    mass_sum: np.ndarray
    tip: np.ndarray
    tip_shear: np.ndarray
    hub_inertia: float
    first_moment: float
    total_mass: float


def galerkin(plant, count: int) -> GalerkinMatrices:
    """Galerkin matrices of the first ``count`` modes (see :class:`GalerkinMatrices`).

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M, I_h, m used).
    count : int
        Number of modes n, 1 to :data:`MAX_MODES`.

    Returns
    -------
    GalerkinMatrices
        The matrices, read-only, integrated by composite Gauss-Legendre
        quadrature.

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> g = galerkin(Plant(), 4)
    >>> beta4 = g.basis.beta**4
    >>> # int phi'' phi'' = beta^4 (modal mass) / rho: the shapes diagonalise the stiffness.
    >>> bool(np.allclose(np.diag(g.bending), beta4 * g.basis.modal_mass / Plant().rho, rtol=1e-12))
    True
    """
    basis = mode_basis(plant, count)
    L, rho, M = plant.L, plant.rho, plant.M
    x, w = _gauss_rule(L, basis.beta[-1])
    phi = basis.shape(x)
    phi_xx = basis.shape(x, 2)
    end = basis.shape([L])
    tip = end[:, 0]
    mats = dict(
        mass=rho * (phi * w) @ phi.T + M * np.outer(tip, tip),
        overlap=(phi * w) @ phi.T,
        bending=(phi_xx * w) @ phi_xx.T,
        moment=rho * (phi * w) @ x + M * L * tip,
        mass_sum=rho * phi @ w + M * tip,
        tip=tip.copy(),
        tip_shear=basis.shape([L], 3)[:, 0],
    )
    for a in mats.values():
        a.setflags(write=False)
    return GalerkinMatrices(
        basis=basis,
        hub_inertia=plant.I_h + rho * L**3 / 3.0 + M * L**2,
        first_moment=rho * L**2 / 2.0 + M * L,
        total_mass=plant.m + M + rho * L,
        **mats,
    )
