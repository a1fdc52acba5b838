"""The numbers and verdicts of the linear-models report (``reports/linear_analysis.md``).

:func:`linear_report` computes the eigenvalue tables, the convergence study,
the Bode overlays and the nonlinear cross-validation, and derives from them
every number the report states (local orders, the N or n needed for a given
accuracy, band-limited response distances, how many modes a response needs);
:mod:`vfm_analysis.reporting.linear` only formats the
:class:`LinearReport`.

Examples
--------
>>> import numpy as np
>>> conv_sizes = np.array([10, 20, 40])
>>> errors = np.array([[1e-2], [2.5e-3], [6.25e-4]])
>>> float(local_orders(conv_sizes, errors)[0])
2.0
>>> round(needed_size(conv_sizes, errors[:, 0], 2.0, 1e-4), 6)
100.0
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from vfm_analysis.linear import accuracy, analysis, models, poles
from vfm_analysis.model.params import Params, paper
from vfm_analysis.model.physics import clamped_frequencies

__all__ = ["BAND_LIMIT", "ROUNDING_FLOOR", "DISTANCE_DIGITS", "local_orders", "needed_size", "modes_for",
           "band_distance", "order_bound", "eigen_study", "rounded_summary", "rounded_convergence", "LinearReport",
           "linear_report"]

#: Upper end [rad/s] of the band over which the Bode overlays are compared.
BAND_LIMIT = 100.0

#: Relative errors below this are at the rounding of the assembled models (see the report).
ROUNDING_FLOOR = accuracy.ROUNDING_FLOOR

#: Significant digits of the modal-against-FD response distances (see :func:`linear_report`).
DISTANCE_DIGITS = 3


def local_orders(sizes, errors) -> np.ndarray:
    """log(e_l / e_(l+1)) / log(size_(l+1) / size_l) of the last two consecutive finite errors above rounding.

    Parameters
    ----------
    sizes : array (L,)
        Refinement levels (N or n).
    errors : array (L, K)
        Relative errors of K eigenvalues at each level.

    Returns
    -------
    array (K,)
        NaN where there are no two consecutive levels above :data:`ROUNDING_FLOOR`.
    """
    sizes = np.asarray(sizes, dtype=float)
    errors = np.asarray(errors, dtype=float)
    out = []
    for j in range(errors.shape[1]):
        e = errors[:, j]
        ok = np.flatnonzero(np.isfinite(e) & (e > ROUNDING_FLOOR))
        if ok.size < 2 or ok[-1] != ok[-2] + 1:
            out.append(np.nan)
            continue
        a, b = ok[-2], ok[-1]
        out.append(np.log(e[a] / e[b]) / np.log(sizes[b] / sizes[a]))
    return np.array(out)


def needed_size(sizes, errors, order, target) -> float:
    """Smallest size with error below ``target``, extrapolating error ~ size^-order from the finest level.

    NaN without a finite positive error or a positive order.
    """
    sizes = np.asarray(sizes, dtype=float)
    errors = np.asarray(errors, dtype=float)
    finite = np.isfinite(errors) & (errors > 0)
    if not finite.any() or not np.isfinite(order) or order <= 0:
        return float("nan")
    i = np.flatnonzero(finite)[-1]
    return float(sizes[i] * (errors[i] / target) ** (1.0 / order))


def modes_for(conv: analysis.EigenConvergence, target: float) -> int | None:
    """The first level whose every followed eigenvalue changes by less than ``target`` (None: none)."""
    # a level counts only if it has every eigenvalue followed (a coarse modal model may lack some)
    worst = np.array([np.max(row) if np.all(np.isfinite(row)) else np.inf for row in conv.errors])
    ok = np.flatnonzero(worst < target)
    return int(conv.sizes[ok[0]]) if ok.size else None


def band_distance(reference: analysis.FrequencyData, other: analysis.FrequencyData,
                  limit: float = BAND_LIMIT) -> float:
    """||H_other - H_ref|| / ||H_ref|| over the reference's frequencies up to ``limit`` [rad/s]."""
    band = reference.omega <= limit
    ref = np.linalg.norm(reference.response[band])
    return float(np.linalg.norm(other.response[band] - reference.response[band]) / ref)


