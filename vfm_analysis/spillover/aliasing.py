"""The physical frequency of a sampled loop's eigenvalue, read from its eigenvector.

A sampled loop's one-period map has eigenvalues z = exp(s T): s is known only
modulo 2 pi i / T, and the principal value log(z) / T has |Im s| <= pi / T (the
alias). The branch s_k = (log z + 2 pi i k) / T that is the mode's physical
frequency is told by its shape: between two samples the link moves under the
loop's continuous part (its own stiffness; with ``passive_piezo`` the layer's
c2 w_xx too), so a mode whose link part lies mostly in one clamped-link mode
phi_j oscillates near that mode's frequency omega_j (the held forces are
constant over a period and shift it only by the loop's gains). The eigenvector
v of z gives the link's displacement w and velocity w_t at the sample instant;
their modal coordinates a = Phi^T M w, b = Phi^T M w_t give each mode's
energy E_j = omega_j^2 |a_j|^2 + |b_j|^2, and the dominant mode's omega_j
picks the branch whose |Im s_k| is nearest.

The pick is *placed* only when it is clear: the dominant mode carries at least
:data:`DOMINANT_SHARE` of the link's modal energy and omega_j is at most
:data:`BRANCH_MARGIN` times as far from the chosen branch as from the next
one. Otherwise the principal value is kept and marked unplaced: its |s| is a
lower bound of the physical frequency, no more.

Examples
--------
>>> import numpy as np
>>> T = 1e-3                        # a mode at 5000 rad/s seen at 1 kHz: its alias is at 5000 - 2 pi / T
>>> s_true = -1.0 + 5000j
>>> z = np.exp(s_true * T)
>>> s, placed = branch(z, T, 4800.0)
>>> bool(abs(s - s_true) < 1e-6), placed, round(abs(np.log(z).imag / T))
(True, True, 1283)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["DOMINANT_SHARE", "BRANCH_MARGIN", "Unwrapped", "branch", "link_modes", "modal_frequency", "unwrap"]

#: The dominant clamped-link mode carries at least this share of the link's modal energy for a placed branch.
DOMINANT_SHARE = 0.5
#: The dominant mode's frequency is at most this fraction of the way to the next branch for a placed branch.
BRANCH_MARGIN = 0.5


def branch(z: complex, period: float, omega_rad_s: float) -> tuple[complex, bool]:
    """The branch s = (log z + 2 pi i k) / T whose |Im s| is nearest ``omega_rad_s``, and whether it is clear.

    Parameters
    ----------
    z : complex
        An eigenvalue of the one-period map (nonzero).
    period : float
        T [s].
    omega_rad_s : float
        The frequency the mode's shape gives [rad/s] (non-negative).

    Returns
    -------
    s : complex
        The branch [1/s] (of z and its conjugate, conjugate branches; of a real z, the one with Im >= 0).
    clear : bool
        The nearest branch is at most :data:`BRANCH_MARGIN` times the distance of the next.
    """
    z = complex(z)
    if z == 0 or not np.isfinite(z):
        raise ValueError(f"z must be finite and nonzero, got {z!r}")
    if not (period > 0 and np.isfinite(period)):
        raise ValueError(f"period must be positive, got {period!r}")
    if not (omega_rad_s >= 0 and np.isfinite(omega_rad_s)):
        raise ValueError(f"omega_rad_s must be finite and non-negative, got {omega_rad_s!r}")
    log = np.log(z)
    k_max = int(np.ceil(omega_rad_s * period / (2 * np.pi))) + 2
    k = np.arange(-k_max, k_max + 1)
    imag = (log.imag + 2 * np.pi * k) / period          # every branch, signed
    dist = np.abs(np.abs(imag) - omega_rad_s)
    order = np.lexsort((imag < 0, dist))                # nearest first; of two equally near, Im >= 0
    chosen = float(imag[order[0]])
    # the next branch with another frequency (theta = 0 or pi repeats |Im s| for k and -k or -k - 1)
    others = [i for i in order[1:] if not np.isclose(abs(imag[i]), abs(chosen), rtol=0, atol=1e-9 / period)]
    clear = bool(not others or dist[order[0]] <= BRANCH_MARGIN * dist[others[0]])
    return complex(log.real / period, chosen), clear


@dataclass(frozen=True)
class _Modes:
    omega: np.ndarray     # clamped-link frequencies [rad/s], ascending
    phi: np.ndarray       # mass-orthonormal shapes (n, n)
    mass: np.ndarray


def link_modes(truth, *, passive_piezo: bool) -> _Modes:
    """The clamped-link modes the link moves in between samples: stiffness EI_eff, plus c2 w_xx when passive.

    Parameters
    ----------
    truth : PlantModel
        The FD truth of the sampled loop.
    passive_piezo : bool
        Whether the layer supplies c2 w_xx continuously (the link then has EI between samples).

    Returns
    -------
    _Modes
        Frequencies [rad/s], mass-orthonormal shapes and the link's mass matrix.
    """
    pl = truth.params.plant
    rigidity = pl.EI if passive_piezo else pl.EI_eff
    omega2, phi = scipy.linalg.eigh(rigidity * truth.ops.bending, truth.ops.mass)
    return _Modes(np.sqrt(np.clip(omega2, 0.0, None)), phi, np.asarray(truth.ops.mass))


def modal_frequency(vector: np.ndarray, modes: _Modes, nq: int) -> tuple[float, float]:
    """(frequency of the dominant clamped-link mode [rad/s], its share of the link's modal energy [-]).

    Parameters
    ----------
    vector : ndarray
        Eigenvector of the one-period map: (q, q_t, w_prev) with q = (theta, r, w_1..w_n).
    modes : _Modes
        :func:`link_modes`.
    nq : int
        Generalised coordinates of the truth.

    Returns
    -------
    tuple of float
    """
    n = modes.phi.shape[0]
    w = vector[2:2 + n]
    wt = vector[nq + 2:nq + 2 + n]
    a = modes.phi.T @ (modes.mass @ w)
    b = modes.phi.T @ (modes.mass @ wt)
    energy = modes.omega**2 * np.abs(a) ** 2 + np.abs(b) ** 2
    total = float(energy.sum())
    if not total > 0:
        return 0.0, 0.0
    j = int(np.argmax(energy))
    return float(modes.omega[j]), float(energy[j] / total)


@dataclass(frozen=True)
class Unwrapped:
    """A sampled loop's eigenvalue on its physical branch.

    Parameters
    ----------
    principal : complex
        log(z) / T [1/s].
    physical : complex
        The branch the shape picks [1/s] (the principal value where not placed).
    placed : bool
        The branch is clear (module text).
    omega_shape_rad_s : float
        The dominant clamped-link mode's frequency [rad/s].
    share : float
        Its share of the link's modal energy [-].
    """

    principal: complex
    physical: complex
    placed: bool
    omega_shape_rad_s: float
    share: float


def _eigenvector(matrix: np.ndarray, z: complex) -> np.ndarray:
    """The eigenvector of ``matrix`` for its eigenvalue nearest ``z``, by inverse iteration shifted at ``z``.

    Iterates (one factorisation, a triangular solve per step) until the residual of the Rayleigh
    quotient is below 1e-10 of the matrix's norm, at most 30 steps.
    """
    n = matrix.shape[0]
    A = matrix.astype(complex)
    shift = z + 1e-10 * max(abs(z), 1e-300) * (1 + 1j)   # off the eigenvalue itself: a regular factorisation
    lu = scipy.linalg.lu_factor(A - shift * np.eye(n), check_finite=False)
    scale = max(float(np.linalg.norm(A, 1)), 1e-300)
    v = np.ones(n, dtype=complex) / np.sqrt(n)
    for _ in range(30):
        v = scipy.linalg.lu_solve(lu, v, check_finite=False)
        v /= np.linalg.norm(v)
        Av = A @ v
        lam = np.vdot(v, Av)
        if np.linalg.norm(Av - lam * v) <= 1e-10 * scale:
            break
    return v


def _eigenvalue(matrix: np.ndarray, z: complex) -> complex:
    """The eigenvalue of ``matrix`` nearest ``z`` (the Rayleigh quotient of :func:`_eigenvector`)."""
    v = _eigenvector(matrix, z)
    return complex(np.vdot(v, matrix @ v) / np.vdot(v, v))


def unwrap(matrix: np.ndarray, period: float, eigenvalues, truth, *, passive_piezo: bool) -> list[Unwrapped]:
    """Each of ``eigenvalues`` (principal s = log(z) / T of ``matrix``) on its physical branch.

    Parameters
    ----------
    matrix : ndarray
        The one-period map (:func:`~vfm_analysis.spillover.passive.sampled_loop`), state (x_k, w_{k-1}).
    period : float
        T [s].
    eigenvalues : array_like
        Principal values s [1/s] of some of its eigenvalues.
    truth : PlantModel
        The FD truth it was built on.
    passive_piezo : bool
        Its piezo form (:func:`link_modes`).

    Returns
    -------
    list of Unwrapped
    """
    modes = link_modes(truth, passive_piezo=passive_piezo)
    nq = truth.nq
    out = []
    for s in np.atleast_1d(np.asarray(eigenvalues, dtype=complex)):
        z = np.exp(s * period)
        v = _eigenvector(matrix, z)
        omega, share = modal_frequency(v, modes, nq)
        physical, clear = branch(z, period, omega)
        placed = bool(clear and share >= DOMINANT_SHARE)
        out.append(Unwrapped(complex(s), physical if placed else complex(s), placed, omega, share))
    return out


#: The unstable eigenvalues of a sampled loop put on their physical branch (the rightmost ones; each costs a
#: factorisation of the one-period map on every grid). The others keep their principal value and are unplaced.
UNWRAPPED = 4


def one_period_map(loop, truth) -> np.ndarray:
    """The one-period map of a sampled loop of the study (``SampledLoopSpec``) on ``truth``.

    Parameters
    ----------
    loop : SampledLoopSpec
        The sampled loop (its rate, piezo form, filter and cutoff).
    truth : PlantModel
        An FD truth.

    Returns
    -------
    ndarray
        :attr:`~vfm_analysis.spillover.passive.SampledLoop.matrix`.
    """
    from vfm_analysis.spillover.passive import sampled_loop

    return sampled_loop(truth, loop.sample_rate, passive_piezo=getattr(loop, "passive_piezo", False),
                        filter=loop.filter, cutoff_hz=getattr(loop, "cutoff_hz", None)).matrix


def _nearest_z(target: complex, spectrum: np.ndarray, period: float) -> complex:
    """The eigenvalue of ``spectrum`` (principal values [1/s]) nearest ``target`` on the unit-circle side: in z."""
    z = np.exp(spectrum * period)
    return complex(spectrum[int(np.argmin(np.abs(z - np.exp(target * period))))])


def physical_spectra(loop, params, spectra: dict, *, count: int = UNWRAPPED) -> tuple[dict, set]:
    """A sampled loop's spectra on several grids with its rightmost unstable eigenvalues on their physical branch.

    The ``count`` rightmost unstable eigenvalues (Im >= 0) of the finest grid, and on each coarser grid
    the eigenvalue nearest in z to the previous grid's, are replaced (with their conjugates) by their
    physical branch (:func:`unwrap`, on the one-period map of that grid's FD truth); each grid's
    others stay principal values.

    Parameters
    ----------
    loop : SampledLoopSpec
        The sampled loop.
    params : Params
        The parameters of its FD truths (their own structural damping).
    spectra : dict
        N -> principal eigenvalues s [1/s] of the loop on that grid.
    count : int
        How many unstable eigenvalues to place.

    Returns
    -------
    spectra : dict
        N -> eigenvalues [1/s] with the placed ones on their branch.
    placed : set of complex
        The finest grid's placed eigenvalues, folded to Im >= 0 (the others are unplaced).
    """
    from vfm_analysis.spillover.models import plant_model, stability_tolerance

    period = 1.0 / float(loop.sample_rate)
    grids = sorted(spectra)
    out = {n: np.array(spectra[n], dtype=complex) for n in grids}
    finest = out[grids[-1]]
    tol = stability_tolerance(finest)
    candidates = finest[(finest.real > tol) & (finest.imag >= 0)]
    targets = [complex(s) for s in candidates[np.argsort(-candidates.real)][:count]]
    placed = set()
    if not targets:
        return out, placed
    truths = {n: plant_model("fd", int(n), params) for n in grids}
    maps = {n: one_period_map(loop, truths[n]) for n in grids}
    passive = bool(getattr(loop, "passive_piezo", False))
    for target in targets:
        current = target
        for i, n in enumerate(reversed(grids)):
            spec = out[n]
            if i > 0:
                current = _nearest_z(current, np.asarray(spectra[n], dtype=complex), period)
            u = unwrap(maps[n], period, [current], truths[n], passive_piezo=passive)[0]
            j = int(np.argmin(np.abs(spec - current)))
            spec[j] = u.physical
            if abs(current.imag) > 0:
                k = int(np.argmin(np.abs(spec - np.conj(current))))
                if k != j:
                    spec[k] = np.conj(u.physical)
            if i == 0 and u.placed:
                placed.add(complex(u.physical.real, abs(u.physical.imag)))
            current = u.principal
    return out, placed
