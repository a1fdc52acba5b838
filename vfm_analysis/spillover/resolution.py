"""Which unstable eigenvalues belong to the link and which to the grid; where they lie; what damping they see.

Pure functions on eigenvalue arrays and parameters, for the spillover study:

- :func:`resolve` (resolution-aware convergence): a loop's closed-loop
  eigenvalues on several FD grids (N -> array), its unstable eigenvalues on
  the finest grid matched to the next grid's, and each one *resolved* when
  rate and frequency agree on the last two grids within
  :data:`AGREEMENT_RTOL` and the frequency lies below
  :data:`RESOLUTION_FRACTION` of the coarser grid's top frequency
  (:func:`top_frequency`). The eigenvalue that decides the spectral
  abscissa is the loop's ``unstable_mode``; a value it decides is
  converged only if it is resolved.
- The validity band (:func:`~vfm_analysis.model.timoshenko.validity_band`)
  marks each instability within or beyond it; :func:`verdict_counts`
  counts the entries of a study separately inside and beyond it, leaving
  out the unresolved ones.
- :func:`damping_at_mode`: a critical Kelvin-Voigt eta or modal zeta as the
  damping ratio it gives the unstable mode, on the short-circuit link
  (EI_eff) and on the Case 3 link (EI restored), placed below, within or
  above a band.

Why a fraction of the top frequency: on a uniform grid the scheme's bending stencil (the central second
difference applied twice, EI Khat) has, away from the ends, the dispersion
relation omega_h(k) = omega_top sin^2(k dx / 2), with
omega_top = 4 sqrt(EI / rho) / dx^2 (at k dx = pi), against the
continuum's omega(k) = sqrt(EI / rho) k^2. A wave of the grid at the
fraction f = omega_h / omega_top has k dx / 2 = arcsin(sqrt(f)) and a
relative frequency error 1 - (sin(t) / t)^2 ~ (k dx)^2 / 12 (t = k dx / 2):
the scheme's second order. :func:`dispersion_fraction` inverts it: an
error of 5 % is reached at f = 0.145, 1 % at f = 0.030. The default
fraction (:data:`RESOLUTION_FRACTION`) is the 5 % one, the same tolerance
as the agreement of the two grids and as the validity band, so that an
eigenvalue called resolved is one whose wavelength the coarser grid holds
with an error no larger than the other two allow. Agreement of two grids
alone does not suffice: an eigenvalue can agree by chance (for instance a
mode near a fixed wavenumber that both grids misplace alike), and the
dispersion bound is a statement about the grid alone. The closed-loop
modes are not pure bending waves, but above a few hundred rad/s the link's
bending dominates their stiffness (the feedback terms kp4, kd4 are
bounded operators), so the bound is the relevant one.

Examples
--------
>>> import numpy as np
>>> grids = {160: np.array([2.0 + 100j, 2.0 - 100j, -1.0 + 5e4j]),
...          320: np.array([2.01 + 100.2j, 2.01 - 100.2j, -1.0 + 2e5j])}
>>> top = {160: 1e5, 320: 4e5}
>>> r = resolve(grids, top)
>>> r.converged, r.resolved_unstable
(True, ((2.01, 100.2),))
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from vfm_analysis.model import fd
from vfm_analysis.spillover.models import stability_tolerance

__all__ = [
    "AGREEMENT_RTOL",
    "DISPERSION_TOLERANCE",
    "RESOLUTION_FRACTION",
    "dispersion_fraction",
    "top_frequency",
    "TrackedEigenvalue",
    "Resolution",
    "resolve",
    "with_modal",
    "resolve_against",
    "unresolvable",
    "crossing",
    "VerdictCounts",
    "verdict_counts",
    "DampingAtMode",
    "damping_at_mode",
    "band_position",
]

#: Two grids agree on an eigenvalue when its rate and frequency differ by at most this fraction.
AGREEMENT_RTOL = 0.05
#: Relative frequency error of the FD bending stencil allowed for a resolved eigenvalue.
DISPERSION_TOLERANCE = 0.05


def dispersion_fraction(tolerance: float = DISPERSION_TOLERANCE) -> float:
    """The fraction f of the grid's top frequency below which the FD stencil errs by at most ``tolerance``.

    Solves 1 - (sin(t) / t)^2 = tolerance for t = k dx / 2 in (0, pi / 2)
    and returns f = sin(t)^2 (module docstring).

    Parameters
    ----------
    tolerance : float
        Relative frequency error, in (0, 1 - 4 / pi^2) (the error at the top frequency).

    Returns
    -------
    float
        f [-].

    Examples
    --------
    >>> round(dispersion_fraction(0.05), 3), round(dispersion_fraction(0.01), 3)
    (0.145, 0.03)
    """
    top_error = 1.0 - 4.0 / np.pi**2
    if not (0.0 < tolerance < top_error):
        raise ValueError(f"tolerance must lie in (0, {top_error:.4f}), got {tolerance!r}")
    t = brentq(lambda t: 1.0 - (np.sin(t) / t) ** 2 - tolerance, 1e-9, np.pi / 2, xtol=1e-14)
    return float(np.sin(t) ** 2)


#: Resolved eigenvalues lie below this fraction of the coarser grid's top frequency (5 % dispersion error).
RESOLUTION_FRACTION = dispersion_fraction(DISPERSION_TOLERANCE)


def top_frequency(plant, intervals: int, EI: float | None = None) -> float:
    """The largest natural frequency [rad/s] of the FD link on N intervals: the top the grid holds.

    sqrt of the largest eigenvalue of EI Khat phi = omega^2 diag(mu) phi, with
    the scheme's own stiffness :func:`~vfm_analysis.model.fd.stiffness_matrix`
    and node masses (tip payload included) of :class:`~vfm_analysis.model.fd.Grid`;
    computed from the parameters, not from a loop's eigenvalues (a loop may not
    excite the top of the grid). It is close to 4 sqrt(EI / rho) / dx^2.

    Parameters
    ----------
    plant : Plant
        Physical constants.
    intervals : int
        N.
    EI : float, optional
        Rigidity [N m^2]; default ``plant.EI`` (the rigidity the Case 3 loop restores).

    Returns
    -------
    float

    Examples
    --------
    >>> from vfm_analysis.model.params import paper
    >>> pl = paper().plant
    >>> w = top_frequency(pl, 80)
    >>> bool(abs(w / (4 * np.sqrt(pl.EI / pl.rho) / (pl.L / 80) ** 2) - 1) < 0.02)
    True
    """
    grid = fd.Grid.make(plant, intervals)
    EI = plant.EI if EI is None else float(EI)
    if not EI > 0:
        raise ValueError(f"EI must be positive, got {EI!r}")
    K = EI * fd.stiffness_matrix(grid)
    scale = 1.0 / np.sqrt(np.asarray(grid.masses, dtype=float))
    n = K.shape[0]   # the largest eigenvalue only, of the symmetric M^-1/2 K M^-1/2 (M diagonal)
    lam = scipy.linalg.eigh(scale[:, None] * K * scale[None, :], eigvals_only=True, subset_by_index=[n - 1, n - 1])
    return float(np.sqrt(lam[-1]))


@dataclass(frozen=True)
class TrackedEigenvalue:
    """One unstable eigenvalue of the finest grid followed back through the coarser grids.

    Parameters
    ----------
    rates : tuple of float
        Re(s) [1/s] on each grid (ascending N), the nearest match on each coarser grid.
    frequencies_rad_s : tuple of float
        |Im(s)| [rad/s] on each grid.
    agrees : bool
        Rate and frequency of the last two grids within :data:`AGREEMENT_RTOL`.
    below_fraction : bool
        |s| on the finest grid below ``fraction`` of the coarser of the last two grids' top frequency.
    within_validity : bool or None
        |s| inside the Euler-Bernoulli validity band (None when no band is given).
    modal_agrees : bool or None
        A second truth's (modal, Galerkin) nearest eigenvalue agrees within
        :data:`AGREEMENT_RTOL`; None when none is given or it does not resolve this frequency.
    intervals : tuple of int
        The N of each grid (ascending), as in :attr:`rates`.
    """

    rates: tuple
    frequencies_rad_s: tuple
    agrees: bool
    below_fraction: bool
    within_validity: bool | None = None
    modal_agrees: bool | None = None
    intervals: tuple = ()

    @property
    def observed_order(self) -> float | None:
        """Order p of the rate's convergence from the last three grids (information, not part of ``resolved``).

        p = log(|r1 - r2| / |r2 - r3|) / log(N3 / N2) for grids refined by one
        ratio N3 / N2 = N2 / N1 (second order: p = 2; a rate that keeps changing
        as much with each refinement: p <= 0). None with fewer than three grids,
        unequal ratios, or a last difference of zero.
        """
        if len(self.rates) < 3 or len(self.intervals) != len(self.rates):
            return None
        n1, n2, n3 = self.intervals[-3:]
        if n2 * n2 != n1 * n3:
            return None
        r1, r2, r3 = self.rates[-3:]
        d1, d2 = abs(r1 - r2), abs(r2 - r3)
        if d2 == 0 or d1 == 0:
            return None
        return float(np.log(d1 / d2) / np.log(n3 / n2))

    @property
    def rate(self) -> float:
        """Re(s) [1/s] on the finest grid."""
        return self.rates[-1]

    @property
    def frequency_rad_s(self) -> float:
        """|Im(s)| [rad/s] on the finest grid."""
        return self.frequencies_rad_s[-1]

    @property
    def modulus_rad_s(self) -> float:
        """|s| [rad/s] on the finest grid: the frequency scale the grid and the band are judged on."""
        return float(np.hypot(self.rates[-1], self.frequencies_rad_s[-1]))

    @property
    def resolved(self) -> bool:
        """Agrees on the last two grids, lies below the grid fraction, agrees with a modal truth resolving it."""
        return self.agrees and self.below_fraction and self.modal_agrees is not False


@dataclass(frozen=True)
class Resolution:
    """The unstable eigenvalues of one loop on a sequence of grids, resolved or not.

    Parameters
    ----------
    intervals : tuple of int
        The grids (ascending N).
    top_rad_s : tuple of float
        Their top frequencies [rad/s].
    fraction : float
        Resolved frequencies lie below this fraction of the coarser grid's top [-].
    rtol : float
        Agreement tolerance [-].
    unstable : tuple of TrackedEigenvalue
        Every unstable eigenvalue of the finest grid (one per conjugate pair), by decreasing rate.
    """

    intervals: tuple
    top_rad_s: tuple
    fraction: float
    rtol: float
    unstable: tuple

    @property
    def resolved_unstable(self) -> tuple:
        """((rate [1/s], frequency [rad/s]), ...) of the resolved unstable eigenvalues (finest grid, 4 digits)."""
        return tuple((_round(e.rate), _round(e.frequency_rad_s)) for e in self.unstable if e.resolved)

    @property
    def unresolved_unstable(self) -> tuple:
        """((rate [1/s], frequency [rad/s]), ...) of the unresolved ones."""
        return tuple((_round(e.rate), _round(e.frequency_rad_s)) for e in self.unstable if not e.resolved)

    @property
    def deciding(self) -> TrackedEigenvalue | None:
        """The eigenvalue that decides the spectral abscissa (largest rate); None for a stable loop."""
        return self.unstable[0] if self.unstable else None

    @property
    def converged(self) -> bool:
        """False when an unresolved eigenvalue decides the spectral abscissa (a veto: AND it with the grid check)."""
        return self.deciding is None or self.deciding.resolved

    def unstable_mode(self) -> dict | None:
        """The contract's ``"unstable_mode"`` object (None for a stable loop).

        Returns
        -------
        dict or None
            ``{"rate", "frequency_rad_s", "resolved", "within_validity"}`` of :attr:`deciding`.
        """
        e = self.deciding
        if e is None:
            return None
        return {"rate": _round(e.rate), "frequency_rad_s": _round(e.frequency_rad_s), "resolved": e.resolved,
                "within_validity": e.within_validity}


def _round(value: float, digits: int = 4) -> float:
    """``value`` to ``digits`` significant digits (outputs identical on every machine)."""
    return float(f"{value:.{digits}g}")


def _finite(s) -> np.ndarray:
    s = np.asarray(s, dtype=complex).ravel()
    return s[np.isfinite(s)]


def _nearest(target: complex, candidates: np.ndarray) -> complex:
    """The candidate nearest to ``target``, distances scaled by |target| (the conjugate folded: Im >= 0)."""
    c = candidates.real + 1j * np.abs(candidates.imag)
    scale = max(abs(target), 1e-300)
    return complex(c[int(np.argmin(np.abs(c - target) / scale))])


def _agree(a: complex, b: complex, rtol: float) -> bool:
    """Rates within rtol |Re a|, frequencies within rtol |a| (so that real eigenvalues, frequency 0, compare)."""
    return bool(abs(b.real - a.real) <= rtol * abs(a.real) and abs(abs(b.imag) - abs(a.imag)) <= rtol * abs(a))


def resolve(eigenvalues: dict, top_rad_s: dict, *, validity=None, modal_eigenvalues=None,
            modal_top_rad_s: float | None = None, fraction: float = RESOLUTION_FRACTION,
            rtol: float = AGREEMENT_RTOL) -> Resolution:
    """The unstable eigenvalues of a loop on several grids, each marked resolved or not.

    An eigenvalue is unstable when its real part exceeds
    :func:`~vfm_analysis.spillover.models.stability_tolerance` of its grid's
    spectrum. Each unstable eigenvalue of the finest grid (Im >= 0; conjugates
    are one mode) is matched to the nearest eigenvalue of each coarser grid
    in turn (nearest in the complex plane, distance scaled by |s|; the whole
    spectrum is searched, so a counterpart that is stable there is found and
    disagrees). It is resolved when the last two grids agree (rates within
    ``rtol`` |rate|, frequencies within ``rtol`` |s|), |s| lies below
    ``fraction`` of the coarser of the two grids' top frequency, and, when a
    second truth is given and its top frequency times ``fraction`` lies above
    |s|, the second truth's nearest eigenvalue agrees within ``rtol`` too.

    The grid fraction and the validity band are tested on |s|, not on
    |Im s|: a mode rho s^2 + EI k^4 = 0 has |k|^2 = |s| sqrt(rho / EI)
    whether s is oscillatory or real, and both the stencil's error and the
    shear and rotary-inertia corrections grow with |k|. For the lightly
    damped modes |s| ~ |Im s|; a real unstable eigenvalue (frequency 0) is
    judged on its rate. The reported ``frequency_rad_s`` stays |Im s|.

    Sampled loops (s = log(z) / T): |Im s| <= pi / T is the principal value,
    the mode's physical frequency is |Im s + 2 pi j / T| for an unknown
    integer j, so |s| is a lower bound of the physical scale. Then
    ``within_validity = False`` and ``below_fraction = False`` are certain,
    True is not (the caller must say so, or track the continuous mode).

    To decide a critical damping, pass the spectra just below the critical
    value (the eigenvalue that crosses last decides it).

    Parameters
    ----------
    eigenvalues : dict
        N -> closed-loop eigenvalues [1/s] on that grid; at least two grids.
    top_rad_s : dict
        N -> top frequency of that grid [rad/s] (:func:`top_frequency`).
    validity : ValidityBand, optional
        :func:`~vfm_analysis.model.timoshenko.validity_band`; marks ``within_validity``.
    modal_eigenvalues : array_like, optional
        The same loop's eigenvalues on a second truth (modal, Galerkin).
    modal_top_rad_s : float, optional
        The second truth's highest natural frequency [rad/s]; needed with ``modal_eigenvalues``.
    fraction : float
        In (0, 1]; default :data:`RESOLUTION_FRACTION`.
    rtol : float
        Agreement tolerance, in (0, 1); default :data:`AGREEMENT_RTOL`.

    Returns
    -------
    Resolution

    Raises
    ------
    ValueError
        Fewer than two grids, a grid without its top frequency, or a bad tolerance.
    """
    if not isinstance(eigenvalues, dict) or len(eigenvalues) < 2:
        raise ValueError(f"eigenvalues must be a dict mapping at least two grids N to their eigenvalues, "
                         f"got {eigenvalues!r:.80}")
    grids = sorted(int(n) for n in eigenvalues)
    missing = [n for n in grids if n not in top_rad_s]
    if missing:
        raise ValueError(f"top_rad_s has no top frequency for grid(s) {missing}; it needs every N of eigenvalues")
    if not (0.0 < fraction <= 1.0):
        raise ValueError(f"fraction must lie in (0, 1], got {fraction!r}")
    if not (0.0 < rtol < 1.0):
        raise ValueError(f"rtol must lie in (0, 1), got {rtol!r}")
    if modal_eigenvalues is not None and modal_top_rad_s is None:
        raise ValueError("modal_top_rad_s (the second truth's highest frequency) is needed with modal_eigenvalues")
    spectra = [_finite(eigenvalues[n]) for n in grids]
    finest = spectra[-1]
    tol = stability_tolerance(finest)
    unstable = finest[(finest.real > tol) & (finest.imag >= 0)]
    modal = None if modal_eigenvalues is None else _finite(modal_eigenvalues)
    coarser_top = float(top_rad_s[grids[-2]])
    tracked = []
    for s in sorted(unstable, key=lambda z: -z.real):
        chain = [complex(s.real, abs(s.imag))]
        for spec in reversed(spectra[:-1]):
            chain.append(_nearest(chain[-1], spec))
        chain.reverse()
        freq = abs(chain[-1])   # |s|: the wavenumber's scale, also for a non-oscillatory mode
        modal_agrees = None
        if modal is not None and modal.size and freq < fraction * float(modal_top_rad_s):
            modal_agrees = _agree(chain[-1], _nearest(chain[-1], modal), rtol)
        tracked.append(TrackedEigenvalue(
            rates=tuple(float(z.real) for z in chain), frequencies_rad_s=tuple(abs(float(z.imag)) for z in chain),
            agrees=_agree(chain[-1], chain[-2], rtol), below_fraction=bool(freq < fraction * coarser_top),
            within_validity=None if validity is None else validity.within(freq), modal_agrees=modal_agrees,
            intervals=tuple(grids)))
    return Resolution(tuple(grids), tuple(float(top_rad_s[n]) for n in grids), float(fraction), float(rtol),
                      tuple(tracked))


def with_modal(resolution: Resolution, modal_eigenvalues, modal_top_rad_s: float) -> Resolution:
    """``resolution`` with each eigenvalue checked against a second truth (modal, Galerkin), as :func:`resolve` does.

    For the loops whose second truth is solved apart (the study's truncation designs on the modal
    truth): an eigenvalue with |s| below the resolution fraction of ``modal_top_rad_s`` must agree
    with the nearest eigenvalue of ``modal_eigenvalues`` within the resolution's tolerance, else it is
    unresolved; above that fraction the second truth does not resolve it and says nothing.

    Parameters
    ----------
    resolution : Resolution
        On the FD grids.
    modal_eigenvalues : array_like
        The same loop's eigenvalues on the second truth [1/s].
    modal_top_rad_s : float
        The second truth's highest natural frequency [rad/s].

    Returns
    -------
    Resolution
        ``resolution`` with ``modal_agrees`` set.

    Examples
    --------
    >>> import numpy as np
    >>> grids = {160: np.array([2.0 + 100j, 2.0 - 100j]), 320: np.array([2.01 + 100.2j, 2.01 - 100.2j])}
    >>> r = resolve(grids, {160: 1e5, 320: 4e5})
    >>> with_modal(r, np.array([2.0 + 100.1j]), 1e4).converged, with_modal(r, np.array([5.0 + 100j]), 1e4).converged
    (True, False)
    """
    modal = _finite(modal_eigenvalues)
    tracked = []
    for e in resolution.unstable:
        s = complex(e.rate, e.frequency_rad_s)
        agrees = None
        if modal.size and e.modulus_rad_s < resolution.fraction * float(modal_top_rad_s):
            agrees = _agree(s, _nearest(s, modal), resolution.rtol)
        tracked.append(replace(e, modal_agrees=agrees))
    return replace(resolution, unstable=tuple(tracked))


def resolve_against(eigenvalues, top_rad_s: float, reference, *, validity=None, fraction: float = RESOLUTION_FRACTION,
                    rtol: float = AGREEMENT_RTOL) -> Resolution:
    """The unstable eigenvalues of a loop on one truth (a modal truth), resolved against another truth's spectrum.

    An unstable eigenvalue (Im >= 0) of ``eigenvalues`` is resolved when |s| lies below ``fraction``
    of this truth's ``top_rad_s`` and the nearest eigenvalue of ``reference`` (the same loop on the
    finest FD grid) agrees within ``rtol``: one truth alone cannot show that a value does not belong to
    it. Without a reference nothing is resolved.

    Parameters
    ----------
    eigenvalues : array_like
        The loop's eigenvalues on this truth [1/s].
    top_rad_s : float
        This truth's highest natural frequency [rad/s].
    reference : array_like or None
        The same loop's eigenvalues on the finest FD grid [1/s].
    validity : ValidityBand, optional
        Marks ``within_validity``.
    fraction, rtol : float
        As in :func:`resolve`.

    Returns
    -------
    Resolution
        One "grid": its unstable eigenvalues, resolved or not.

    Examples
    --------
    >>> import numpy as np
    >>> s = np.array([3.0 + 200j, 3.0 - 200j, -1.0])
    >>> resolve_against(s, 1e4, np.array([3.05 + 200.5j])).converged
    True
    >>> resolve_against(s, 1e4, np.array([9.0 + 200j])).converged, resolve_against(s, 1e4, None).converged
    (False, False)
    """
    spectrum = _finite(eigenvalues)
    tol = stability_tolerance(spectrum)
    ref = None if reference is None else _finite(reference)
    tracked = []
    for z in sorted(spectrum[(spectrum.real > tol) & (spectrum.imag >= 0)], key=lambda z: -z.real):
        z = complex(z)
        modulus = abs(z)
        match = _nearest(z, ref) if ref is not None and ref.size else None
        tracked.append(TrackedEigenvalue(
            rates=(float(z.real),), frequencies_rad_s=(abs(z.imag),),
            agrees=bool(match is not None and _agree(z, match, rtol)),
            below_fraction=bool(modulus < fraction * float(top_rad_s)),
            within_validity=None if validity is None else validity.within(modulus)))
    return Resolution((), (float(top_rad_s),), float(fraction), float(rtol), tuple(tracked))


def unresolvable(eigenvalues, *, validity=None, intervals: int | None = None) -> Resolution:
    """The unstable eigenvalues of a loop known on one grid only: none can be shown resolved.

    Parameters
    ----------
    eigenvalues : array_like
        The loop's eigenvalues [1/s].
    validity : ValidityBand, optional
        Marks ``within_validity``.
    intervals : int, optional
        N of the grid.

    Returns
    -------
    Resolution
        Every unstable eigenvalue unresolved.

    Examples
    --------
    >>> import numpy as np
    >>> r = unresolvable(np.array([4.0 + 9e3j, 4.0 - 9e3j]))
    >>> r.unstable_mode()["resolved"], r.unresolved_unstable
    (False, ((4.0, 9000.0),))
    """
    spectrum = _finite(eigenvalues)
    tol = stability_tolerance(spectrum)
    grids = () if intervals is None else (int(intervals),)
    tracked = [TrackedEigenvalue(rates=(float(z.real),), frequencies_rad_s=(abs(float(z.imag)),), agrees=False,
                                 below_fraction=False,
                                 within_validity=None if validity is None else validity.within(abs(z)),
                                 intervals=grids)
               for z in sorted(spectrum[(spectrum.real > tol) & (spectrum.imag >= 0)], key=lambda z: -z.real)]
    return Resolution(grids, (), RESOLUTION_FRACTION, AGREEMENT_RTOL, tuple(tracked))


def crossing(finest: complex, coarser: complex, intervals: tuple, coarser_top_rad_s: float, *, validity=None,
             fraction: float = RESOLUTION_FRACTION, rtol: float = AGREEMENT_RTOL) -> TrackedEigenvalue:
    """The eigenvalue that decides a critical damping, on the last two grids, marked resolved or not.

    A critical damping is decided by the eigenvalue that crosses last: the rightmost one just below the
    critical value (on the finest grid), and its nearest counterpart on the coarser grid at the same
    damping. There its rate is close to 0 by construction, so the two grids' rates cannot be compared
    relative to the rate itself (the crossing's agreement is that of the critical values, checked by
    the convergence); they agree when the two eigenvalues differ by at most ``rtol`` |s| in rate and in
    frequency. Resolved when they agree and |s| lies below ``fraction`` of the coarser grid's top
    frequency, as in :func:`resolve`.

    Parameters
    ----------
    finest, coarser : complex
        The eigenvalue [1/s] on the finest grid and its counterpart on the coarser one (any sign of Im).
    intervals : tuple of int
        (N coarser, N finest).
    coarser_top_rad_s : float
        The coarser grid's top frequency [rad/s] (:func:`top_frequency`).
    validity : ValidityBand, optional
        Marks ``within_validity``.
    fraction, rtol : float
        As in :func:`resolve`.

    Returns
    -------
    TrackedEigenvalue

    Examples
    --------
    >>> e = crossing(0.01 + 300j, -0.02 + 301j, (160, 320), 1e5)
    >>> e.resolved, crossing(0.01 + 300j, 0.01 + 400j, (160, 320), 1e5).resolved
    (True, False)
    >>> crossing(0.01 + 3e4j, 0.01 + 3e4j, (160, 320), 1e5).resolved   # above 0.145 of the top
    False
    """
    a, b = complex(finest.real, abs(finest.imag)), complex(coarser.real, abs(coarser.imag))
    modulus = abs(a)
    agrees = bool(abs(a.real - b.real) <= rtol * modulus and abs(a.imag - b.imag) <= rtol * modulus)
    return TrackedEigenvalue(rates=(b.real, a.real), frequencies_rad_s=(b.imag, a.imag), agrees=agrees,
                             below_fraction=bool(modulus < fraction * float(coarser_top_rad_s)),
                             within_validity=None if validity is None else validity.within(modulus),
                             intervals=tuple(int(n) for n in intervals))


@dataclass(frozen=True)
class VerdictCounts:
    """Entries of a study counted for its verdicts, apart inside and beyond the validity band.

    Parameters
    ----------
    stable : int
        Entries with no unstable mode (``unstable_mode`` None).
    unstable_within, unstable_beyond : int
        Resolved instabilities inside / beyond the validity band.
    unresolved : int
        Instabilities decided by an unresolved eigenvalue: left out of the verdicts.
    """

    stable: int
    unstable_within: int
    unstable_beyond: int
    unresolved: int

    @property
    def counted(self) -> int:
        """Entries that enter the verdicts (all but the unresolved)."""
        return self.stable + self.unstable_within + self.unstable_beyond


def verdict_counts(entries) -> VerdictCounts:
    """Count entries (dicts with the contract's ``"unstable_mode"``) inside and beyond the validity band.

    Parameters
    ----------
    entries : iterable of dict
        Each with ``"unstable_mode"``: None (stable) or a dict with booleans
        ``"resolved"`` and ``"within_validity"``.

    Returns
    -------
    VerdictCounts

    Examples
    --------
    >>> verdict_counts([{"unstable_mode": None},
    ...                 {"unstable_mode": {"resolved": True, "within_validity": False}},
    ...                 {"unstable_mode": {"resolved": False, "within_validity": True}}])
    VerdictCounts(stable=1, unstable_within=0, unstable_beyond=1, unresolved=1)
    """
    counts = dict(stable=0, unstable_within=0, unstable_beyond=0, unresolved=0)
    for i, entry in enumerate(entries):
        if "unstable_mode" not in entry:
            raise ValueError(f"entries[{i}] has no 'unstable_mode'; each entry needs it (None for a stable loop)")
        mode = entry["unstable_mode"]
        if mode is None:
            counts["stable"] += 1
        elif not mode["resolved"]:
            counts["unresolved"] += 1
        elif mode["within_validity"] is None:
            raise ValueError(f"entries[{i}]['unstable_mode']['within_validity'] is None; a validity band is needed")
        elif mode["within_validity"]:
            counts["unstable_within"] += 1
        else:
            counts["unstable_beyond"] += 1
    return VerdictCounts(**counts)


@dataclass(frozen=True)
class DampingAtMode:
    """A structural damping stated as the damping ratio it gives the unstable mode.

    Parameters
    ----------
    which : {"eta", "zeta"}
        Kelvin-Voigt time constant [s] or modal ratio [-] given.
    value : float
        Its value.
    omega_rad_s : float
        The unstable mode's frequency omega_u [rad/s].
    zeta_short_circuit : float
        Ratio of a mode of the short-circuit link (stiffness EI_eff) at omega_u [-]:
        eta omega_u / 2, or zeta itself.
    zeta_case3 : float
        Ratio of a mode of the Case 3 link (stiffness EI, the law restores it) at omega_u [-]:
        (EI_eff / EI) eta omega_u / 2, or sqrt(EI_eff / EI) zeta.
    """

    which: str
    value: float
    omega_rad_s: float
    zeta_short_circuit: float
    zeta_case3: float


def damping_at_mode(which: str, value: float, omega_rad_s: float, EI: float, EI_eff: float) -> DampingAtMode:
    """The damping ratio a critical eta or zeta gives the unstable mode at omega_u.

    Kelvin-Voigt (model.md 8b): the damping moment is eta EI_eff w_xxt on
    every law. A link mode of wavenumber k with bending stiffness EI* has, per
    unit modal mass, rho s^2 + eta EI_eff k^4 s + EI* k^4 = 0, so
    omega^2 = EI* k^4 / rho and 2 zeta omega = eta EI_eff k^4 / rho =
    eta omega^2 EI_eff / EI*, i.e.

        zeta = (EI_eff / EI*) eta omega / 2.

    On the short-circuit link (EI* = EI_eff, the plant's) zeta = eta omega / 2;
    on the Case 3 link, whose voltage (26) with (38) restores EI* = EI, the
    ratio the mode sees is (EI_eff / EI) eta omega / 2 (0.6 of it with the
    paper's numbers).

    Modal damping (model.md 8b): C = M Phi diag(2 zeta omega_k) Phi^T M on the
    modes of the EI_eff link. On the Case 3 link a mode of the same shape has
    frequency omega = sqrt(EI / EI_eff) omega_k and damping 2 zeta omega_k per unit
    modal mass, so its ratio is zeta omega_k / omega = sqrt(EI_eff / EI) zeta
    (0.775 zeta); at omega_u the short-circuit ratio is zeta itself. Both
    hold for the modes whose shapes the two links share (the clamped-link
    modes, exactly for the distributed law; the loop's kp4, kd4 and tip terms
    change shapes at low frequency, the ratio stated is that of the link's
    own mode).

    Parameters
    ----------
    which : {"eta", "zeta"}
    value : float
        eta [s] or zeta [-], non-negative.
    omega_rad_s : float
        omega_u [rad/s], the unstable mode's frequency (undamped loop); for a
        non-oscillatory mode its |s| (:attr:`TrackedEigenvalue.modulus_rad_s`),
        the natural frequency of the link wave it is made of.
    EI, EI_eff : float
        Rigidities [N m^2], 0 < EI_eff <= EI.

    Returns
    -------
    DampingAtMode

    Examples
    --------
    >>> d = damping_at_mode("eta", 1e-3, 300.0, EI=0.2, EI_eff=0.12)
    >>> round(d.zeta_short_circuit, 6), round(d.zeta_case3, 6)
    (0.15, 0.09)
    """
    if which not in ("eta", "zeta"):
        raise ValueError(f"which must be 'eta' or 'zeta', got {which!r}")
    value = float(value)
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"value ({which}) must be finite and non-negative, got {value!r}")
    omega = float(omega_rad_s)
    if not (np.isfinite(omega) and omega >= 0):
        raise ValueError(f"omega_rad_s must be finite and non-negative, got {omega_rad_s!r}")
    if not (0 < EI_eff <= EI):
        raise ValueError(f"need 0 < EI_eff <= EI, got EI = {EI!r}, EI_eff = {EI_eff!r}")
    if which == "eta":
        short = value * omega / 2.0
        case3 = (EI_eff / EI) * short
    else:
        short = value
        case3 = float(np.sqrt(EI_eff / EI)) * value
    return DampingAtMode(which, value, omega, float(short), float(case3))


def band_position(zeta: float, band: tuple) -> str:
    """``"below"``, ``"within"`` or ``"above"`` a damping band (lo, hi) [-], bounds included in it.

    Parameters
    ----------
    zeta : float
        Damping ratio at the unstable mode [-].
    band : tuple of float
        (lo, hi), 0 <= lo <= hi; the band must be apt for the link (cite it where it is drawn).

    Returns
    -------
    str

    Examples
    --------
    >>> band_position(0.15, (0.001, 0.02)), band_position(0.01, (0.001, 0.02))
    ('above', 'within')
    """
    lo, hi = (float(b) for b in band)
    if not (0 <= lo <= hi):
        raise ValueError(f"band must be (lo, hi) with 0 <= lo <= hi, got {band!r}")
    if not np.isfinite(zeta):
        raise ValueError(f"zeta must be finite, got {zeta!r}")
    return "below" if zeta < lo else ("above" if zeta > hi else "within")