# ------------------------------------------------------------------ rounding to what the computation gives


def order_bound(sizes, errors, bounds, levels=None) -> float:
    """Bound of the least-squares slope of log(error) on log(size) from the errors' bounds.

    A relative error u_i of error i moves log(error_i) by u_i, so the
    slope moves by at most sum_i |x_i - mean x| u_i / sum_i (x_i - mean x)^2
    (x = log size) over the fitted ``levels`` (default: those of
    :func:`vfm_analysis.linear.analysis.observed_order`). NaN without two levels.

    Examples
    --------
    >>> round(order_bound([10, 20], [1e-2, 2.5e-3], [1e-5, 2.5e-6]), 6)  # (1e-3 + 1e-3) / ln 2
    0.002885
    """
    sizes = np.asarray(sizes, dtype=float)
    errors = np.asarray(errors, dtype=float)
    bounds = np.asarray(bounds, dtype=float)
    run = analysis.fitted_levels(errors) if levels is None else list(levels)
    if len(run) < 2:
        return float("nan")
    x = np.log(sizes[run])
    u = bounds[run] / errors[run]
    dx = x - x.mean()
    return float(np.sum(np.abs(dx) * u) / np.sum(dx * dx))


def _round_order(order, bound) -> float:
    if not np.isfinite(order):
        return float("nan")
    # at most two decimals: a bound of 1e-3 gives the place 1e-2
    return accuracy.round_to_bound(order, max(bound, 1e-3)) if np.isfinite(bound) else float("nan")


def _state_matrix(case, model, params, size):
    kw = {"intervals": int(size)} if model == "fd" else {"modes": int(size)}
    return models.second_order(case, model, params, **kw).state_matrices()[0]


def rounded_summary(summary: analysis.EigenSummary, bounds) -> analysis.EigenSummary:
    """``summary`` with each eigenvalue rounded to its bound, and the frequencies of those.

    The spectral abscissa is the largest computed real part rounded to the
    bound of its eigenvalue (a fast mode's real part, rounded to 0 by its
    large bound, does not stand for the abscissa of a damped loop).
    """
    raw = summary.eigenvalues
    values = accuracy.round_eigenvalues(raw, bounds)
    effective = accuracy.effective_bounds(raw, bounds)
    i = int(np.argmax(raw.real))
    freqs = summary.frequencies
    if freqs is not None:
        freqs = np.sort(values.imag[values.imag > 0])
    return replace(summary, eigenvalues=values, spectral_abscissa=accuracy.round_to_bound(raw.real[i], effective[i]),
                   frequencies=freqs)


def rounded_convergence(conv: analysis.EigenConvergence, bounds) -> tuple:
    """``conv`` rounded: eigenvalues to their bounds, errors to theirs, orders recomputed from those.

    Parameters
    ----------
    conv : EigenConvergence
    bounds : array (L, k)
        Bound of each tracked eigenvalue (:func:`vfm_analysis.linear.accuracy.eigenvalue_bounds`).

    Returns
    -------
    (EigenConvergence, error bounds (L, k), order bounds (k,))
        The order bounds are those of the rounded errors (each error's bound
        plus half the decimal place it was rounded to).
        The error of level l is bounded by b_l / |exact| against an exact
        value (computed to rounding, eps |exact| added), by
        (b_l + b_(l+1)) / |lambda_(l+1)| against the next level; an error
        within its bound is 0. The orders are
        :func:`vfm_analysis.linear.analysis.observed_order` of the rounded
        errors, rounded to :func:`order_bound` (at most two decimals: the
        order bounds returned are at least 1e-3).
    """
    bounds = np.asarray(bounds, dtype=float)
    values = np.array([accuracy.round_eigenvalues(row, b) for row, b in zip(conv.eigenvalues, bounds)])
    if conv.reference is not None:
        err_bounds = accuracy.relative_error_bound(bounds, conv.reference,
                                                   accuracy.EPS * np.abs(conv.reference))
    else:
        err_bounds = np.full(bounds.shape, np.nan)
        err_bounds[:-1] = accuracy.relative_error_bound(bounds[:-1], conv.eigenvalues[1:], bounds[1:])
    errors = accuracy.round_errors(conv.errors, np.where(np.isfinite(err_bounds), err_bounds, np.inf))
    raw_orders = [analysis.observed_order(conv.sizes, errors[:, j]) for j in range(errors.shape[1])]
    # the orders are fitted to the rounded errors: their bound adds half the decimal place they were rounded to
    fitted = err_bounds + 0.5 * np.array([[accuracy.floor_of(b) if np.isfinite(b) else np.nan for b in row]
                                          for row in err_bounds])
    order_bounds = np.array([order_bound(conv.sizes, errors[:, j], fitted[:, j]) for j in range(errors.shape[1])])
    order_bounds = np.where(np.isfinite(order_bounds), np.maximum(order_bounds, 1e-3), np.nan)
    orders = np.array([_round_order(o, b) for o, b in zip(raw_orders, order_bounds)])
    return replace(conv, eigenvalues=values, errors=errors, orders=orders), err_bounds, order_bounds


