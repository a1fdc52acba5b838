"""How many digits a computed eigenvalue carries, and rounding to them: the one home of that rule.

The committed reports print eigenvalues of dense linear models and numbers
derived from them (convergence errors, observed orders, spectral abscissae,
modal-against-FD differences). Two machines, or one machine with another
BLAS kernel or thread count, compute them with different rounding; printed
with more digits than the computation gives, the files differ. This module
bounds the error of each eigenvalue and rounds every derived number to the
digits above its bound, so that what is printed is what the computation
determines.

**The bound** (:func:`eigenvalue_bounds`). :func:`vfm_analysis.linear.analysis.eigenvalues`
computes lambda = sigma + 1/mu with mu an eigenvalue of B = (A - sigma I)^-1.
With x and y the right and left unit eigenvectors of lambda (shared by A and
B) and s = |y^H x| (1/s is the eigenvalue's condition number, Golub and
Van Loan, *Matrix Computations*, 4th ed., sec. 7.2.2), to first order:

* the QR algorithm returns mu exactly for B + E with ||E|| of order eps ||B||
  (LAPACK Users' Guide, 3rd ed., sec. 4.8: error eps ||B|| / s on mu), which
  lambda = sigma + 1/mu turns into eps |lambda - sigma|^2 ||B||_F / s;
* the entries of A are themselves rounded (the assembly multiplies and
  solves with BLAS), each by about eps relative: the componentwise
  condition gives eps |y|^T |A| |x| / s;
* the result is a double: eps |lambda|.

:data:`SAFETY` times their sum is the bound. Measured between OpenBLAS's
Haswell and SkylakeX kernels on every model of the linear report (12456
real and imaginary parts, N = 10 to 320, n = 2 to 64), the first-order sum
covered every difference but one (a difference 1.2 times the sum, at the
930 rad/s mode of the clamped link at N = 320); the factor 2 covers that too.
For the slow eigenvalues of a fine FD model the entries' term dominates:
at N = 320 it is about 1e-6 relative on the first clamped frequency
(against about 1e-7 measured by the independent SVD route of
``tests/test_analysis.py``: the bound is conservative, never optimistic).

**The rounding** (:func:`round_to_bound`): a number is rounded to the
decimal place q, the smallest power of ten at least :data:`MARGIN` times
its bound; a number within its bound of 0, or rounding to 0, is 0 (the
real part of an undamped mode, the spectral abscissa of an undamped model,
an error at rounding). Numbers derived from eigenvalues carry the bound
propagated from them (:func:`relative_error_bound`). Two computations that
differ by less than their bound print the same digits unless they straddle
a rounding boundary of q, which happens with a probability of about their
difference over q, at most 1/MARGIN and far less for the typical
difference (none of the 12456 numbers above did). Printing to the bound
itself (MARGIN 1) would leave the last digit uncertain: that is what a
bound means, and it is not the same on every machine.

Examples
--------
>>> round_to_bound(-2.4730980104939, 3e-8)  # to the decimal place 1e-6 >= 10 x 3e-8
-2.473098
>>> round_to_bound(6.3e-12, 2e-9)  # the real part of an undamped mode
0.0
>>> round_to_bound(4.18e-6, 3e-7)  # not resolved: rounds to 0 at q = 1e-5
0.0
>>> floor_of(3e-7)
1e-05
>>> import numpy as np
>>> A = np.array([[0.0, 1.0], [-4.0, -0.4]])  # a damped oscillator, lambda = -0.2 +/- 1.99j
>>> values, bounds = eigenvalues_with_bounds(A)
>>> bool(np.all(bounds < 1e-14))
True
>>> round_eigenvalues(values, bounds).round(12).tolist()
[(-0.2-1.989974874213j), (-0.2+1.989974874213j)]
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["EPS", "SAFETY", "MARGIN", "MODULUS_CAP", "effective_bounds", "spectrum_bounds", "match_bounds",
           "eigenvalue_bounds", "eigenvalues_with_bounds",
           "round_to_bound", "floor_of", "decimals", "significant_digits", "round_eigenvalues", "round_spectrum",
           "relative_error_bound", "round_errors"]

#: Unit roundoff of float64 (numpy's machine epsilon, 2^-52).

#: Relative errors and changes below this are at the rounding of the assembled models: they decide nothing.
ROUNDING_FLOOR = 1e-12

EPS = float(np.finfo(float).eps)

#: Factor on the first-order bound (see the module docstring: 2 covers every difference measured).
SAFETY = 2.0

#: A number is printed to a decimal place at least this many times its bound (see the module docstring).
MARGIN = 10.0

#: An eigenvalue of modulus above 1 1/s is bounded by at most this times its modulus (see :func:`round_eigenvalues`).
MODULUS_CAP = 1e-4


def spectrum_bounds(A, shift: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every eigenvalue of ``A`` by shift and invert, with its absolute error bound [1/s].

    Parameters
    ----------
    A : array (n, n)
        The state matrix.
    shift : float, optional
        The shift sigma (default :data:`vfm_analysis.linear.analysis.EIGEN_SHIFT`,
        that of :func:`vfm_analysis.linear.analysis.eigenvalues`).

    Returns
    -------
    (array (n,) complex, array (n,))
        The eigenvalues (from ``scipy.linalg.eig`` with both eigenvectors)
        and :data:`SAFETY` times the first-order bound of the module
        docstring (``inf`` for a defective eigenvalue, s = 0).
    """
    import scipy.linalg

    from vfm_analysis.linear.analysis import EIGEN_SHIFT

    sigma = EIGEN_SHIFT if shift is None else float(shift)
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix, got shape {A.shape}")
    n = A.shape[0]
    B = np.linalg.solve(A - sigma * np.eye(n), np.eye(n))
    mu, left, right = scipy.linalg.eig(B, left=True, right=True)
    lam = sigma + 1.0 / mu
    s = np.abs(np.sum(left.conj() * right, axis=0))
    solver = np.abs(lam - sigma) ** 2 * np.linalg.norm(B)
    entries = np.einsum("ij,ik,kj->j", np.abs(left), np.abs(A), np.abs(right))
    with np.errstate(divide="ignore", invalid="ignore"):
        first_order = EPS * ((solver + entries) / s + np.abs(lam))
    return lam, SAFETY * np.where(s > 0, first_order, np.inf)


