"""Critical structural damping and convergence in N of every closed loop of the spillover study.

A *loop* (:class:`LoopSpec`) is what is closed around a truth: a truncation
design (any :class:`~vfm_analysis.spillover.models.Controller`, whatever
reduction its design model came from) or a realisation of the paper's law
(distributed, on patches, collocated, sampled). Given a truth
:class:`~vfm_analysis.spillover.models.PlantModel`, a loop has closed-loop
eigenvalues; giving the truth's link structural damping (Kelvin-Voigt eta
or modal zeta, :meth:`PlantModel.damped`) moves them.

:func:`critical_damping` finds the smallest damping for which the loop is
stable on the truth, by bisection on the spectral abscissa: 0 when it is
stable undamped, None when it is unstable over the whole range tried.
:func:`convergence` repeats the undamped spectral abscissa and both critical
dampings on a list of FD grids.

"Stable" means spectral abscissa <= :func:`~vfm_analysis.spillover.models.stability_tolerance`
(1e-10 max|s|): the undamped residual modes of a passive loop are marginal,
and rounding puts their real parts at +/- 1e-9 1/s.

Examples
--------
>>> from vfm_analysis import paper
>>> from vfm_analysis.spillover import models as sp
>>> truth = sp.plant_model("fd", 20, paper())
>>> loop = LoopSpec.weak_form("free_end")
>>> critical_damping(loop, truth, "eta").value
0.0
"""

from __future__ import annotations

import contextlib
import ctypes
from dataclasses import dataclass

import numpy as np

from vfm_analysis.spillover import models as sp

__all__ = ["single_threaded_blas", "ETA_MAX", "ZETA_MAX", "ETA_MIN", "ZETA_MIN", "BISECTION_RTOL", "CONVERGENCE_RTOL",
           "RATE_FLOOR", "LoopSpec", "CriticalDamping", "critical_damping", "Convergence", "convergence",
           "abscissa_of"]

#: Largest Kelvin-Voigt time constant tried [s] (above any metal link: see reports/spillover.md).
ETA_MAX = 1e-3
#: Largest modal damping ratio tried [-].
ZETA_MAX = 1.0
#: Smallest values tried; a loop stable there is reported with that value (an upper bound).
ETA_MIN = 1e-12
ZETA_MIN = 1e-9
#: Relative width of the final bisection bracket (in log scale: the answer is within 5 %).
BISECTION_RTOL = 0.05
#: Two grids agree when their values differ by at most this fraction (rates, critical damping).
CONVERGENCE_RTOL = 0.1
#: Spectral abscissae below this size [1/s] (time constants beyond 1000 s) count as marginal: two such
#: values agree whatever their ratio (they are weakly damped undamped-limit modes, or rounding).
RATE_FLOOR = 1e-3


def _blas_thread_controls():
    """(get, set) function pairs of every OpenBLAS loaded in this process (numpy's and scipy's)."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as f:
            paths = sorted({line.split()[-1] for line in f if "openblas" in line.lower() and ".so" in line})
    except OSError:  # not Linux: leave the thread counts alone
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, put in (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                         ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                         ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
                         ("openblas_get_num_threads", "openblas_set_num_threads")):
            if hasattr(lib, get) and hasattr(lib, put):
                out.append((getattr(lib, get), getattr(lib, put)))
                break
    return out


@contextlib.contextmanager
def single_threaded_blas():
    """Run the block with one OpenBLAS thread (restored afterwards).

    The study solves thousands of small dense eigenproblems (170 to 1300
    states); a multithreaded BLAS gains nothing on them and, on a loaded
    machine, oversubscription makes each one up to 100 times slower. Uses
    threadpoolctl when installed, else the OpenBLAS libraries found in the
    process; a no-op where neither applies. Results do not depend on it.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        threadpool_limits = None
    if threadpool_limits is not None:
        with threadpool_limits(1):
            yield
        return
    controls = _blas_thread_controls()
    saved = [get() for get, _ in controls]
    for _, put in controls:
        put(1)
    try:
        yield
    finally:
        for (_, put), n in zip(controls, saved):
            put(n)


