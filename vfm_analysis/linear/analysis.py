"""Eigenvalue tables, convergence studies, frequency data and a nonlinear cross-check.

Everything here returns frozen dataclasses of numbers computed from the
linear models of :mod:`vfm_analysis.linear.models`; plots live in
:mod:`vfm_analysis.plotting.linear`, printing in :mod:`vfm_analysis.cli.linear`.

* :func:`eigen_summary` -- eigenvalues sorted by modulus, spectral abscissa,
  natural frequencies of the clamped link;
* :func:`bode_data` / :class:`FrequencyData` -- frequency responses of the
  FD and modal models of one configuration, one input to one output;
* :func:`eigen_convergence`, :func:`response_distance`,
  :func:`convergence_study` -- how the slowest eigenvalues move with N and n,
  with the observed order, and how far the modal response is from the FD one;
* :func:`cross_validate` -- a small step under Case 3, nonlinear simulation
  against the linear closed loop.

Examples
--------
>>> from vfm_analysis.linear.analysis import eigen_summary
>>> s = eigen_summary("clamped", "modal", modes=2)
>>> s.frequencies.round(4).tolist()
[6.3445, 56.6742]
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from vfm_analysis.linear import models as linear_models
from vfm_analysis.model.params import Params, paper
from vfm_analysis.model.physics import clamped_frequencies

__all__ = [
    "BODE_PAIRS",
    "RIGID_TOLERANCE",
    "sort_eigenvalues",
    "match_eigenvalues",
    "fitted_levels",
    "spectral_abscissa",
    "eigenvalues",
    "EIGEN_SHIFT",
    "EigenSummary",
    "eigen_summary",
    "FrequencyData",
    "default_omega",
    "bode_data",
    "EigenConvergence",
    "eigen_convergence",
    "observed_order",
    "ResponseDistance",
    "response_distance",
    "slowest_agreement",
    "ConvergenceStudy",
    "convergence_study",
    "CrossValidation",
    "cross_validate",
]

#: The input -> output pairs of the report's Bode overlays.
BODE_PAIRS = (("tau", "theta"), ("tau", "w_L"), ("u_m", "r"), ("u_L", "w_L"))

#: Eigenvalues below this modulus [1/s] are the rigid-body zeros of the plant
#: (a double zero per rigid coordinate, computed to about sqrt(eps) by LAPACK).
RIGID_TOLERANCE = 1e-5


def _exact_frequencies(params: Params, count: int) -> np.ndarray:
    """The frequency equation's first ``count`` frequencies [rad/s] (EI_eff)."""
    # Beyond beta L ~ 710, 1/cosh(bL) in the frequency function overflows to 1/inf = 0: exact, so quiet.
    with np.errstate(over="ignore"):
        return clamped_frequencies(params.plant, count)


def _params(params) -> Params:
    params = paper() if params is None else params
    if not isinstance(params, Params):
        raise ValueError(f"params must be a Params, got {type(params).__name__}")
    return params


def sort_eigenvalues(values) -> np.ndarray:
    """Eigenvalues sorted by modulus, then by imaginary part (ascending).

    Moduli equal to 1e-9 relative (conjugate pairs) count as equal, so that
    a pair is always listed with its negative imaginary part first.

    Parameters
    ----------
    values : array_like of complex
        The eigenvalues [1/s] (any shape; flattened).

    Returns
    -------
    ndarray of complex, shape (n,)
        The values sorted.

    Examples
    --------
    >>> sort_eigenvalues([3j, -1.0, 2 - 3j]).tolist()
    [(-1+0j), 3j, (2-3j)]
    >>> sort_eigenvalues([3j, -3j]).imag.tolist()
    [-3.0, 3.0]
    """
    v = np.asarray(values, dtype=complex).ravel()
    modulus = np.abs(v)
    key = np.round(np.log(modulus + 1e-300) * 1e9)
    return v[np.lexsort((v.imag, key))]


#: Real shift of the shift-and-invert eigenvalue computation [1/s]; the
#: plant's rigid-body zeros make A itself singular.
EIGEN_SHIFT = 1e-2