@dataclass(frozen=True)
class LinearReport:
    """Every computed input and derived number of the linear-models report.

    Attributes
    ----------
    params : Params
    tables : dict
        ``{case: [EigenSummary FD N0, FD fine, modal 10, modal fine]}``.
    study : ConvergenceStudy
    bodes : dict
        ``{(case, input, output): [FD fine, modal, FD N0]}`` of FrequencyData.
    cross : tuple of CrossValidation
    fine_fd, fine_modal, bode_fd, bode_modal : int
        Sizes of the tables and overlays.
    exact_frequencies : array
        The first six clamped frequencies [rad/s] of the frequency equation (EI_eff).
    local : dict
        ``{(case, model): local orders of the last two levels}``.
    band : dict
        ``{(case, input, output): (modal vs FD fine, FD N0 vs FD fine)}`` below :data:`BAND_LIMIT`.
    needs_clamped : tuple of float
        N for 0.1 % on each clamped frequency (extrapolated).
    fd_need_plant : float
        N for 1e-4 on the last followed plant eigenvalue.
    handful : dict
        ``{case: n}`` from which the modal eigenvalues change by less than 1e-6.
    reach : tuple of (str, int or None)
        For each response distance, the n from which it is within 0.1 % (or twice its floor).
    slow_pole_change : dict
        ``{case: relative move of the slowest pole between the first two FD levels}``.
    error_bounds, order_bounds, local_bounds : dict
        ``{(case, model): bounds}`` of the study's errors (L, k), observed
        orders (k,) and local orders (k,); every number above is rounded
        to its bound (:mod:`vfm_analysis.linear.accuracy`).
    frequency_errors : tuple
        Per column of the clamped table: ``(w_k / w_exact - 1, its bound, decimals of w_k)``
        of the first six frequencies, the error rounded to its bound (0 when within it).
    agreement_bounds : dict
        ``{case: bounds}`` of ``study.agreement``.
    pole_groups : dict
        ``{(case, model): {kind: PoleGroup}}`` (:func:`vfm_analysis.linear.poles.pole_groups`)
        of the PID loop on FD (all levels but the finest) and modal models,
        their orders rounded to their bounds.
    """

    params: Params
    tables: dict
    study: analysis.ConvergenceStudy
    bodes: dict
    cross: tuple
    fine_fd: int
    fine_modal: int
    bode_fd: int
    bode_modal: int
    exact_frequencies: np.ndarray
    local: dict = field(default_factory=dict)
    band: dict = field(default_factory=dict)
    needs_clamped: tuple = ()
    fd_need_plant: float = float("nan")
    handful: dict = field(default_factory=dict)
    reach: tuple = ()
    slow_pole_change: dict = field(default_factory=dict)
    error_bounds: dict = field(default_factory=dict)
    order_bounds: dict = field(default_factory=dict)
    local_bounds: dict = field(default_factory=dict)
    frequency_errors: tuple = ()
    agreement_bounds: dict = field(default_factory=dict)
    pole_groups: dict = field(default_factory=dict)

    @property
    def peak_responses(self) -> dict:
        """``{"theta", "r", "w_L": largest |y| of the first cross-validation's nonlinear run}``."""
        return {k: float(np.max(np.abs(v))) for k, v in self.cross[0].nonlinear.items()}

    @property
    def small_signal_verdict(self) -> str:
        """Whether the time-varying linearisation predicts the simulator better than the LTI one."""
        cv = self.cross[0]
        ltv, lti = max(cv.errors_ltv.values()), max(cv.errors_lti.values())
        if ltv < lti:
            return "the time-variation of the funnels matters more than the nonlinearity"
        return "the nonlinearity matters as much as the time-variation of the funnels"