def match_bounds(values, spectrum, bounds) -> np.ndarray:
    """The bound of each of ``values``: that of the nearest eigenvalue of ``spectrum`` (same matrix).

    Parameters
    ----------
    values : array_like (k,), complex
        Eigenvalues [1/s] whose bounds are wanted.
    spectrum : array_like (n,), complex
        Every eigenvalue of the matrix [1/s], as :func:`spectrum_bounds`
        returns them.
    bounds : array_like (n,)
        Their bounds [1/s].

    Returns
    -------
    ndarray (k,)
        The bound [1/s] of each of ``values`` (empty for no values).
    """
    values = np.asarray(values, dtype=complex).ravel()
    spectrum = np.asarray(spectrum, dtype=complex).ravel()
    if values.size == 0:
        return np.zeros(0)
    nearest = np.argmin(np.abs(values[:, None] - spectrum[None, :]), axis=1)
    return np.asarray(bounds, dtype=float)[nearest]


def eigenvalue_bounds(A, values, shift: float | None = None) -> np.ndarray:
    """Absolute error bound [1/s] of each of ``values``, eigenvalues of ``A`` by shift and invert.

    Parameters
    ----------
    A : array (n, n)
        The state matrix.
    values : array (k,), complex
        Eigenvalues of ``A`` as :func:`vfm_analysis.linear.analysis.eigenvalues`
        computed them (all or some, any order); each takes the bound of the
        nearest eigenvalue of :func:`spectrum_bounds`.
    shift : float, optional
        As for :func:`spectrum_bounds`.

    Returns
    -------
    array (k,)
        The bound of each value, in the order of ``values``.
    """
    return match_bounds(values, *spectrum_bounds(A, shift))


def eigenvalues_with_bounds(A) -> tuple[np.ndarray, np.ndarray]:
    """The eigenvalues of ``A`` (:func:`vfm_analysis.linear.analysis.eigenvalues`) and their bounds.

    Parameters
    ----------
    A : array (n, n)
        The state matrix [1/s].

    Returns
    -------
    values : ndarray (n,), complex
        The eigenvalues [1/s].
    bounds : ndarray (n,)
        The absolute error bound [1/s] of each (:func:`eigenvalue_bounds`).
    """
    from vfm_analysis.linear.analysis import eigenvalues

    values = eigenvalues(A)
    return values, eigenvalue_bounds(A, values)


