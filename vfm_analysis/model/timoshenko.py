"""Where an Euler-Bernoulli link is valid: its frequencies against a Timoshenko link's.

The package models the link as an Euler-Bernoulli beam. A Timoshenko beam
adds shear deformation and rotary inertia; the two agree for low modes of a
slender link and part as the wavelength approaches the thickness. This
module solves the classical clamped-free Timoshenko frequency equation with
the same tip payload as :mod:`vfm_analysis.model.physics` (a point mass M at
the free end, no rotary inertia; hub and cart held fixed) and gives the
frequency above which the Euler-Bernoulli link errs by more than a
tolerance (5 %).

The section is taken homogeneous and rectangular, of thickness ``a`` (the
plant's), so that the radius of gyration is r = a / sqrt(12) and the shear
stiffness is kappa G A with G = E / (2 (1 + nu)) and E A = 12 EI / a^2:

    kappa G A = 6 kappa EI / ((1 + nu) a^2).

Only L / a, nu, kappa and M / (rho L) enter the ratio of the two spectra;
EI / rho scales both. The shear coefficient is Cowper's for a rectangle,
kappa = 10 (1 + nu) / (12 + 11 nu) (G. R. Cowper, J. Appl. Mech. 33 (1966)
335-340), with nu = 0.3 by default; ``kappa`` may be given instead (5/6 is
the other common value).

Equations, with xi = x / L, W = w / L, psi the section's rotation,
Omega^2 = rho omega^2 L^4 / EI (Omega = (beta L)^2 for Euler-Bernoulli),
r^2 = (r / L)^2 and s^2 = EI / (kappa G A L^2):

    W''   = psi' - Omega^2 s^2 W
    psi'' = -Omega^2 r^2 psi - (W' - psi) / s^2

clamped, W(0) = psi(0) = 0; free with the tip mass, psi'(1) = 0 and
W'(1) - psi(1) = (M / (rho L)) Omega^2 s^2 W(1). Solutions e^(lambda xi)
satisfy lambda^4 + Omega^2 (r^2 + s^2) lambda^2 + Omega^2 (Omega^2 r^2 s^2 - 1) = 0
(S. P. Timoshenko, Phil. Mag. 41 (1921) 744-746; T. C. Huang, J. Appl.
Mech. 28 (1961) 579-584). Below Omega r s = 1 one root lambda^2 is positive
(hyperbolic) and one negative; above it (the "second spectrum", frequency
sqrt(kappa G A / (rho r^2))) both are negative. The frequency equation is
the 4 x 4 determinant of the boundary conditions on a basis that is
analytic in Omega through that point and scaled so that no exponential
overflows (exponentials decaying from either end where the hyperbolic root
is large).

Examples
--------
>>> from vfm_analysis.model.params import paper
>>> band = validity_band(paper().plant)
>>> band.slenderness, band.last_valid_mode
(7.5, 1)
>>> round(band.cutoff_rad_s, 1)   # mode 1 errs by 0.85 %, mode 2 by 7.0 %
51.7
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from vfm_analysis.model.physics import clamped_frequencies

__all__ = ["cowper_shear_coefficient", "TimoshenkoLink", "timoshenko_link", "frequency_determinant",
           "timoshenko_roots", "timoshenko_frequencies", "ValidityBand", "validity_band"]

#: Poisson's ratio used when none is given (metals and piezoceramics are about 0.3).
DEFAULT_POISSON = 0.3
#: Relative frequency error of the Euler-Bernoulli link that bounds its validity band.
DEFAULT_TOLERANCE = 0.05


def cowper_shear_coefficient(nu: float) -> float:
    """Cowper's shear coefficient of a rectangular section, 10 (1 + nu) / (12 + 11 nu).

    Parameters
    ----------
    nu : float
        Poisson's ratio, in (-1, 0.5).

    Returns
    -------
    float
        kappa [-].

    Raises
    ------
    ValueError
        For nu outside (-1, 0.5).

    Examples
    --------
    >>> round(cowper_shear_coefficient(0.3), 4)
    0.8497
    """
    if not (-1.0 < nu < 0.5):
        raise ValueError(f"nu (Poisson's ratio) must lie in (-1, 0.5), got {nu!r}")
    return 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)


@dataclass(frozen=True)
class TimoshenkoLink:
    """The dimensionless Timoshenko link of a plant.

    Parameters
    ----------
    r2 : float
        (r / L)^2 = (a / L)^2 / 12, rotary inertia [-].
    s2 : float
        EI / (kappa G A L^2) = (1 + nu) (a / L)^2 / (6 kappa), shear flexibility [-].
    mass_ratio : float
        M / (rho L), tip mass over link mass [-].
    scale : float
        sqrt(EI / rho) / L^2: omega = Omega * scale [rad/s].
    kappa, nu : float
        Shear coefficient and Poisson's ratio used [-].
    """

    r2: float
    s2: float
    mass_ratio: float
    scale: float
    kappa: float
    nu: float

    @property
    def second_spectrum_rad_s(self) -> float:
        """sqrt(kappa G A / (rho r^2)) [rad/s], where the second Timoshenko spectrum begins."""
        return self.scale / np.sqrt(self.r2 * self.s2)


def timoshenko_link(plant, EI: float | None = None, nu: float = DEFAULT_POISSON,
                    kappa: float | None = None) -> TimoshenkoLink:
    """The Timoshenko link of ``plant`` (L, rho, M, a used).

    Parameters
    ----------
    plant : Plant
        Physical constants.
    EI : float, optional
        Flexural rigidity [N m^2]; default ``plant.EI``, the rigidity of the
        link under the proposed law (and with open electrodes).
    nu : float
        Poisson's ratio [-] (0.3 by default).
    kappa : float, optional
        Shear coefficient [-]; default Cowper's for a rectangle at ``nu``.

    Returns
    -------
    TimoshenkoLink
        The dimensionless numbers of the link.
    """
    EI = plant.EI if EI is None else float(EI)
    if not EI > 0:
        raise ValueError(f"EI must be positive, got {EI!r}")
    kappa = cowper_shear_coefficient(nu) if kappa is None else float(kappa)
    if not kappa > 0:
        raise ValueError(f"kappa (shear coefficient) must be positive, got {kappa!r}")
    cowper_shear_coefficient(nu)  # checks nu
    ratio2 = (plant.a / plant.L) ** 2
    return TimoshenkoLink(r2=ratio2 / 12.0, s2=(1.0 + nu) * ratio2 / (6.0 * kappa),
                          mass_ratio=plant.M / (plant.rho * plant.L), scale=np.sqrt(EI / plant.rho) / plant.L**2,
                          kappa=kappa, nu=float(nu))


def _branch(q, k, at_one: bool, large):
    """Columns (W, W', psi, psi') of the two basis functions of one root q = lambda^2 at xi = 0 or 1.

    The basis is C = cosh(sqrt(q) xi), q S with S = sinh(sqrt(q) xi) / sqrt(q) (cos, sin for q < 0),
    analytic in q; psi' = k W with k = q + Omega^2 s^2. Where ``large`` (a hyperbolic root with
    sqrt(q) > 2) it is replaced by e^(-alpha xi), e^(-alpha (1 - xi)), whose 2 x 2 change of basis has
    the positive determinant 2 e^(-alpha) / alpha; the caller rescales by alpha / 2.
    """
    xi = 1.0 if at_one else 0.0
    sq = np.sqrt(np.abs(q))
    hyper = q > 0
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        c = np.where(hyper, np.cosh(np.where(large, 0.0, sq) * xi), np.cos(sq * xi))
        s_arg = np.where(large, 0.0, sq) * xi
        s = np.where(hyper, np.where(sq > 0, np.sinh(s_arg) / np.where(sq > 0, sq, 1.0), xi),
                     np.where(sq > 0, np.sin(sq * xi) / np.where(sq > 0, sq, 1.0), xi))
        # The analytic basis: f1 = (C, qS, kS, kC), f2 = (qS, qC, kC, kqS).
        f1 = np.stack([c, q * s, k * s, k * c], axis=-1)
        f2 = np.stack([q * s, q * c, k * c, k * q * s], axis=-1)
        # Decaying exponentials e1 = e^(-alpha xi), e2 = e^(-alpha (1 - xi)): W' = -/+ alpha W, psi = -/+ k W / alpha.
        al = np.where(large, sq, 1.0)
        d1, d2 = np.exp(-al * xi), np.exp(-al * (1.0 - xi))
        e1 = np.stack([d1, -al * d1, -k * d1 / al, k * d1], axis=-1)
        e2 = np.stack([d2, al * d2, k * d2 / al, k * d2], axis=-1)
    big = large[..., None]
    return np.where(big, e1, f1), np.where(big, e2, f2)


def frequency_determinant(Omega, link: TimoshenkoLink) -> np.ndarray:
    """The clamped-free Timoshenko frequency equation F(Omega) = 0, continuous and well scaled.

    Parameters
    ----------
    Omega : float or array_like
        Dimensionless frequency omega L^2 sqrt(rho / EI), positive.
    link : TimoshenkoLink

    Returns
    -------
    ndarray
        The determinant of the four boundary conditions on the analytic basis,
        times e^(-alpha) for a hyperbolic root alpha (so bounded); its sign
        changes exactly at the natural frequencies.
    """
    Om = np.atleast_1d(np.asarray(Omega, dtype=float))
    r2, s2 = link.r2, link.s2
    O2 = Om**2
    disc = np.sqrt(O2**2 * (r2 - s2) ** 2 + 4.0 * O2)
    qa = 0.5 * (-O2 * (r2 + s2) + disc)   # positive below the second spectrum
    qb = 0.5 * (-O2 * (r2 + s2) - disc)   # always negative
    large = (qa > 0) & (np.sqrt(np.abs(qa)) > 2.0)
    no_large = np.zeros_like(large)
    rows = []
    for at_one in (False, True):
        a1, a2 = _branch(qa, qa + O2 * s2, at_one, large)
        b1, b2 = _branch(qb, qb + O2 * s2, at_one, no_large)
        cols = np.stack([a1, a2, b1, b2], axis=-1)   # (n, 4 quantities, 4 basis functions)
        W, Wx, psi, psix = cols[:, 0], cols[:, 1], cols[:, 2], cols[:, 3]
        if at_one:
            rows += [psix, Wx - psi - link.mass_ratio * (O2 * s2)[:, None] * W]
        else:
            rows += [W, psi]
    det = np.linalg.det(np.stack(rows, axis=1))
    alpha = np.sqrt(np.clip(qa, 0.0, None))
    # On the exponential basis the determinant is 2 e^(-alpha) / alpha times the analytic one; on the
    # analytic basis multiply by e^(-alpha): both give e^(-alpha) times the analytic determinant.
    scaled = np.where(large, 0.5 * alpha * det, np.exp(-alpha) * det)
    return scaled if np.ndim(Omega) else scaled[0]


def timoshenko_roots(link: TimoshenkoLink, count: int) -> np.ndarray:
    """The first ``count`` roots Omega_k of the frequency equation (both spectra, ascending).

    Sign changes are bracketed on a grid uniform in sqrt(Omega) with step 0.01 (consecutive roots are
    at least about pi / 2 apart in sqrt(Omega) for the links of interest) and refined by Brent's method.

    Parameters
    ----------
    link : TimoshenkoLink
        The dimensionless link.
    count : int
        How many roots (at least 1).

    Returns
    -------
    ndarray, shape (count,)
        Omega_k = omega_k / scale [-], ascending.
    """
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    roots: list[float] = []
    start, step, chunk = 1e-3, 0.01, 2000
    while len(roots) < count:
        z = start + step * np.arange(chunk + 1)
        values = frequency_determinant(z**2, link)
        for za, zb, fa, fb in zip(z[:-1], z[1:], values[:-1], values[1:]):
            if fa == 0.0:
                roots.append(float(za**2))
            elif fa * fb < 0:
                roots.append(brentq(lambda o: float(frequency_determinant(o, link)), za**2, zb**2,
                                    xtol=1e-13, rtol=1e-14))
            if len(roots) == count:
                break
        start = float(z[-1])
        if start > 1e4:  # pragma: no cover - a link this stiff in shear has no such modes
            raise RuntimeError("Timoshenko roots not bracketed")
    return np.array(roots)


def timoshenko_frequencies(plant, count: int, EI: float | None = None, nu: float = DEFAULT_POISSON,
                           kappa: float | None = None) -> np.ndarray:
    """Natural frequencies [rad/s] of the clamped Timoshenko link with tip mass.

    ``count`` frequencies, ascending, of :func:`timoshenko_link`'s link.

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M, a used).
    count : int
        How many frequencies (at least 1).
    EI : float, optional
        Flexural rigidity [N m^2] (default ``plant.EI``).
    nu : float, optional
        Poisson's ratio [-] (default 0.3).
    kappa : float, optional
        Shear coefficient [-] (default Cowper's at ``nu``).

    Returns
    -------
    ndarray, shape (count,)
        omega_k [rad/s], ascending (both spectra).

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> from vfm_analysis.model.physics import clamped_frequencies
    >>> slender = Plant(a=0.0006)   # L / a = 1000
    >>> t = timoshenko_frequencies(slender, 2, EI=slender.EI_eff)
    >>> bool(np.allclose(t, clamped_frequencies(slender, 2), rtol=1e-5))
    True
    """
    link = timoshenko_link(plant, EI, nu, kappa)
    return timoshenko_roots(link, count) * link.scale


@dataclass(frozen=True)
class ValidityBand:
    """Where the Euler-Bernoulli link is within ``tolerance`` of the Timoshenko link.

    Parameters
    ----------
    cutoff_rad_s : float
        The Euler-Bernoulli frequency [rad/s] at which its relative error
        omega_EB / omega_T - 1 reaches ``tolerance``, interpolated linearly
        in frequency between the last mode within and the first beyond (from
        zero error at zero frequency if the first mode is already beyond).
    last_valid_mode : int
        Number of modes (1, 2, ...) whose error is within the tolerance.
    euler_bernoulli_rad_s, timoshenko_rad_s : tuple of float
        The frequencies [rad/s] of modes 1 .. last_valid_mode + 1.
    errors : tuple of float
        Their relative errors omega_EB / omega_T - 1 [-].
    tolerance, kappa, nu : float
        Tolerance, shear coefficient and Poisson's ratio [-].
    slenderness : float
        L / a [-].
    EI : float
        Rigidity of both links [N m^2].
    second_spectrum_rad_s : float
        Where the Timoshenko second spectrum begins [rad/s]; modes are
        matched by index only below it.
    """

    cutoff_rad_s: float
    last_valid_mode: int
    euler_bernoulli_rad_s: tuple
    timoshenko_rad_s: tuple
    errors: tuple
    tolerance: float
    kappa: float
    nu: float
    slenderness: float
    EI: float
    second_spectrum_rad_s: float

    def within(self, omega: float) -> bool:
        """Whether a frequency [rad/s] (the modulus of an eigenvalue's imaginary part) is inside the band.

        Parameters
        ----------
        omega : float
            Frequency [rad/s] (its modulus is compared).

        Returns
        -------
        bool
            True when |omega| is at most :attr:`cutoff_rad_s`.
        """
        return bool(abs(omega) <= self.cutoff_rad_s)


def validity_band(plant, EI: float | None = None, tolerance: float = DEFAULT_TOLERANCE,
                  nu: float = DEFAULT_POISSON, kappa: float | None = None, max_modes: int = 400) -> ValidityBand:
    """The frequency band in which the Euler-Bernoulli link errs by at most ``tolerance``.

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M, a, and EI unless given).
    EI : float, optional
        Rigidity [N m^2] of both links; default ``plant.EI`` (the Case 3 link).
    tolerance : float
        Relative frequency error allowed (0.05).
    nu, kappa : float
        Poisson's ratio and shear coefficient, as in :func:`timoshenko_link`.
    max_modes : int
        Give up beyond this many modes.

    Returns
    -------
    ValidityBand

    Raises
    ------
    ValueError
        If the tolerance is not in (0, 1), or the error stays within it up to ``max_modes`` or up to the
        second spectrum (where modes can no longer be paired by index).
    """
    if not (0.0 < tolerance < 1.0):
        raise ValueError(f"tolerance must lie in (0, 1), got {tolerance!r}")
    EI = plant.EI if EI is None else float(EI)
    link = timoshenko_link(plant, EI, nu, kappa)
    count = 4
    while True:
        eb = clamped_frequencies(plant, count, EI=EI)
        tim = timoshenko_roots(link, count) * link.scale
        err = eb / tim - 1.0
        beyond = np.flatnonzero(err > tolerance)
        if beyond.size:
            break
        if count >= max_modes or tim[-1] >= link.second_spectrum_rad_s:
            raise ValueError(f"the Euler-Bernoulli error stays within tolerance = {tolerance!r} up to "
                             f"{count} modes or the second spectrum; no validity cutoff found")
        count = min(2 * count, max_modes)
    j = int(beyond[0])   # first mode beyond (0-based)
    if tim[j] >= link.second_spectrum_rad_s:
        raise ValueError("the first mode beyond the tolerance lies in the Timoshenko second spectrum; "
                         "modes cannot be paired by index there")
    w0, e0 = (eb[j - 1], err[j - 1]) if j else (0.0, 0.0)
    cutoff = w0 + (tolerance - e0) / (err[j] - e0) * (eb[j] - w0)
    return ValidityBand(cutoff_rad_s=float(cutoff), last_valid_mode=j,
                        euler_bernoulli_rad_s=tuple(float(v) for v in eb[: j + 1]),
                        timoshenko_rad_s=tuple(float(v) for v in tim[: j + 1]),
                        errors=tuple(float(v) for v in err[: j + 1]), tolerance=float(tolerance),
                        kappa=link.kappa, nu=link.nu, slenderness=float(plant.L / plant.a), EI=EI,
                        second_spectrum_rad_s=float(link.second_spectrum_rad_s))