def _reach(distances) -> tuple:
    out = []
    for d in distances:
        floor = d.distance[-1]
        ok = np.flatnonzero(d.distance <= max(2 * floor, 1e-3))
        out.append((f"{d.case} {d.input}->{d.output}", int(d.modes[ok[0]]) if ok.size else None,
                    int(d.modes[-1])))
    return tuple(out)


def linear_report(params: Params | None = None, *, fd_sizes=(10, 20, 40, 80, 160, 320),
                  modal_sizes=(2, 4, 8, 16, 32, 64), cross_intervals=(10, 40), bode_fd: int = 200,
                  bode_modal: int = 10, distance_modes=None, progress=None) -> LinearReport:
    """Compute the linear studies of the report and the numbers it states.

    Parameters
    ----------
    params : Params, optional
        Default: the paper's.
    fd_sizes, modal_sizes : sequence of int
        Refinement levels of the convergence study.
    cross_intervals : sequence of int
        Grids of the nonlinear cross-validation.
    bode_fd, bode_modal : int
        N and n of the Bode overlays.
    distance_modes : sequence of int, optional
        The n of the response distances (see :func:`eigen_study`).
    progress : callable, optional
        ``progress(text)`` is told what is being computed.

    Returns
    -------
    LinearReport
    """
    params = paper() if params is None else params
    say = progress or (lambda text: None)
    fine_fd, fine_modal = max(fd_sizes), max(modal_sizes)
    tables, study, rounding = eigen_study(params, fd_sizes=fd_sizes, modal_sizes=modal_sizes,
                                          distance_modes=distance_modes, progress=say)
    say("Bode overlays")
    bodes = {}
    for case in ("plant", "proposed"):
        for inp, out in analysis.BODE_PAIRS:
            coarse = analysis.bode_data(case, ("fd",), input=inp, output=out, params=params,
                                        intervals=params.numerics.intervals)
            fine = analysis.bode_data(case, ("fd", "modal"), input=inp, output=out, params=params,
                                      intervals=bode_fd, modes=bode_modal)
            bodes[(case, inp, out)] = fine + coarse
    say("cross-validation (nonlinear simulations)")
    cross = tuple(analysis.cross_validate(params, intervals=n) for n in cross_intervals)

    local, local_bounds = {}, {}
    for key, conv in study.eigen.items():
        local[key], local_bounds[key] = _local_orders_rounded(conv.sizes, conv.errors, rounding["errors"][key])
    band = {key: (band_distance(v[0], v[1]), band_distance(v[0], v[2])) for key, v in bodes.items()}
    cl = study.eigen[("clamped", "fd")]
    needs = tuple(needed_size(cl.sizes, cl.errors[:, j], cl.orders[j], 1e-3) for j in range(cl.errors.shape[1]))
    pf = study.eigen[("plant", "fd")]
    say("poles by kind (participation factors)")
    groups = {("pid", model): _rounded_groups(poles.pole_groups("pid", model, sizes, params))
              for model, sizes in (("fd", tuple(fd_sizes)[:-1]), ("modal", tuple(modal_sizes)))}
    return LinearReport(
        params=params, tables=tables, study=study, bodes=bodes, cross=cross, fine_fd=fine_fd,
        fine_modal=fine_modal, bode_fd=bode_fd, bode_modal=bode_modal,
        exact_frequencies=clamped_frequencies(params.plant, 6), local=local, band=band, needs_clamped=needs,
        fd_need_plant=needed_size(pf.sizes, pf.errors[:, -1], pf.orders[-1], 1e-4),
        handful={case: modes_for(study.eigen[(case, "modal")], 1e-6) for case in ("plant", "proposed")},
        reach=_reach(study.distances),
        slow_pole_change={case: float(study.eigen[(case, "fd")].errors[0, 0]) for case in ("pid", "proposed")},
        error_bounds=rounding["errors"], order_bounds=rounding["orders"], local_bounds=local_bounds,
        frequency_errors=rounding["frequencies"], agreement_bounds=rounding["agreement"], pole_groups=groups,
    )