def eigenvalues(A) -> np.ndarray:
    """All eigenvalues of A [1/s], by shift and invert: sigma + 1/eig((A - sigma I)^-1).

    The spectra of the last few matrices are kept (keyed by the matrix's
    bytes): asking again for the same A returns the same values without
    solving again.

    The shift makes the plant's rigid-body zeros come out as (nearly exact)
    zeros rather than as a cloud of size sqrt(eps). The slow eigenvalues of a
    fine FD model cannot be computed to full precision from the assembled
    matrices by any method: rounding the 5-point stencil's entries already
    moves them by about eps cond(Khat) ~ eps (omega_max/omega_1)^2. Measured
    against the singular values of the factored stiffness (an independent,
    accurate route) for the clamped link, the first frequency is good to
    3e-10, 6e-9 and 1e-7 at N = 80, 160 and 320 this way, against 2e-9, 2e-8
    and 3e-7 from LAPACK on A directly.

    Parameters
    ----------
    A : array_like, shape (n, n)
        The real state matrix [1/s].

    Returns
    -------
    ndarray of complex, shape (n,)
        Its eigenvalues [1/s], unsorted.

    Raises
    ------
    ValueError
        If ``A`` is not a square matrix.

    Examples
    --------
    >>> np.sort(eigenvalues(np.diag([-1.0, -2000.0]))).round(9).tolist()
    [-2000.0, -1.0]
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix, got shape {A.shape}")
    key = (A.shape, hashlib.sha256(np.ascontiguousarray(A).tobytes()).hexdigest())
    if key in _EIGENVALUES:
        _EIGENVALUES[key] = _EIGENVALUES.pop(key)  # most recently used last
        return _EIGENVALUES[key].copy()
    n = A.shape[0]
    inverse = np.linalg.solve(A - EIGEN_SHIFT * np.eye(n), np.eye(n))
    values = EIGEN_SHIFT + 1.0 / np.linalg.eigvals(inverse)
    _EIGENVALUES[key] = values.copy()
    while len(_EIGENVALUES) > _EIGENVALUES_KEPT:
        _EIGENVALUES.pop(next(iter(_EIGENVALUES)))
    return values


# The dense spectra of the last matrices solved, by their bytes: the report asks for the same fine-grid
# spectrum from its table, its convergence study and its FD/modal agreement (the same A, so the same values).
_EIGENVALUES: dict = {}
_EIGENVALUES_KEPT = 16


def spectral_abscissa(values) -> float:
    """Spectral abscissa max Re(lambda) [1/s] of a set of eigenvalues.

    The one definition of the package: it takes eigenvalues, not a matrix
    (for a system matrix A, ``spectral_abscissa(np.linalg.eigvals(A))``).

    Parameters
    ----------
    values : array_like (K,)
        Eigenvalues [1/s].

    Returns
    -------
    float

    Examples
    --------
    >>> spectral_abscissa([-1.0 + 2j, -1.0 - 2j, -0.5])
    -0.5
    """
    values = np.asarray(values)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"spectral_abscissa takes a non-empty 1-D array of eigenvalues, got shape {values.shape}; "
                         "for a matrix A pass np.linalg.eigvals(A)")
    return float(np.max(np.real(values)))


@dataclass(frozen=True)
class EigenSummary:
    """Eigenvalues of one linear model.

    Parameters
    ----------
    case, model : str
    intervals, modes : int or None
        N for ``fd``, n for ``modal`` (the other is None).
    eigenvalues : ndarray, complex
        Sorted by modulus, then imaginary part [1/s].
    spectral_abscissa : float
        max Re(lambda) [1/s].
    frequencies : ndarray or None
        ``clamped`` only: natural frequencies [rad/s] (Im lambda > 0, ascending).
    exact_frequencies : ndarray or None
        ``clamped`` only: the frequency equation's values [rad/s] for comparison.
    """

    case: str
    model: str
    intervals: int | None
    modes: int | None
    eigenvalues: np.ndarray
    spectral_abscissa: float
    frequencies: np.ndarray | None = None
    exact_frequencies: np.ndarray | None = None

    @property
    def natural_frequencies(self) -> np.ndarray:
        """|lambda| of every eigenvalue [rad/s] (``control.damp``'s wn)."""
        return np.abs(self.eigenvalues)

    @property
    def damping_ratios(self) -> np.ndarray:
        """-Re(lambda) / |lambda| of every eigenvalue (``control.damp``'s zeta); NaN at lambda = 0."""
        wn = self.natural_frequencies
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(wn > 0, -self.eigenvalues.real / np.where(wn > 0, wn, 1.0), np.nan)

    def as_dict(self) -> dict:
        """The JSON object of ``vfm eig --json``.

        Returns
        -------
        dict
            ``case``, ``model``, ``intervals``, ``modes``, ``spectral_abscissa``,
            the eigenvalues as ``[re, im]`` pairs and, for ``clamped``, the
            frequencies; non-finite numbers as None.
        """
        def num(v):
            """``v`` as a float, None if it is not finite (JSON has no NaN)."""
            return None if not np.isfinite(v) else float(v)

        out = {
            "case": self.case,
            "model": self.model,
            "intervals": self.intervals,
            "modes": self.modes,
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
            "damping_ratios": [num(v) for v in self.damping_ratios],
            "natural_frequencies_rad_s": [float(v) for v in self.natural_frequencies],
            "spectral_abscissa": self.spectral_abscissa,
            "frequencies_rad_s": None if self.frequencies is None else [float(w) for w in self.frequencies],
        }
        json.dumps(out)
        return out


def eigen_summary(case: str, model: str = "fd", params: Params | None = None, *,
                  intervals: int | None = None, modes: int | None = None) -> EigenSummary:
    """Eigenvalues of the linear model of one configuration.

    Parameters
    ----------
    case, model, params, intervals, modes
        As for :func:`vfm_analysis.linear.models.state_space`.

    Returns
    -------
    EigenSummary
        The model's eigenvalues and spectral abscissa.

    Examples
    --------
    >>> s = eigen_summary("proposed", "fd", intervals=10)
    >>> s.spectral_abscissa < 0
    True
    """
    params = _params(params)
    m = linear_models.second_order(case, model, params, intervals=intervals, modes=modes)
    A = m.state_matrices()[0]
    values = sort_eigenvalues(eigenvalues(A))
    freqs = exact = None
    if case == "clamped":
        freqs = np.sort(values.imag[values.imag > 0])
        exact = _exact_frequencies(params, freqs.size)
    return EigenSummary(
        case, model, m.size if model == "fd" else None, m.size if model == "modal" else None,
        values, spectral_abscissa(values), freqs, exact,
    )


# ------------------------------------------------------------------ frequency data


@dataclass(frozen=True)
class FrequencyData:
    """Frequency response of one model from one input to one output.

    Parameters
    ----------
    case, model : str
    size : int
        N or n.
    input, output : str
        Signal names.
    omega : ndarray
        Angular frequencies [rad/s].
    response : ndarray, complex
        H(j omega) [output unit / input unit].
    """

    case: str
    model: str
    size: int
    input: str
    output: str
    omega: np.ndarray
    response: np.ndarray

    @property
    def label(self) -> str:
        """``fd N=200`` or ``modal n=10``."""
        return f"fd N={self.size}" if self.model == "fd" else f"modal n={self.size}"

    @property
    def magnitude(self) -> np.ndarray:
        """|H(j omega)| [output unit / input unit]."""
        return np.abs(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase of H(j omega) [deg]."""
        return np.degrees(np.unwrap(np.angle(self.response)))

    def to_control(self):
        """The data as a python-control ``FrequencyResponseData``.

        Returns
        -------
        control.FrequencyResponseData
            The response with its input and output names.
        """
        import control as ct

        return ct.frd(self.response, self.omega, inputs=[self.input], outputs=[self.output],
                      name=f"{self.case}_{self.model}_{self.size}")

    def csv_text(self) -> str:
        """CSV with columns omega_rad_s, magnitude, phase_deg.

        Returns
        -------
        str
            A comment line naming the response, the header and one row per
            frequency (10 significant digits).
        """
        lines = [f"# {self.case} {self.label}: {self.input} -> {self.output}",
                 "omega_rad_s,magnitude,phase_deg"]
        lines += [f"{w:.10g},{m:.10g},{p:.10g}" for w, m, p in zip(self.omega, self.magnitude, self.phase_deg)]
        return "\n".join(lines) + "\n"


def default_omega(points: int = 1000, low: float = 0.1, high: float = 1e4) -> np.ndarray:
    """Log-spaced angular frequencies [rad/s].

    Parameters
    ----------
    points : int, optional
        Number of frequencies, at least 2 (default 1000).
    low, high : float, optional
        First and last frequency [rad/s] (default 0.1 and 1e4).

    Returns
    -------
    ndarray, shape (points,)
        The frequencies [rad/s], log-spaced from ``low`` to ``high``.

    Examples
    --------
    >>> w = default_omega(3)
    >>> w.tolist()
    [0.1, 31.622776601683793, 10000.0]
    """
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise ValueError(f"points must be an integer of at least 2, got {points!r}")
    if not (np.isfinite(low) and np.isfinite(high) and 0 < low < high):
        raise ValueError(f"frequency range must satisfy 0 < low < high, got low={low!r}, high={high!r}")
    return np.logspace(np.log10(low), np.log10(high), int(points))


def bode_data(case: str, models=("fd", "modal"), *, input: str, output: str, params: Params | None = None,
              intervals: int | None = None, modes: int | None = None, omega=None) -> list[FrequencyData]:
    """Frequency responses of the requested model families of one configuration.

    Parameters
    ----------
    case : str
        Configuration (see :data:`vfm_analysis.linear.models.CASES`).
    models : sequence of {"fd", "modal"}
        Families to compute, in order.
    input, output : str
        Signal names common to the models (e.g. ``tau``, ``w_L``; a piezo
        input differs between the families).
    params : Params, optional
    intervals, modes : int, optional
        N of the FD model, n of the modal model.
    omega : array_like, optional
        Frequencies [rad/s]; :func:`default_omega` by default.

    Returns
    -------
    list of FrequencyData
        One per family of ``models``, in order.

    Examples
    --------
    >>> fd, mo = bode_data("proposed", input="tau", output="theta", intervals=20, modes=4,
    ...                    omega=[1.0, 10.0])
    >>> bool(np.allclose(fd.magnitude, mo.magnitude, rtol=1e-2))
    True
    """
    params = _params(params)
    models = tuple(models)
    if not models:
        raise ValueError("models must name at least one of: fd, modal")
    for model in models:
        if model not in linear_models.MODELS:
            raise ValueError(f"unknown model {model!r}; allowed: {', '.join(linear_models.MODELS)}")
    if len(set(models)) != len(models):
        raise ValueError(f"models must not repeat, got {','.join(models)}")
    if intervals is not None and "fd" not in models:
        raise ValueError(f"intervals = {intervals!r} applies to the fd model only")
    if modes is not None and "modal" not in models:
        raise ValueError(f"modes = {modes!r} applies to the modal model only")
    omega = default_omega() if omega is None else np.asarray(omega, dtype=float)
    out = []
    built = []
    for model in models:
        m = linear_models.second_order(case, model, params, intervals=intervals if model == "fd" else None,
                                modes=modes if model == "modal" else None)
        m.input_index(input)
        m.output_index(output)
        built.append(m)
    for m in built:
        out.append(FrequencyData(case, m.model, m.size, input, output, omega.copy(),
                                 m.frequency_response(omega, input, output)))
    return out


# ------------------------------------------------------------------ convergence


def fitted_levels(errors) -> list[int]:
    """The levels :func:`observed_order` fits: from the coarsest finite error above 1e-12, up to the
    last before an error that is not smaller than the previous one (or a left-out level).

    Parameters
    ----------
    errors : array_like of float
        The errors of the levels, coarsest first.

    Returns
    -------
    list of int
        Indices of the levels fitted (consecutive; empty if none qualifies).

    Examples
    --------
    >>> fitted_levels([1e-2, 2.5e-3, 6.25e-4, 9e-4])
    [0, 1, 2]
    """
    errors = np.asarray(errors, dtype=float)
    keep = np.flatnonzero(np.isfinite(errors) & (errors > 1e-12))
    run = keep[:1].tolist()
    for i in keep[1:]:
        if i != run[-1] + 1 or errors[i] >= errors[run[-1]]:
            break
        run.append(int(i))
    return run


def observed_order(sizes, errors) -> float:
    """Least-squares slope p of log(error) = -p log(size) + c over the asymptotic range.

    The fit starts at the coarsest level and stops before the first level
    whose error is not smaller than the previous one (rounding has taken
    over); errors that are not finite or below 1e-12 are left out. NaN if
    fewer than two levels remain (e.g. a model exact to rounding).

    Parameters
    ----------
    sizes : array_like of float
        N or n of the levels, increasing.
    errors : array_like of float
        The error of each level.

    Returns
    -------
    float
        The observed order p, NaN with fewer than two levels fitted.

    Examples
    --------
    >>> round(observed_order([10, 20, 40], [1e-2, 2.5e-3, 6.25e-4]), 6)
    2.0
    >>> round(observed_order([10, 20, 40, 80], [1e-2, 2.5e-3, 6.25e-4, 9e-4]), 6)
    2.0
    """
    sizes = np.asarray(sizes, dtype=float)
    errors = np.asarray(errors, dtype=float)
    run = fitted_levels(errors)
    if len(run) < 2:
        return float("nan")
    slope = np.polyfit(np.log(sizes[run]), np.log(errors[run]), 1)[0]
    return float(-slope)


@dataclass(frozen=True)
class EigenConvergence:
    """The slowest eigenvalues of one configuration as the model is refined.

    Parameters
    ----------
    case, model : str
    sizes : ndarray (L,)
        N (fd) or n (modal), increasing.
    eigenvalues : ndarray (L, k), complex
        Row l: the eigenvalues of level l closest to the finest level's k
        slowest ones in the upper half plane (rigid zeros left out) [1/s];
        NaN where a coarse model has too few.
    reference : ndarray (k,) complex or None
        Exact values where known (``clamped``: i omega_k from the frequency
        equation), else None.
    errors : ndarray (L, k)
        |lambda - reference| / |reference| with a reference; without one,
        the change to the next finer level, |lambda_l - lambda_{l+1}| /
        |lambda_{l+1}| (last row NaN).
    orders : ndarray (k,)
        Observed order of convergence per eigenvalue (:func:`observed_order`).
    """

    case: str
    model: str
    sizes: np.ndarray
    eigenvalues: np.ndarray
    reference: np.ndarray | None
    errors: np.ndarray
    orders: np.ndarray

    @property
    def error_kind(self) -> str:
        """``exact`` or ``successive`` (see :attr:`errors`)."""
        return "exact" if self.reference is not None else "successive"


def match_eigenvalues(targets: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The values assigned one-to-one to the targets minimising the total relative distance.

    Parameters
    ----------
    targets : ndarray (k,) complex
        The eigenvalues to follow (nonzero).
    values : ndarray (m,) complex
        The eigenvalues of another level.

    Returns
    -------
    ndarray (k,) complex
        The value matched to each target; NaN for targets left without one (a coarse model with fewer
        eigenvalues).
    """
    from scipy.optimize import linear_sum_assignment

    out = np.full(targets.size, np.nan + 0j)
    if values.size == 0:
        return out
    cost = np.abs(targets[:, None] - values[None, :]) / np.abs(targets)[:, None]
    rows, cols = linear_sum_assignment(cost)
    out[rows] = values[cols]
    return out


def _upper_half(values: np.ndarray) -> np.ndarray:
    v = values[(values.imag >= 0) & (np.abs(values) >= RIGID_TOLERANCE)]
    return sort_eigenvalues(v)


def eigen_convergence(case: str, model: str, sizes, params: Params | None = None, *,
                      count: int = 4) -> EigenConvergence:
    """Track the ``count`` slowest eigenvalues over refinement levels.

    Parameters
    ----------
    case : str
        Configuration.
    model : {"fd", "modal"}
    sizes : sequence of int
        Increasing N (fd) or n (modal); doubling sequences make the
        successive differences estimate the error of the coarser level.
    params : Params, optional
    count : int
        Number of eigenvalues followed (upper half plane, one per conjugate pair).

    Returns
    -------
    EigenConvergence
        The eigenvalues, errors and observed orders of the levels.

    Examples
    --------
    >>> c = eigen_convergence("clamped", "fd", [10, 20, 40], count=2)
    >>> c.orders.round(1).tolist()
    [2.0, 2.0]
    """
    params = _params(params)
    sizes = np.asarray(sizes)
    if sizes.ndim != 1 or sizes.size < 2 or np.any(np.diff(sizes) <= 0):
        raise ValueError(f"sizes must be at least two increasing integers, got {sizes.tolist()!r}")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count must be a positive integer, got {count!r}")
    levels = []
    for size in sizes:
        kw = {"intervals": int(size)} if model == "fd" else {"modes": int(size)}
        A = linear_models.second_order(case, model, params, **kw).state_matrices()[0]
        levels.append(_upper_half(eigenvalues(A)))
    targets = levels[-1][:count]
    k = targets.size
    table = np.full((sizes.size, k), np.nan + 0j)
    for row, values in enumerate(levels):
        table[row] = match_eigenvalues(targets, values)
    reference = None
    if case == "clamped":
        reference = 1j * _exact_frequencies(params, k)
        errors = np.abs(table - reference) / np.abs(reference)
    else:
        errors = np.full(table.shape, np.nan)
        errors[:-1] = np.abs(table[:-1] - table[1:]) / np.abs(table[1:])
    orders = np.array([observed_order(sizes, errors[:, j]) for j in range(k)])
    return EigenConvergence(case, model, sizes.copy(), table, reference, errors, orders)


@dataclass(frozen=True)
class ResponseDistance:
    """Distance between the modal and the FD frequency responses as n grows.

    Parameters
    ----------
    case, input, output : str
    intervals : int
        N of the FD reference.
    modes : ndarray
        The n tried.
    omega : ndarray
        Frequencies of the comparison [rad/s].
    distance : ndarray
        ||H_modal - H_fd|| / ||H_fd||, 2-norms over the log-spaced omega
        (dimensionless).
    """

    case: str
    input: str
    output: str
    intervals: int
    modes: np.ndarray
    omega: np.ndarray
    distance: np.ndarray


def response_distance(case: str, input: str, output: str, modes, params: Params | None = None, *,
                      intervals: int = 320, omega=None) -> ResponseDistance:
    """Relative 2-norm distance of modal responses to an FD reference.

    The FD model at large N stands for the PDE; its own error is O(1/N^2),
    which is the floor the distance can reach.

    Parameters
    ----------
    case : str
        Configuration (:data:`vfm_analysis.linear.models.CASES`).
    input, output : str
        The response's signal names.
    modes : sequence of int
        The n of the modal models compared.
    params : Params, optional
        The parameters (default the paper's).
    intervals : int, optional
        N of the FD reference (default 320).
    omega : array_like, optional
        Frequencies [rad/s] (default :func:`default_omega`).

    Returns
    -------
    ResponseDistance
        The distance of each modal model's response to the FD one.

    Examples
    --------
    >>> d = response_distance("proposed", "tau", "theta", [1, 4], intervals=40,
    ...                       omega=np.logspace(-1, 2, 20))
    >>> bool(d.distance[1] < d.distance[0])
    True
    """
    params = _params(params)
    omega = np.logspace(-1, 3, 400) if omega is None else np.asarray(omega, dtype=float)
    modes = np.asarray(modes, dtype=int)
    ref = linear_models.second_order(case, "fd", params, intervals=intervals).frequency_response(omega, input, output)
    norm = np.linalg.norm(ref)
    dist = np.array([
        np.linalg.norm(linear_models.second_order(case, "modal", params, modes=int(n))
                       .frequency_response(omega, input, output)
                       - ref) / norm
        for n in modes
    ])
    return ResponseDistance(case, input, output, int(intervals), modes.copy(), omega.copy(), dist)


@dataclass(frozen=True)
class ConvergenceStudy:
    """Every configuration's eigenvalue convergence (FD and modal) and response distances.

    Parameters
    ----------
    eigen : dict
        ``{(case, model): EigenConvergence}``.
    agreement : dict
        ``{case: ndarray}``: |lambda_modal - lambda_fd| / |lambda_fd| for the
        slowest eigenvalues (both conjugates counted, rigid zeros left out) of
        the finest FD and modal models.
    distances : list of ResponseDistance
        The modal models' response distances to the finest FD model.
    fd_sizes, modal_sizes : tuple of int
        The refinement levels N and n.
    agreement_count : int, optional
        The number of slowest eigenvalues in ``agreement``: 8, the default of
        :func:`slowest_agreement` that :func:`convergence_study` uses (no code
        reads this field).
    """

    eigen: dict
    agreement: dict
    distances: list
    fd_sizes: tuple
    modal_sizes: tuple
    agreement_count: int = field(default=8)


def slowest_agreement(case: str, params: Params | None = None, *, intervals: int, modes: int,
                      count: int = 8) -> np.ndarray:
    """|lambda_modal - lambda_fd| / |lambda_fd| for the ``count`` slowest non-zero eigenvalues.

    Eigenvalues are matched to the nearest one of the other model.

    Parameters
    ----------
    case : str
        Configuration (:data:`vfm_analysis.linear.models.CASES`).
    params : Params, optional
        The parameters (default the paper's).
    intervals : int
        N of the FD model.
    modes : int
        n of the modal model.
    count : int, optional
        The slowest eigenvalues compared (default 8).

    Returns
    -------
    ndarray, shape (count,)
        The relative distances [-], slowest first.

    Examples
    --------
    >>> d = slowest_agreement("proposed", intervals=80, modes=12, count=4)
    >>> bool(np.all(d < 5e-3))
    True
    """
    params = _params(params)
    vals = {}
    for model, kw in (("fd", {"intervals": intervals}), ("modal", {"modes": modes})):
        A = linear_models.second_order(case, model, params, **kw).state_matrices()[0]
        v = sort_eigenvalues(eigenvalues(A))
        vals[model] = v[np.abs(v) >= RIGID_TOLERANCE]
    fd_vals = vals["fd"][:count]
    return np.abs(match_eigenvalues(fd_vals, vals["modal"]) - fd_vals) / np.abs(fd_vals)


def convergence_study(params: Params | None = None, *, fd_sizes=(10, 20, 40, 80, 160, 320),
                      modal_sizes=(2, 4, 8, 16, 32, 64), count: int = 4, cases=linear_models.CASES,
                      pairs=BODE_PAIRS, distance_modes=(1, 2, 3, 4, 6, 8, 12, 16, 24, 32),
                      progress=None) -> ConvergenceStudy:
    """Eigenvalue convergence of every configuration and modal-vs-FD response distances.

    Parameters
    ----------
    params : Params, optional
    fd_sizes, modal_sizes : sequence of int
        Refinement levels N and n.
    count : int
        Eigenvalues followed per configuration (upper half plane).
    cases : sequence of str
        Configurations.
    pairs : sequence of (input, output)
        Frequency responses compared (``clamped`` uses u_L -> w_L only).
    distance_modes : sequence of int
        The n of the response distances; the FD reference uses max(fd_sizes).
    progress : callable, optional
        Called with a short text before each step (e.g. ``print``).

    Returns
    -------
    ConvergenceStudy
        The convergence of every configuration and the response distances.
    """
    params = _params(params)
    say = progress or (lambda text: None)
    eigen = {}
    agreement = {}
    distances = []
    for case in cases:
        for model, sizes in (("fd", fd_sizes), ("modal", modal_sizes)):
            say(f"eigenvalues {case} {model}")
            eigen[(case, model)] = eigen_convergence(case, model, sizes, params, count=count)
        agreement[case] = slowest_agreement(case, params, intervals=max(fd_sizes), modes=max(modal_sizes))
        for inp, out in (pairs if case != "clamped" else (("u_L", "w_L"),)):
            say(f"response distance {case} {inp}->{out}")
            distances.append(response_distance(case, inp, out, distance_modes, params, intervals=max(fd_sizes)))
    return ConvergenceStudy(eigen, agreement, distances, tuple(fd_sizes), tuple(modal_sizes))


# ------------------------------------------------------------------ cross-validation


@dataclass(frozen=True)
class CrossValidation:
    """A small set-point step under Case 3: nonlinear FD simulation against linear models.

    The run starts at rest at the paper's set point and both set points are
    stepped (theta_d by ``theta_step``, r_d by ``r_step``). The performance
    functions restart at lambda_i0 with the run, so the nonlinear loop's Pi
    terms act with lambda_i(t), not lambda_i_inf. Two linear references:

    * ``lti``: the closed loop at t -> infinity (Pi -> -2 lambda_inf e), by
      ``control.forced_response``: what :func:`vfm_analysis.linear.models.state_space` gives;
    * ``ltv``: the exact linearisation along the run, Pi -> -2 lambda_i(t) e,
      a time-varying linear system integrated by Radau to 1e-10.

    Parameters
    ----------
    intervals : int
        N of the FD model (same grid for both).
    theta_step, r_step : float
        Set-point steps [rad], [m].
    t : ndarray
        Sample times [s].
    nonlinear, lti, ltv : dict
        ``{"theta", "r", "w_L"}`` -> deviations from the starting point [rad, m, m].
    errors_lti, errors_ltv : dict
        Relative max error max_t |y_lin - y_nl| / max_t |y_nl| per output.
    status : str
        Status of the nonlinear run.
    dt : float
        Its time step [s].
    """

    intervals: int
    theta_step: float
    r_step: float
    t: np.ndarray
    nonlinear: dict
    lti: dict
    ltv: dict
    errors_lti: dict
    errors_ltv: dict
    status: str
    dt: float


def _relative_max_error(reference: np.ndarray, other: np.ndarray) -> float:
    return float(np.max(np.abs(other - reference)) / np.max(np.abs(reference)))


def cross_validate(params: Params | None = None, *, intervals: int = 10, theta_step: float = 0.01,
                   r_step: float = 0.01, t_end: float = 4.0) -> CrossValidation:
    """Step theta_d and r_d under Case 3 and compare the nonlinear and linear responses.

    Parameters
    ----------
    params : Params, optional
        The set point of ``params`` is the starting (settled) state.
    intervals : int
        FD grid N.
    theta_step, r_step : float
        Steps of theta_d [rad] and r_d [m]; they must lie inside the
        performance bounds lambda_10, lambda_20 (Assumption 2).
    t_end : float
        Duration [s].

    Returns
    -------
    CrossValidation
        The responses of the three models and their relative errors.

    Examples
    --------
    >>> cv = cross_validate(intervals=6, t_end=0.5)
    >>> cv.status, bool(cv.errors_ltv["theta"] < 1e-2)
    ('completed', True)
    """
    import control as ct
    from scipy.integrate import solve_ivp

    from vfm_analysis.simulation.simulate import simulate

    params = _params(params)
    for name, value in (("theta_step", theta_step), ("r_step", r_step), ("t_end", t_end)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if t_end <= 0:
        raise ValueError(f"t_end must be positive, got {t_end!r}")
    sp = params.setpoint
    start = params.replace(initial={"theta": sp.theta_d, "r": sp.r_d, "theta_t": 0.0, "r_t": 0.0, "w_L": 0.0},
                           setpoint={"theta_d": sp.theta_d + theta_step, "r_d": sp.r_d + r_step})
    run = simulate("proposed", start, intervals=intervals, t_end=t_end, progress=False)
    t = run.t
    nonlinear = {"theta": run.theta - sp.theta_d, "r": run.r - sp.r_d, "w_L": run.w_L.copy()}

    # Linearised about the starting set point; the step enters through the set-point inputs.
    base = linear_models.second_order("proposed", "fd", params, intervals=intervals)
    sys = base.state_space()
    u = np.zeros((sys.ninputs, t.size))
    u[base.input_index("theta_d")] = theta_step
    u[base.input_index("r_d")] = r_step
    y = ct.forced_response(sys, t, u).outputs
    lti = {name: y[i].copy() for i, name in enumerate(base.outputs)}

    # Time-varying: the models are affine in lambda, so three unit shifts give the slopes.
    perf = params.performance
    lam_inf = np.array([perf.lambda1_inf, perf.lambda2_inf, perf.lambda3_inf])
    A0, B0, C0, _ = base.state_matrices()
    slopes = []
    for i in range(3):
        shifted = lam_inf.copy()
        shifted[i] += 1.0
        A1, B1, _, _ = linear_models.second_order("proposed", "fd", params, intervals=intervals,
                                           lambdas=shifted).state_matrices()
        slopes.append((A1 - A0, B1 - B0))
    u0 = u[:, 0]
    bounds = perf.bounds()

    def excess(time):
        return [(lam0 - laminf) * np.exp(-rate * time) for lam0, laminf, rate in bounds]

    def system(time):
        A, B = A0.copy(), B0.copy()
        for d, (dA, dB) in zip(excess(time), slopes):
            A += d * dA
            B += d * dB
        return A, B

    # The right-hand side by matrix-vector products (Radau calls it some 10^5 times): no matrix is formed.
    forced0 = B0 @ u0
    forced = [dB @ u0 for _, dB in slopes]

    def rhs(time, x):
        y = A0 @ x + forced0
        for d, (dA, _), f in zip(excess(time), slopes, forced):
            y += d * (dA @ x + f)
        return y

    sol = solve_ivp(rhs, (0.0, float(t[-1])), np.zeros(A0.shape[0]), method="Radau", t_eval=t,
                    jac=lambda time, x: system(time)[0], rtol=1e-10, atol=1e-14)
    if not sol.success:  # pragma: no cover - Radau on a small stable system
        raise RuntimeError(f"time-varying reference failed: {sol.message}")
    y_ltv = C0 @ sol.y
    ltv = {name: y_ltv[i].copy() for i, name in enumerate(base.outputs)}
    n = min(t.size, sol.y.shape[1])
    errors_lti = {k: _relative_max_error(nonlinear[k][:n], lti[k][:n]) for k in nonlinear}
    errors_ltv = {k: _relative_max_error(nonlinear[k][:n], ltv[k][:n]) for k in nonlinear}
    return CrossValidation(intervals, float(theta_step), float(r_step), t.copy(), nonlinear, lti, ltv,
                           errors_lti, errors_ltv, run.status, run.dt)
