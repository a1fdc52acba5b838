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

from dataclasses import dataclass, field

import numpy as np

from vfm_analysis.linear import analysis
from vfm_analysis.linear import models as linear
from vfm_analysis.model.params import Params, paper
from vfm_analysis.model.physics import clamped_frequencies

__all__ = ["BAND_LIMIT", "ROUNDING_FLOOR", "local_orders", "needed_size", "modes_for", "band_distance",
           "LinearReport", "linear_report"]

#: Upper end [rad/s] of the band over which the Bode overlays are compared.
BAND_LIMIT = 100.0

#: Relative errors below this are at the rounding of the assembled models (see the report).
ROUNDING_FLOOR = 1e-12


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
                  bode_modal: int = 10, progress=None) -> LinearReport:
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
    progress : callable, optional
        ``progress(text)`` is told what is being computed.

    Returns
    -------
    LinearReport
    """
    params = paper() if params is None else params
    say = progress or (lambda text: None)
    fine_fd, fine_modal = max(fd_sizes), max(modal_sizes)
    say("eigenvalue tables")
    tables = {}
    for case in linear.CASES:
        cols = [analysis.eigen_summary(case, "fd", params, intervals=n) for n in (params.numerics.intervals, fine_fd)]
        cols += [analysis.eigen_summary(case, "modal", params, modes=n) for n in (10, fine_modal)]
        tables[case] = cols
    say("convergence study")
    study = analysis.convergence_study(params, fd_sizes=fd_sizes, modal_sizes=modal_sizes, progress=say)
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

    local = {key: local_orders(conv.sizes, conv.errors) for key, conv in study.eigen.items()}
    band = {key: (band_distance(v[0], v[1]), band_distance(v[0], v[2])) for key, v in bodes.items()}
    cl = study.eigen[("clamped", "fd")]
    needs = tuple(needed_size(cl.sizes, cl.errors[:, j], cl.orders[j], 1e-3) for j in range(cl.errors.shape[1]))
    pf = study.eigen[("plant", "fd")]
    return LinearReport(
        params=params, tables=tables, study=study, bodes=bodes, cross=cross, fine_fd=fine_fd,
        fine_modal=fine_modal, bode_fd=bode_fd, bode_modal=bode_modal,
        exact_frequencies=clamped_frequencies(params.plant, 6), local=local, band=band, needs_clamped=needs,
        fd_need_plant=needed_size(pf.sizes, pf.errors[:, -1], pf.orders[-1], 1e-4),
        handful={case: modes_for(study.eigen[(case, "modal")], 1e-6) for case in ("plant", "proposed")},
        reach=_reach(study.distances),
        slow_pole_change={case: float(study.eigen[(case, "fd")].errors[0, 0]) for case in ("pid", "proposed")},
    )


def order_label(order: float, errors) -> str:
    """How an eigenvalue converges: ``exact to rounding`` (every error below 1e-11), ``at rounding``
    (no order could be fitted above rounding) or the observed order to two decimals."""
    if np.isnan(order):
        return "exact to rounding" if np.nanmax(np.asarray(errors, dtype=float)) < 1e-11 else "at rounding"
    return f"{order:.2f}"