def _rounded_groups(groups: dict) -> dict:
    """The pole groups with each order rounded to its bound (:func:`order_bound` of the levels it was fitted to)."""
    out = {}
    for kind, g in groups.items():
        orders = []
        for j, order in enumerate(g.orders):
            levels = poles.fitted_order(g.sizes, g.changes[:, j], g.resolved[:, j])[1]
            bound = order_bound(g.sizes, g.changes[:, j], g.change_bounds[:, j], levels) if np.isfinite(order) \
                else float("nan")
            orders.append(_round_order(order, bound))
        out[kind] = replace(g, orders=np.array(orders))
    return out


def eigen_study(params: Params | None = None, *, fd_sizes=(10, 20, 40, 80, 160, 320),
                modal_sizes=(2, 4, 8, 16, 32, 64), table_modes: int = 10, distance_modes=None,
                progress=None) -> tuple:
    """The report's eigenvalue tables and convergence study, rounded to what the computation gives.

    Parameters
    ----------
    params : Params, optional
    fd_sizes, modal_sizes : sequence of int
        Refinement levels; the tables hold FD at ``params.numerics.intervals``
        and ``max(fd_sizes)``, modal at ``table_modes`` and ``max(modal_sizes)``.
    table_modes : int
    distance_modes : sequence of int, optional
        The n of the response distances (default: those of
        :func:`vfm_analysis.linear.analysis.convergence_study`).
    progress : callable, optional

    Returns
    -------
    (dict, ConvergenceStudy, dict)
        ``{case: [EigenSummary x 4]}``, the study, and the bounds
        (``{"errors", "orders", "frequencies", "agreement"}``, see :class:`LinearReport`).
        Every eigenvalue and number derived from them is rounded to its
        bound (:mod:`vfm_analysis.linear.accuracy`); these are the numbers
        that use LAPACK's eigensolver, the ones that differ between BLAS
        kernels and thread counts before rounding.
    """
    params = paper() if params is None else params
    say = progress or (lambda text: None)
    fine_fd, fine_modal = max(fd_sizes), max(modal_sizes)
    say("eigenvalue tables")
    tables = {}
    for case in models.CASES:
        cols = [analysis.eigen_summary(case, "fd", params, intervals=n) for n in (params.numerics.intervals, fine_fd)]
        cols += [analysis.eigen_summary(case, "modal", params, modes=n) for n in (table_modes, fine_modal)]
        tables[case] = cols
    say("convergence study")
    options: dict[str, Any] = {} if distance_modes is None else {"distance_modes": tuple(distance_modes)}
    study = analysis.convergence_study(params, fd_sizes=fd_sizes, modal_sizes=modal_sizes, progress=say, **options)
    say("eigenvalue bounds (rounding to the digits computed)")
    return _round_to_accuracy(params, tables, study)


def _local_orders_rounded(sizes, errors, bounds):
    """:func:`local_orders` of rounded errors and their bounds (:func:`order_bound` of the two levels)."""
    values = local_orders(sizes, errors)
    out, out_bounds = [], []
    for j, p in enumerate(values):
        e = errors[:, j]
        ok = np.flatnonzero(np.isfinite(e) & (e > ROUNDING_FLOOR))
        fitted = bounds[:, j] + 0.5 * np.array([accuracy.floor_of(x) if np.isfinite(x) else np.nan
                                                for x in bounds[:, j]])
        b = order_bound(sizes, e, fitted, levels=ok[-2:]) if np.isfinite(p) else float("nan")
        out.append(_round_order(p, b))
        out_bounds.append(max(b, 1e-3) if np.isfinite(b) else float("nan"))
    return np.array(out), np.array(out_bounds)