@dataclass(frozen=True)
class LoopSpec:
    """A closed loop to put around any truth: a truncation design or a realisation of the paper's law.

    Parameters
    ----------
    kind : str
        ``lqr_observer``, ``modal_pd`` (or any design family) for a
        ``controller``; ``paper``, ``paper_patches``, ``paper_sampled`` for the
        paper's law.
    controller : Controller or None
        The truncation design (None for the paper's law).
    realisation : str or None
        One of :data:`~vfm_analysis.spillover.models.REALISATIONS`.
    patches : int or None
        Piezo patch count (None: distributed).
    sample_rate : float or None
        [Hz].
    filter : str or None
        Sampled only: :data:`~vfm_analysis.spillover.models.SAMPLING_FILTERS`.
    """

    kind: str
    controller: object = None
    realisation: str | None = None
    patches: int | None = None
    sample_rate: float | None = None
    filter: str | None = None

    @classmethod
    def design(cls, controller) -> LoopSpec:
        """A truncation design (any reduction of its design model).

        Parameters
        ----------
        controller : Controller
            The design (its ``kind`` names the loop).

        Returns
        -------
        LoopSpec
        """
        return cls(controller.kind, controller)

    @classmethod
    def paper_law(cls) -> LoopSpec:
        """The paper's closed loop (11), (13), (38) as the simulator has it."""
        return cls("paper", realisation="free_end")

    @classmethod
    def weak_form(cls, realisation: str, patches: int | None = None) -> LoopSpec:
        """The law through the piezo's weak form (:func:`~vfm_analysis.spillover.models.realisation_matrices`).

        Parameters
        ----------
        realisation : str
            One of :data:`~vfm_analysis.spillover.models.REALISATIONS`.
        patches : int, optional
            Patch count (None: distributed).

        Returns
        -------
        LoopSpec
        """
        return cls("paper_patches", realisation=realisation, patches=patches)

    @classmethod
    def sampled(cls, sample_rate: float, filter: str | None = None) -> LoopSpec:
        """The free-end law sampled with zero-order hold.

        Parameters
        ----------
        sample_rate : float
            [Hz].
        filter : str, optional
            One of :data:`~vfm_analysis.spillover.models.SAMPLING_FILTERS`.

        Returns
        -------
        LoopSpec
        """
        return cls("paper_sampled", realisation="free_end", sample_rate=float(sample_rate), filter=filter)

    @property
    def needs_fd(self) -> bool:
        """The paper's law is defined on the FD grid only."""
        return self.controller is None

    def eigenvalues(self, truth: sp.PlantModel) -> np.ndarray:
        """Closed-loop eigenvalues [1/s] on ``truth`` (sampled: log(z)/T).

        Parameters
        ----------
        truth : PlantModel
            The plant the loop is closed around.

        Returns
        -------
        ndarray
            Complex eigenvalues s [1/s].
        """
        if self.controller is not None:
            return sp.design_eigenvalues(self.controller, truth)
        if self.kind == "paper":
            from vfm_analysis.linear import models

            A = models.state_space("proposed", "fd", truth.params, intervals=truth.size).A
            return np.linalg.eigvals(A)
        if self.kind == "paper_patches":
            return sp.realisation_eigenvalues(truth, self.realisation, self.patches)
        return sp.sampled_eigenvalues(truth, self.sample_rate, self.filter)[0]

    def matrix(self, truth: sp.PlantModel, discretisation: str = "van_loan") -> tuple[np.ndarray, float | None]:
        """(closed-loop matrix, sample period [s] or None) whose eigenvalues :meth:`eigenvalues` gives.

        Continuous loops: A with eigenvalues s [1/s]; sampled: the one-period map with eigenvalues
        z = exp(s T). The same matrices as :meth:`eigenvalues` builds (what the tracked decisions of
        :func:`critical_damping` follow by shift-invert). ``discretisation`` (sampled only): see
        :func:`~vfm_analysis.spillover.models.sampled_closed_loop`.

        Parameters
        ----------
        truth : PlantModel
            The plant the loop is closed around.
        discretisation : {"van_loan", "inverse"}
            Sampled loops only.

        Returns
        -------
        tuple of (ndarray, float or None)
            The matrix and the sample period [s] (None for a continuous loop).
        """
        if self.controller is not None:
            return sp._close_loop(self.controller, truth), None
        if self.kind == "paper":
            from vfm_analysis.linear import models

            return models.state_space("proposed", "fd", truth.params, intervals=truth.size).A, None
        if self.kind == "paper_patches":
            M, D, K = sp.realisation_matrices(truth, self.realisation, self.patches)
            return sp._first_order(M, D, K, np.zeros((M.shape[0], 1)))[0], None
        cutoff = 2 * np.pi * self.sample_rate / 10 if self.filter == "modal_lowpass" else None
        period = 1.0 / self.sample_rate
        closed, _ = sp.sampled_closed_loop(truth, period, filter_cutoff_rad_s=cutoff, discretisation=discretisation)
        return closed, period

    def evaluate(self, truth: sp.PlantModel):
        """The spillover measures of the loop on ``truth``.

        Parameters
        ----------
        truth : PlantModel
            The plant the loop is closed around.

        Returns
        -------
        DesignEvaluation or PaperEvaluation
        """
        if self.controller is not None:
            return sp.evaluate(self.controller, truth)
        if self.kind == "paper":
            return sp.paper_on_truth(truth=truth)
        if self.kind == "paper_patches":
            return sp.paper_patches(patches=self.patches, realisation=self.realisation, truth=truth)
        return sp.paper_sampled(sample_rate=self.sample_rate, filter=self.filter, truth=truth)