def _exponent(bound: float) -> int:
    """The exponent k of the smallest power of ten 10^k at least ``bound`` (> 0, finite)."""
    k = math.ceil(math.log10(bound))
    return k - 1 if 10.0 ** (k - 1) >= bound else k


def floor_of(bound: float) -> float:
    """The rounding quantum of a number with this bound: the smallest power of ten at least MARGIN ``bound``.

    Parameters
    ----------
    bound : float
        Absolute error bound, positive and finite.

    Returns
    -------
    float
        The power of ten, in the bound's unit.
    """
    return float(f"1e{_exponent(MARGIN * float(bound))}")


def decimals(bound: float) -> int:
    """Decimal places a number with this bound carries (0 for a bound of 1 or more).

    Parameters
    ----------
    bound : float
        Absolute error bound, positive and finite.

    Returns
    -------
    int
        The decimal places of :func:`floor_of` (``bound``), at least 0.

    Examples
    --------
    >>> decimals(0.0005), decimals(3e-8), decimals(0.2)
    (2, 6, 0)
    """
    return max(0, -_exponent(MARGIN * float(bound)))


def significant_digits(value: float, bound: float, most: int = 17) -> int:
    """Significant digits of ``value`` above the decimal place of its ``bound`` (1 to ``most``).

    Parameters
    ----------
    value : float
        The number.
    bound : float
        Its absolute error bound (0, negative or not finite: ``most``
        digits).
    most : int, optional
        The most digits returned (default 17, all a double holds).

    Returns
    -------
    int
        The digits from the leading one down to the decimal place of
        :func:`floor_of` (``bound``); 1 for a zero or non-finite value.

    Examples
    --------
    >>> significant_digits(4.2e-6, 3e-9), significant_digits(0.0012, 1e-15, most=3)
    (2, 3)
    """
    value, bound = abs(float(value)), float(bound)
    if value == 0 or not math.isfinite(value):
        return 1
    if not math.isfinite(bound) or bound <= 0:
        return most
    return int(min(most, max(1, math.floor(math.log10(value)) - _exponent(MARGIN * bound) + 1)))


def round_to_bound(value: float, bound: float) -> float:
    """``value`` rounded to the decimal place of :func:`floor_of` (``bound``); 0 within its bound of 0.

    Non-finite values are returned unchanged; a value with an infinite or
    NaN bound is 0 (nothing of it is determined). The rounding is decimal
    (Python's ``round``), so the result prints with exactly its digits.

    Parameters
    ----------
    value : float
        The number.
    bound : float
        Its absolute error bound, in the unit of ``value`` (0 or less: no
        rounding).

    Returns
    -------
    float
        The rounded number.
    """
    value = float(value)
    bound = float(bound)
    if not math.isfinite(value):
        return value
    if not math.isfinite(bound) or abs(value) <= bound:
        return 0.0
    if bound <= 0:
        return value
    rounded = round(value, -_exponent(MARGIN * bound))
    return 0.0 if rounded == 0 else float(rounded)


def effective_bounds(values, bounds) -> np.ndarray:
    """The bounds used to round eigenvalues: at most :data:`MODULUS_CAP` |lambda| above a modulus of 1 1/s.

    The shift-and-invert bound of the fastest modes of a fine FD model,
    eps |lambda - sigma|^2 ||B||_F / s, exceeds their modulus (||B|| is set
    by the slowest mode, 1/sigma for the plant's rigid-body zeros), while
    their differences between BLAS kernels measured at N = 320 are at most
    3e-7 of it; rounded to that bound they would all be 0, drawn at the
    origin and counted as rigid-body modes. Capped, they keep their leading
    three digits (the decimal place at MARGIN times the cap), a thousand
    times above what was measured; their real parts, far below that place,
    are still 0 when the mode is undamped.

    Parameters
    ----------
    values : array_like, complex
        Eigenvalues [1/s].
    bounds : array_like
        Their bounds [1/s] (one, or one per value).

    Returns
    -------
    ndarray
        The capped bounds [1/s], one per value.
    """
    values = np.asarray(values, dtype=complex).ravel()
    bounds = np.broadcast_to(np.asarray(bounds, dtype=float), values.shape)
    modulus = np.abs(values)
    return np.where(modulus > 1.0, np.fmin(bounds, MODULUS_CAP * modulus), bounds)