def _round_to_accuracy(params, tables, study):
    """The tables and the study with every eigenvalue and derived number rounded to its bound.

    The bounds are those of :func:`vfm_analysis.linear.accuracy.eigenvalue_bounds`,
    computed once per model (case, family, size). The response distances,
    which involve no eigenvalue, are rounded to :data:`DISTANCE_DIGITS`
    significant digits: their FD reference is a banded solve per frequency
    whose relative rounding is at most eps cond(K - omega^2 M + i omega D),
    about eps (omega_max / omega_1)^2 ~ 1e-5 at N = 320 in the worst case;
    the differences measured between BLAS kernels and thread counts are
    below 1e-6 relative, so three digits lie above them.
    """
    cache = {}

    def bounds(case, model, size, values):
        key = (case, model, int(size))
        if key not in cache:  # one eigendecomposition with both eigenvectors per model
            cache[key] = accuracy.spectrum_bounds(_state_matrix(case, model, params, size))
        return accuracy.match_bounds(values, *cache[key])

    new_tables, freq_errors = {}, ()
    exact = clamped_frequencies(params.plant, 6)
    for case, cols in tables.items():
        new_cols = []
        for s in cols:
            size = s.intervals if s.model == "fd" else s.modes
            b = bounds(case, s.model, size, s.eigenvalues)
            new_cols.append(rounded_summary(s, b))
            if case == "clamped":
                up = s.eigenvalues.imag > 0
                order = np.argsort(s.eigenvalues.imag[up])
                w, wb = s.eigenvalues.imag[up][order][:6], b[up][order][:6]
                rel = w / exact[:w.size] - 1
                floors = wb / exact[:w.size] + accuracy.EPS
                freq_errors += (tuple((accuracy.round_to_bound(e, f), f, accuracy.decimals(c))
                                      for e, f, c in zip(rel, floors, wb)),)
        new_tables[case] = new_cols

    eigen, err_bounds, ord_bounds = {}, {}, {}
    for key, conv in study.eigen.items():
        case, model = key
        b = np.full(conv.eigenvalues.shape, np.inf)
        for row, size in enumerate(conv.sizes):
            values = conv.eigenvalues[row]
            have = np.isfinite(values)
            if have.any():
                b[row, have] = bounds(case, model, size, values[have])
        eigen[key], err_bounds[key], ord_bounds[key] = rounded_convergence(conv, b)

    agreement, agree_bounds = {}, {}
    fine_fd, fine_modal = max(study.fd_sizes), max(study.modal_sizes)
    for case, agree in study.agreement.items():
        # analysis.slowest_agreement's eigenvalues: the slowest non-zero ones of the finest models
        chosen = {}
        for model, size in (("fd", fine_fd), ("modal", fine_modal)):
            values = analysis.sort_eigenvalues(analysis.eigenvalues(_state_matrix(case, model, params, size)))
            values = values[np.abs(values) >= analysis.RIGID_TOLERANCE][:len(agree)]
            chosen[model] = (values, bounds(case, model, size, values))
        (fd_values, fd_b), (modal_values, modal_b) = chosen["fd"], chosen["modal"]
        # |m - f| / |f| moves by (b_m + b_f) / |f| + (|m - f| / |f|) b_f / |f|
        modal_rel = float(np.max(modal_b / np.abs(modal_values))) if modal_values.size else 0.0
        ab = fd_b / np.abs(fd_values) * (1 + np.asarray(agree)) + modal_rel * (1 + np.asarray(agree))
        agreement[case] = accuracy.round_errors(agree, ab)
        agree_bounds[case] = ab
    distances = [replace(d, distance=np.array([float(f"{x:.{DISTANCE_DIGITS}g}") for x in d.distance]))
                 for d in study.distances]
    study = replace(study, eigen=eigen, agreement=agreement, distances=distances)
    return new_tables, study, {"errors": err_bounds, "orders": ord_bounds, "frequencies": freq_errors,
                               "agreement": agree_bounds}


def order_label(order: float, errors, places: int = 2) -> str:
    """How an eigenvalue converges: ``exact to rounding`` (every error below 1e-11), ``at rounding``
    (no order could be fitted above rounding) or the observed order to ``places`` decimals."""
    if np.isnan(order):
        return "exact to rounding" if np.nanmax(np.asarray(errors, dtype=float)) < 1e-11 else "at rounding"
    return f"{order:.{places}f}"