def _abscissa(loop: LoopSpec, truth: sp.PlantModel) -> tuple[float, float]:
    """(spectral abscissa, stability tolerance) [1/s]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = loop.eigenvalues(truth)
    return abscissa_of(s)


def abscissa_of(eigenvalues) -> tuple[float, float]:
    """(spectral abscissa, stability tolerance) [1/s] of closed-loop eigenvalues (the finite ones).

    What :func:`critical_damping` decides stability from; given the
    eigenvalues of an evaluation (:meth:`LoopSpec.evaluate` solves the same
    eigenproblem as :meth:`LoopSpec.eigenvalues`), it is the same pair without
    solving again.

    Parameters
    ----------
    eigenvalues : array_like
        Closed-loop eigenvalues s [1/s].

    Returns
    -------
    tuple of float
        (spectral abscissa, stability tolerance) [1/s].

    Examples
    --------
    >>> abscissa_of(np.array([-1.0 + 2j, -1.0 - 2j, -3.0]))  # tolerance 1e-10 max|s|
    (-1.0, 3e-10)
    """
    s = np.asarray(eigenvalues)
    s = s[np.isfinite(s)]
    return float(np.max(s.real)), sp.stability_tolerance(s)


@dataclass(frozen=True)
class CriticalDamping:
    """The smallest structural damping of the truth's link for which a loop is stable.

    Parameters
    ----------
    which : {"eta", "zeta"}
        Kelvin-Voigt time constant [s] or modal damping ratio [-]; the other
        one is held at the truth's value.
    value : float or None
        0: stable undamped; positive: the smallest value found stable (within
        :data:`BISECTION_RTOL`; ``lower`` when already stable there); None:
        unstable up to ``upper``.
    lower, upper : float
        The range searched.
    marginal : bool
        ``value == 0`` with the undamped spectral abscissa above -:data:`RATE_FLOOR`
        (modes the loop leaves undamped or nearly so: time constants beyond 1000 s).
    abscissa_undamped : float
        Spectral abscissa at the truth's own damping [1/s].
    regains_instability : bool
        A decade point above ``value`` was found unstable (stability not
        monotone in the damping).
    evaluations : int
        Eigenvalue problems solved (dense or by shift-invert).
    proved : int
        Of those, the decisions "unstable" proved by a followed eigenvalue without a dense
        eigensolve (:func:`critical_damping`'s tracking; the result is the same without).
    """

    which: str
    value: float | None
    lower: float
    upper: float
    marginal: bool
    abscissa_undamped: float
    regains_instability: bool
    evaluations: int
    proved: int = 0

    def as_dict(self) -> dict:
        """The JSON object of the result (``value`` rounded to 3 significant digits, None if not found).

        Returns
        -------
        dict
        """
        return {"value": _round(self.value), "lower": self.lower, "upper": self.upper, "marginal": self.marginal,
                "regains_instability": self.regains_instability}


def _round(value, digits: int = 3):
    """Float rounded to ``digits`` significant digits (committed outputs identical on every machine)."""
    if value is None or not np.isfinite(value):
        return None
    return float(f"{value:.{digits}g}")


#: Eigenvalues followed by shift-invert between two decisions of a search (the rightmost unstable ones).
TRACKED = 2
#: A tracked eigenvalue proves instability when its real part exceeds this many times the largest
#: stability tolerance the dense spectrum can have (a rigorous bound, see :class:`_Tracker`).
TRACKING_MARGIN = 10.0
#: Arnoldi restarts allowed to a followed eigenvalue (near its shift it converges in one or two; a cluster
#: there would make ARPACK iterate long: the decision then goes to the dense spectrum).
TRACKING_RESTARTS = 5
#: Relative residual ||A v - lambda v|| / (||A|| ||v||) (balanced coordinates) below which a followed
#: eigenpair is accepted.
TRACKING_RESIDUAL = 1e-10
#: Eigenvector condition number assumed in the balanced coordinates (measured up to ~1e4 for these loops,
#: see :func:`~vfm_analysis.spillover.models.stability_tolerance`), times a safety of 100: an eigenpair proves
#: instability only if this times its residual is below its growth rate's excess over the threshold.
TRACKING_CONDITION = 1e6
#: A sampled loop's decision is taken on the cheaper one-period map (``discretisation="inverse"``,
#: equal to rounding) when its abscissa is below this fraction of the tolerance or above its inverse
#: times it; in between on the Van Loan map itself. Measured at N = 80 and 320, 1e3 to 1e5 Hz: the two
#: maps' abscissae differ by at most 4e-2 tolerances, their tolerances by 3 % (the fastest decaying
#: eigenvalues, z near 0, set max|s|).
SAMPLED_MARGIN = 0.5
#: |z| below which a sampled loop's eigenvalue is dropped (as in
#: :func:`~vfm_analysis.spillover.models.sampled_eigenvalues`).
_Z_FLOOR = 1e-300


def _period(loop) -> float | None:
    """The sample period [s] of a sampled loop (its matrix's eigenvalues are z = exp(s T)), else None."""
    rate = getattr(loop, "sample_rate", None)
    return None if rate is None else 1.0 / rate


class _Tracker:
    """Proofs of instability from a few eigenvalues followed by shift-invert (no dense eigensolve).

    A search's decisions are (un)stable by the dense spectrum (:func:`abscissa_of`). A decision
    "unstable" is also proved by a single eigenvalue: if an eigenpair (lambda, v) of the loop's matrix
    has a small residual (it is an exact eigenpair of A + E, ||E|| ~ 1e-10 ||A||, as good as the dense
    solver's backward error) and Re s(lambda) exceeds :data:`TRACKING_MARGIN` times an upper bound of the
    dense stability tolerance, then the dense spectral abscissa exceeds that tolerance too. So every
    "unstable" decision taken here is the dense one; "stable" can only be decided densely (an
    eigenvalue not followed might be unstable) and so is every case where the proof is not reached.
    The bound: continuous loops, tolerance = 1e-10 max|s| <= 1e-10 ||B||_1 with B the balanced A
    (similar to A); sampled, |s| = |log z| / T <= (|log 1e-300| + pi) / T.

    Seeds are the rightmost unstable eigenvalues (upper half plane) of the last spectrum found
    unstable, dense or tracked; each decision factorises A - sigma I once per seed, shifted at the seed.
    """

    def __init__(self, loop):
        self.loop = loop
        self.seeds = []  # (eigenvalue of the matrix, eigenvector or None)
        # A loop whose eigenvalues come from elsewhere than its matrix (a subclass that overrides
        # eigenvalues alone, e.g. a delay line's collocation) is decided by its own eigenvalues only.
        kind = type(loop)
        own_eigenvalues = getattr(kind, "eigenvalues", None) is not LoopSpec.eigenvalues
        own_matrix = getattr(kind, "matrix", None) is not LoopSpec.matrix
        self.usable = hasattr(loop, "matrix") and (own_matrix or not own_eigenvalues)
        self.proofs = 0
        self.scale = None

    def seed_from_spectrum(self, eigenvalues) -> None:
        """Seeds from a dense spectrum s [1/s] (:meth:`LoopSpec.eigenvalues`; sampled: z = exp(s T))."""
        s = np.asarray(eigenvalues)
        s = s[np.isfinite(s) & (s.imag >= 0)]
        order = np.argsort(-s.real)[:TRACKED]
        period = _period(self.loop)
        self.seeds = [(complex(s[i]) if period is None else complex(np.exp(s[i] * period)), None)
                      for i in order if s[i].real > 0]

    def proves_unstable(self, A: np.ndarray, period: float | None) -> bool:
        """Whether a tracked eigenvalue proves the loop of matrix ``A`` unstable (seeds updated if so)."""
        if not self.usable or not self.seeds or not np.all(np.isfinite(A)):
            return False
        import scipy.linalg
        import scipy.sparse.linalg

        if self.scale is None or self.scale.shape[0] != A.shape[0]:  # a diagonal similarity, found once
            self.scale = scipy.linalg.matrix_balance(A, permute=False, separate=True)[1][0]
        # rho(A) = rho(T^-1 A T) <= ||T^-1 A T||_1 for T = diag(scale): a rigorous bound of max|s|.
        norm = float(np.max(np.sum(np.abs(A) * (self.scale[None, :] / self.scale[:, None]), axis=0)))
        size = norm if period is None else (abs(np.log(_Z_FLOOR)) + np.pi) / period
        threshold = TRACKING_MARGIN * sp.STABILITY_RTOL * max(size, 1.0)
        Ac = A.astype(complex)
        found = []
        for sigma, v0 in self.seeds:
            try:
                w, v = scipy.sparse.linalg.eigs(Ac, k=1, sigma=sigma, which="LM", v0=v0, ncv=8,
                                                maxiter=TRACKING_RESTARTS)
            except (scipy.sparse.linalg.ArpackError, scipy.sparse.linalg.ArpackNoConvergence,
                    np.linalg.LinAlgError, ValueError):
                continue
            lam, vec = complex(w[0]), v[:, 0]
            # (lam, vec) is an exact eigenpair of A + E, ||E|| = ||r|| / ||v|| in the balanced coordinates
            # (those of LAPACK's dense solve); an eigenvalue of A lies within kappa ||E|| of lam.
            residual = (np.linalg.norm((A @ vec - lam * vec) / self.scale)
                        / np.linalg.norm(vec / self.scale))
            if period is not None:
                if abs(lam) <= _Z_FLOOR:
                    continue
                rate = np.log(abs(lam)) / period
            else:
                rate = lam.real
            if not np.isfinite(residual) or residual > TRACKING_RESIDUAL * norm:
                continue  # not converged
            if rate > threshold + TRACKING_CONDITION * residual:
                found.append((rate, lam if lam.imag >= 0 else lam.conjugate(),
                              vec if lam.imag >= 0 else vec.conjugate()))
        if not found:
            return False
        found.sort(key=lambda f: -f[0])
        self.seeds = [(lam, vec) for _, lam, vec in found]
        self.proofs += 1
        return True


def _eigenvalues_of(A: np.ndarray, period: float | None) -> np.ndarray:
    """The closed-loop eigenvalues [1/s] of :meth:`LoopSpec.matrix`'s output, as :meth:`LoopSpec.eigenvalues`
    computes them (the same operations: the same numbers)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if period is None:
            return np.linalg.eigvals(A)
        z = np.linalg.eigvals(A)
        z = z[np.abs(z) > 1e-300]
        return np.log(z.astype(complex)) / period


def critical_damping(loop: LoopSpec, truth: sp.PlantModel, which: str, *, lower: float | None = None,
                     upper: float | None = None, guess: float | None = None,
                     undamped: tuple[float, float] | None = None, spectrum=None,
                     tracking: bool = True) -> CriticalDamping:
    """Smallest eta [s] or zeta [-] making ``loop`` stable on ``truth``, by bisection in log scale.

    Stable at the truth's own damping -> 0; unstable at ``upper`` -> None;
    stable already at ``lower`` -> ``lower``; otherwise a bracket
    (unstable, stable) is bisected in log scale down to a relative width
    :data:`BISECTION_RTOL` and its stable end returned. The bracket starts
    as (lower, upper), or, with ``guess`` (the value on a coarser grid),
    as guess / 1.1 .. 1.1 guess widened by decades until it brackets. Then,
    with or without a guess, the loop is checked at 10 times the answer
    (``regains_instability``: stability is not assumed monotone in the
    damping, only tested there and at ``upper``).

    Every decision is the dense spectrum's (:func:`abscissa_of`); with
    ``tracking`` an "unstable" one is first tried from the few rightmost
    unstable eigenvalues followed by shift-invert (:class:`_Tracker`: a proof
    of instability, never a guess of stability), which is cheaper than a
    dense eigensolve; a sampled loop's decisions are instead taken on its
    cheaper one-period map (:data:`SAMPLED_MARGIN`; followed eigenvalues of its
    z-spectrum cost as much as the dense solve). The result is the same with
    or without tracking.

    Parameters
    ----------
    loop : LoopSpec
    truth : PlantModel
    which : {"eta", "zeta"}
    lower, upper : float, optional
        Defaults :data:`ETA_MIN`, :data:`ETA_MAX` or :data:`ZETA_MIN`, :data:`ZETA_MAX`.
    guess : float, optional
        Expected answer (positive), to start from a narrow bracket.
    undamped : (float, float), optional
        The spectral abscissa [1/s] and stability tolerance of ``loop`` on
        ``truth`` itself when already known (the caller's evaluation of the
        same eigenproblem, :func:`abscissa_of`): it is not solved again.
    spectrum : array, optional
        The closed-loop eigenvalues [1/s] on ``truth`` (:meth:`LoopSpec.eigenvalues`)
        when known: the first eigenvalues followed.
    tracking : bool, optional
        Prove "unstable" decisions from followed eigenvalues where possible (default True).

    Returns
    -------
    CriticalDamping
    """
    if which not in ("eta", "zeta"):
        raise ValueError(f"which must be 'eta' or 'zeta', got {which!r}")
    lower = (ETA_MIN if which == "eta" else ZETA_MIN) if lower is None else float(lower)
    upper = (ETA_MAX if which == "eta" else ZETA_MAX) if upper is None else float(upper)
    if not 0 < lower < upper:
        raise ValueError(f"need 0 < lower < upper, got lower = {lower!r}, upper = {upper!r}")
    count = 0
    cache = {}
    tracker = _Tracker(loop) if tracking else None
    if tracker is not None and tracker.usable and spectrum is not None and _period(loop) is None:
        tracker.seed_from_spectrum(spectrum)

    def stable(value):
        """Whether the loop is stable with ``which`` = ``value`` (clipped to the range; cached, counted)."""
        nonlocal count
        value = float(min(max(value, lower), upper))
        if value not in cache:
            count += 1
            damped = truth.damped(**{which: value})
            if tracker is None or not tracker.usable:
                a, tol = _abscissa(loop, damped)
            else:
                sampled = _period(loop) is not None
                A, period = loop.matrix(damped, "inverse") if sampled else loop.matrix(damped)
                if not sampled and tracker.proves_unstable(A, period):
                    cache[value] = False
                    return False
                s = _eigenvalues_of(A, period)
                a, tol = abscissa_of(s)
                if sampled and not (a < SAMPLED_MARGIN * tol or a > tol / SAMPLED_MARGIN):
                    # near the tolerance: decided on the study's own Van Loan map
                    s = _eigenvalues_of(*loop.matrix(damped))
                    a, tol = abscissa_of(s)
                if a > tol and not sampled:
                    tracker.seed_from_spectrum(s)
            cache[value] = a <= tol
        return cache[value]

    a0, tol0 = _abscissa(loop, truth) if undamped is None else (float(undamped[0]), float(undamped[1]))
    count += 1
    if a0 <= tol0:
        return CriticalDamping(which, 0.0, lower, upper, bool(a0 > -RATE_FLOOR), a0, False, count)

    def result(value, regains=False):
        """The :class:`CriticalDamping` of a damped search ending at ``value`` (not marginal)."""
        return CriticalDamping(which, value, lower, upper, False, a0, regains, count,
                               tracker.proofs if tracker is not None else 0)

    if guess is not None and lower < guess < upper:
        lo, hi = guess / 1.1, guess * 1.1
        while not stable(hi):
            if hi >= upper:
                return result(None)
            lo, hi = hi, min(10.0 * hi, upper)
        while stable(lo):
            if lo <= lower:
                return result(lower)
            lo, hi = max(lo / 10.0, lower), lo
    else:
        if not stable(upper):
            return result(None)
        if stable(lower):
            return result(lower)
        lo, hi = lower, upper
    lo, hi = np.log10(lo), np.log10(hi)
    while hi - lo > np.log10(1.0 + BISECTION_RTOL):
        mid = 0.5 * (lo + hi)
        if stable(10.0**mid):
            hi = mid
        else:
            lo = mid
    value = float(10.0**hi)
    regains = value < upper and not stable(10.0 * value)
    return result(value, regains)


@dataclass(frozen=True)
class Convergence:
    """Undamped spectral abscissa and critical damping of one loop on a sequence of FD grids.

    Parameters
    ----------
    intervals : tuple of int
        The N of each value.
    abscissa : tuple of float
        Spectral abscissa at the truth's damping [1/s].
    eta, zeta : tuple of CriticalDamping
        The critical dampings of each grid.
    tolerance : tuple of float
        The stability tolerance of each grid [1/s]; an abscissa within it of
        0 is rounding (reported as 0).
    """

    intervals: tuple
    abscissa: tuple
    eta: tuple
    zeta: tuple
    tolerance: tuple = ()

    @property
    def abscissa_reported(self) -> tuple:
        """:attr:`abscissa` with values within the stability tolerance of 0 set to 0 (rounding noise)."""
        tol = self.tolerance or (0.0,) * len(self.abscissa)
        return tuple(0.0 if abs(a) <= t else a for a, t in zip(self.abscissa, tol))

    @staticmethod
    def _settled(values) -> bool:
        if len(values) < 2:
            return False
        a, b = values[-2], values[-1]
        if a is None or b is None:
            return a is None and b is None
        if a == 0 or b == 0:
            return a == b
        return abs(b - a) <= CONVERGENCE_RTOL * abs(b)

    @property
    def abscissa_converged(self) -> bool:
        """The last two grids agree to :data:`CONVERGENCE_RTOL`, or both are below :data:`RATE_FLOOR`."""
        values = self.abscissa_reported
        if len(values) >= 2 and all(abs(a) < RATE_FLOOR for a in values[-2:]):
            return True
        return self._settled(list(values))

    @property
    def eta_converged(self) -> bool:
        """The critical etas [s] of the last two grids agree to :data:`CONVERGENCE_RTOL` (or are both 0 or None)."""
        return self._settled([c.value for c in self.eta])

    @property
    def zeta_converged(self) -> bool:
        """The critical zetas of the last two grids agree to :data:`CONVERGENCE_RTOL` (or are both 0 or None)."""
        return self._settled([c.value for c in self.zeta])

    def as_dict(self) -> dict:
        """The JSON object: per grid the abscissa [1/s], critical eta [s] and zeta (rounded); convergence flags.

        Returns
        -------
        dict
        """
        return {
            "intervals": list(self.intervals),
            "spectral_abscissa": [_round(a, 4) for a in self.abscissa_reported],
            "critical_eta": [_round(c.value) for c in self.eta],
            "critical_zeta": [_round(c.value) for c in self.zeta],
            "converged": {"spectral_abscissa": self.abscissa_converged, "eta": self.eta_converged,
                          "zeta": self.zeta_converged},
        }


def convergence(loop: LoopSpec, params, intervals, *, known: dict | None = None) -> Convergence:
    """:class:`Convergence` of ``loop`` on FD truths with each N of ``intervals``.

    Parameters
    ----------
    loop : LoopSpec
        The loop (or anything with its ``eigenvalues``, ``matrix`` and ``sample_rate``).
    params : Params
        Parameters of the FD truths.
    intervals : sequence of int
        The grids N, coarsest first (each warm-starts the next one's searches).
    known : dict, optional
        Maps N to an already computed ``(abscissa, CriticalDamping eta, CriticalDamping zeta,
        tolerance)`` (the study's main grid) to avoid recomputing it.

    Returns
    -------
    Convergence
    """
    known = {} if known is None else known
    rows = []
    for n in intervals:
        if n in known:
            rows.append(known[n])
            continue
        truth = sp.plant_model("fd", int(n), params)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = loop.eigenvalues(truth)  # solved once for the grid: both searches start from it
        a, tol = abscissa_of(s)
        guesses = [rows[-1][1].value, rows[-1][2].value] if rows else [None, None]
        rows.append((a, critical_damping(loop, truth, "eta", guess=guesses[0] or None, undamped=(a, tol),
                                         spectrum=s),
                     critical_damping(loop, truth, "zeta", guess=guesses[1] or None, undamped=(a, tol),
                                      spectrum=s), tol))
    return Convergence(tuple(int(n) for n in intervals), tuple(r[0] for r in rows), tuple(r[1] for r in rows),
                       tuple(r[2] for r in rows), tuple(r[3] for r in rows))