def round_eigenvalues(values, bounds) -> np.ndarray:
    """Real and imaginary parts of each eigenvalue rounded to its bound (:func:`round_to_bound`).

    The bounds are capped first (:func:`effective_bounds`).

    Parameters
    ----------
    values : array_like, complex
        Eigenvalues [1/s].
    bounds : array_like
        Their bounds [1/s] (one, or one per value).

    Returns
    -------
    ndarray, complex
        The rounded eigenvalues [1/s], flat, in the order of ``values``.
    """
    values = np.asarray(values, dtype=complex).ravel()
    bounds = effective_bounds(values, bounds)
    return np.array([complex(round_to_bound(z.real, b), round_to_bound(z.imag, b))
                     for z, b in zip(values, bounds)], dtype=complex).reshape(values.shape)


def relative_error_bound(value_bound, reference, reference_bound=0.0):
    """Bound of |value - reference| / |reference| from the bounds of both: (b_v + b_r) / |reference|.

    Arrays broadcast; NaN where the reference is not finite or 0.

    Parameters
    ----------
    value_bound : float or array_like
        Absolute bound of the value, in the reference's unit.
    reference : float, complex or array_like
        The reference value.
    reference_bound : float or array_like, optional
        Absolute bound of the reference (default 0, an exact reference).

    Returns
    -------
    ndarray
        The bound of the relative error [-].
    """
    reference = np.abs(np.asarray(reference, dtype=complex))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (np.asarray(value_bound, dtype=float) + np.asarray(reference_bound, dtype=float)) / reference
    return np.where(np.isfinite(reference) & (reference > 0), out, np.nan)


def round_errors(errors, bounds) -> np.ndarray:
    """Nonnegative errors rounded to their bounds (:func:`round_to_bound`); NaN stays NaN.

    Parameters
    ----------
    errors : array_like
        The errors (relative [-] or absolute).
    bounds : array_like
        Their bounds, in the same unit, broadcast against ``errors``.

    Returns
    -------
    ndarray
        The rounded errors, in the shape of ``errors``; non-finite ones
        unchanged.
    """
    errors = np.asarray(errors, dtype=float)
    bounds = np.broadcast_to(np.asarray(bounds, dtype=float), errors.shape)
    flat = [e if not math.isfinite(e) else round_to_bound(e, b) for e, b in zip(errors.ravel(), bounds.ravel())]
    return np.array(flat, dtype=float).reshape(errors.shape)


def round_spectrum(values, rtol: float) -> np.ndarray:
    """Eigenvalues computed without their eigenvectors, each rounded to the normwise bound rtol max|s|.

    For a spectrum from a dense eigensolver whose condition numbers were not
    computed (the spillover study's loops): a backward-stable solver moves
    an eigenvalue by about eps kappa ||A||, with ||A|| ~ max|s| for these
    first-order forms, and ``rtol`` bounds eps kappa (the study's own
    stability tolerance, :data:`vfm_analysis.spillover.models.STABILITY_RTOL`).
    NaN and infinite values are kept.

    Parameters
    ----------
    values : array_like, complex
        Eigenvalues [1/s].
    rtol : float
        Relative bound [-]: every value's bound is rtol times the largest
        finite modulus (at least 1 1/s).

    Returns
    -------
    ndarray, complex
        The rounded eigenvalues [1/s], in the shape of ``values``.

    Examples
    --------
    >>> round_spectrum([-2.1315942 + 0j, 3e-12 + 1.4e6j], 1e-10).tolist()
    [(-2.13+0j), 1400000j]
    """
    values = np.asarray(values, dtype=complex)
    finite = values[np.isfinite(values)]
    bound = float(rtol) * float(np.max(np.abs(finite), initial=1.0))
    return round_eigenvalues(values, bound).reshape(values.shape)
